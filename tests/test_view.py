"""``obman-gen view``: one sample logged to a Rerun recording, read back from the .rrd file."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from obman_gen.cli import main
from obman_gen.loader import ObManDataset
from obman_gen.dataset.fabricate import fabricate_dataset

rr_chunk = pytest.importorskip("rerun.chunk", reason="the view extra (rerun-sdk) is not installed")


def _read(path: Path) -> dict[tuple[str, str], list]:
    """{(entity path, column): first row's value} of every static chunk in the recording."""
    out = {}
    for chunk in rr_chunk.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if not name.startswith("rerun."):
                out[(chunk.entity_path, name)] = batch.column(name).to_pylist()[0]
    return out


def test_view_writes_a_recording_of_the_sample(tmp_path):
    root = tmp_path / "ds"
    fabricate_dataset(root, "train", range(3))
    rrd = tmp_path / "one.rrd"
    assert main(["view", str(root), "2", "--out", str(rrd)]) == 0
    got = _read(rrd)
    s = ObManDataset(root, "train", return_obj_mesh=True)[2]
    assert s["index"] == 2
    np.testing.assert_allclose(np.array(got[("/world/hand/mesh", "Mesh3D:vertex_positions")]), s["verts3d_cv"].numpy(),
                               atol=1e-6)
    np.testing.assert_allclose(np.array(got[("/world/hand/keypoints", "Points3D:positions")]), s["joints3d_cv"].numpy(),
                               atol=1e-6)
    obj = np.array(got[("/world/object/mesh", "Mesh3D:vertex_positions")])
    np.testing.assert_allclose(obj, s["obj_verts"].numpy() * [1, -1, -1], atol=1e-6)
    assert np.array(got[("/world/object/mesh", "Mesh3D:triangle_indices")]).shape == tuple(s["obj_faces"].shape)
    K = np.array(got[("/world/camera", "Pinhole:image_from_camera")]).reshape(3, 3)
    # Rerun stores a 3x3 column-major: read back row-major it is K transposed (a transposed K fails).
    assert not np.allclose(s["K"].numpy(), s["K"].numpy().T)
    np.testing.assert_allclose(K.T, s["K"].numpy())
    np.testing.assert_allclose(np.array(got[("/world/camera/image/keypoints", "Points2D:positions")]),
                               s["joints2d"].numpy(), atol=1e-4)
    h, w = s["image"].shape[1:]
    rgb = np.array(got[("/world/camera/image/rgb", "Image:buffer")][0], np.uint8).reshape(h, w, 3)
    assert np.array_equal(rgb, (s["image"].numpy().transpose(1, 2, 0) * 255).round().astype(np.uint8))
    depth = np.frombuffer(np.array(got[("/world/camera/image/depth", "DepthImage:buffer")][0], np.uint8).tobytes(),
                          np.float32).reshape(h, w)
    assert np.array_equal(depth, s["depth"].numpy())
    assert ("/world/camera/image/segm", "SegmentationImage:buffer") in got


def test_view_of_a_missing_sample_is_one_line(tmp_path, capsys):
    root = tmp_path / "ds"
    fabricate_dataset(root, "train", range(2))
    assert main(["view", str(root), "7"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no sample 7" in err[0]
    assert not list(root.glob("*.rrd"))
