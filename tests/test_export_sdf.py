"""``obman-gen export --format gsdf|alignsdf`` and ``render.sdf_samples`` on real renders: the
render-time SDF files are the ones an export computes, the export resumes and refuses what its
readers would misread, and its files hold what the readers take from them."""
from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest

from obman_gen.cli import main
from obman_gen.dataset.layout import sdf_paths
from obman_gen.dataset.npz import read_npz
from obman_gen.export.run import ExportError, export_sdf_dataset, record_path
from tiny_pipeline import render_shard0, shard_cfg

#: ObMan's camera (what gSDF and AlignSDF hard-code); tiny Cycles settings otherwise.
CAMERA = ("render.width=256", "render.height=256", "render.min_hand_pixels=100", "render.min_obj_pixels=100")
POINTS = 2000
E = np.diag([1.0, -1.0, -1.0])

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def rendered(planned, tmp_path_factory) -> Path:
    """Three 256×256 samples with render-time SDF files."""
    out = tmp_path_factory.mktemp("sdf_render") / "ds"
    summary = render_shard0(shard_cfg(planned, out, n=3, extra=CAMERA + ("render.sdf_samples=true",
                                                                        f"render.sdf_points={POINTS}")))
    assert summary.rendered == 3 and not summary.failed
    return out


@pytest.fixture(scope="module")
def without_sdf(rendered, tmp_path_factory) -> Path:
    """The same dataset without its SDF files (as one rendered with render.sdf_samples off)."""
    out = tmp_path_factory.mktemp("sdf_plain") / "ds"
    shutil.copytree(rendered, out)
    for key in ("sdf_hand", "sdf_obj", "sdf_norm"):
        shutil.rmtree(out / "train" / key)
    return out


def test_render_time_sdf_equals_the_exports(rendered, without_sdf, tmp_path):
    """The same seed stream and geometry: an export of the dataset without SDF files computes
    byte-identical files to those written at render time, and one of the dataset with them reuses them."""
    a = export_sdf_dataset(rendered, tmp_path / "a", "alignsdf", n_points=POINTS)
    b = export_sdf_dataset(without_sdf, tmp_path / "b", "alignsdf", n_points=POINTS)
    assert (a.exported, a.sdf_reused, b.exported, b.sdf_reused) == (3, 3, 3, 0)
    for i in range(3):
        for name, key in (("sdf_hand", "sdf_hand"), ("sdf_obj", "sdf_obj"), ("norm", "sdf_norm")):
            mine = (tmp_path / "b" / "data" / "obman" / "train" / name / f"{i:08d}.npz").read_bytes()
            assert mine == sdf_paths(rendered, "train", i)[key].read_bytes(), (i, name)
    # a different point count is recomputed, not reused
    c = export_sdf_dataset(rendered, tmp_path / "c", "gsdf", n_points=POINTS + 100)
    assert (c.exported, c.sdf_reused) == (3, 0)
    pos = read_npz(tmp_path / "c" / "data" / "train" / "sdf_hand" / "00000000.npz")
    assert len(pos["pos"]) + len(pos["neg"]) == POINTS + 100


def test_gsdf_annotations_are_the_meta_in_the_opencv_frame(rendered, tmp_path):
    from obman_gen.dataset.writer import read_meta
    from obman_gen.dataset.layout import sample_paths
    from obman_gen.loader.objects import ObjectStore

    export_sdf_dataset(rendered, tmp_path / "g", "gsdf", n_points=POINTS, meshes="all")
    doc = json.loads((tmp_path / "g" / "obman_train.json").read_text())
    assert json.loads((tmp_path / "g" / "splits" / "train_all.json").read_text()) == ["00000000", "00000001",
                                                                                       "00000002"]
    assert [im["file_name"] for im in doc["images"]] == ["00000000", "00000001", "00000002"]
    store = ObjectStore(rendered / "objects")
    for ann in doc["annotations"]:
        m = read_meta(sample_paths(rendered, "train", ann["id"])["meta"])
        assert ann["image_id"] == ann["id"] and ann["bbox"] == [0, 0, 256, 256]
        np.testing.assert_allclose(ann["hand_joints_3d"], m["coords_3d"] @ E, atol=1e-6)
        T = np.asarray(ann["obj_transform"])
        R = T[:3, :3]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-5)  # the scale removed
        # transform ∘ rest corners = the posed corners; the rest box is that of the scaled model
        rest, posed = np.asarray(ann["obj_rest_corners_3d"]), np.asarray(ann["obj_corners_3d"])
        np.testing.assert_allclose(rest @ R.T + T[:3, 3], posed, atol=1e-5)
        v, _ = store.mesh(m["class_id"], m["sample_id"], ann["id"])
        scaled = v * float(m["obj_scale"])
        np.testing.assert_allclose(rest.min(0), scaled.min(0), atol=1e-5)
        np.testing.assert_allclose(rest.max(0), scaled.max(0), atol=1e-5)
        # the posed object mesh is the transform of the scaled model
        mesh = _read_obj(tmp_path / "g" / "data" / "train" / "mesh_obj" / f"{ann['id']:08d}.obj")
        np.testing.assert_allclose(mesh, scaled @ R.T + T[:3, 3], atol=2e-6)
        # global rotation: E·R_global (what gSDF's Procrustes fit of the canonical hand finds)
        from scipy.spatial.transform import Rotation

        want = E @ Rotation.from_rotvec(np.asarray(m["hand_pose"], np.float64)[:3]).as_matrix()
        got = Rotation.from_rotvec(np.asarray(ann["hand_poses"][:3])).as_matrix()
        np.testing.assert_allclose(got, want, atol=1e-5)
        np.testing.assert_allclose(ann["hand_poses"][3:], m["hand_pose"][3:], atol=1e-6)
        norm = read_npz(sdf_paths(rendered, "train", ann["id"])["sdf_norm"])
        np.testing.assert_allclose(ann["sdf_scale"], norm["scale"], rtol=1e-7)
        np.testing.assert_allclose(ann["sdf_offset"], norm["offset"], rtol=1e-7)


def _read_obj(path: Path) -> np.ndarray:
    return np.array([[float(x) for x in line.split()[1:4]] for line in path.read_text().splitlines()
                     if line.startswith("v ")])


def test_alignsdf_meta_keeps_obmans_keys_and_adds_the_boxes(rendered, tmp_path):
    from obman_gen.dataset.writer import read_meta
    from obman_gen.dataset.layout import sample_paths

    export_sdf_dataset(rendered, tmp_path / "a", "alignsdf", n_points=POINTS)
    root = tmp_path / "a" / "data" / "obman" / "train"
    with open(root / "meta" / "00000001.pkl", "rb") as fh:  # a plain pickle, as AlignSDF reads it
        m = pickle.load(fh)
    src = read_meta(sample_paths(rendered, "train", 1)["meta"])
    assert m["coords_3d"].dtype == np.float32 and m["obj_corners_3d"].shape == (9, 3)
    assert m["obj_rest_corners_3d"].shape == (9, 3) and m["hand_pose"].shape == (45,)
    np.testing.assert_allclose(m["obj_corners_3d"][0], src["affine_transform"][:3, 3], atol=1e-6)
    np.testing.assert_array_equal(m["verts_3d"], src["verts_3d"])
    assert json.loads((tmp_path / "a" / "splits" / "obman_train.json").read_text()) == {
        "train": ["00000000", "00000001", "00000002"]}


def test_export_resumes_and_refuses_other_options(without_sdf, tmp_path):
    out = tmp_path / "r"
    first = export_sdf_dataset(without_sdf, out, "gsdf", n_points=POINTS, splits=("train",))
    sha = {p.name: p.read_bytes() for p in (out / "data" / "train" / "sdf_obj").iterdir()}
    # a kill after sample 1's files but before its record: the rerun writes it again, alone
    record_path(out, "train", 1).unlink()
    (out / "obman_train.json").unlink()
    again = export_sdf_dataset(without_sdf, out, "gsdf", n_points=POINTS)
    assert (first.exported, again.exported, again.resumed) == (3, 1, 2)
    assert {p.name: p.read_bytes() for p in (out / "data" / "train" / "sdf_obj").iterdir()} == sha
    assert len(json.loads((out / "obman_train.json").read_text())["annotations"]) == 3
    with pytest.raises(ExportError, match="another --out"):
        export_sdf_dataset(without_sdf, out, "gsdf", n_points=POINTS + 1)


def test_parallel_export_is_the_serial_one(without_sdf, tmp_path):
    export_sdf_dataset(without_sdf, tmp_path / "one", "gsdf", n_points=POINTS)
    export_sdf_dataset(without_sdf, tmp_path / "two", "gsdf", n_points=POINTS, jobs=2)
    for sub in ("sdf_hand", "sdf_obj"):
        for p in (tmp_path / "one" / "data" / "train" / sub).iterdir():
            assert p.read_bytes() == (tmp_path / "two" / "data" / "train" / sub / p.name).read_bytes()
    assert (tmp_path / "one" / "obman_train.json").read_bytes() == (tmp_path / "two" / "obman_train.json").read_bytes()


def test_another_camera_is_refused_in_one_line(without_sdf, tmp_path, capsys):
    """A dataset at another resolution: one line naming the file, the camera and the fix; nothing written."""
    other = tmp_path / "other"
    shutil.copytree(without_sdf, other)
    from obman_gen.atomic import write_pickle
    from obman_gen.dataset.layout import sample_paths
    from obman_gen.dataset.writer import read_meta

    p = sample_paths(other, "train", 0)["meta"]
    m = read_meta(p)
    m["cam_intr"] = m["cam_intr"] * np.array([[2.0], [2.0], [1.0]])
    write_pickle(p, m)
    rc = main(["export", str(other), "--format", "gsdf", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "intrinsics" in err[0] and "00000000.pkl" in err[0], err
    assert not (tmp_path / "x").exists()


def test_left_hands_are_left_out_and_counted(without_sdf, tmp_path):
    from obman_gen.atomic import write_pickle
    from obman_gen.dataset.layout import sample_paths
    from obman_gen.dataset.writer import read_meta

    other = tmp_path / "left"
    shutil.copytree(without_sdf, other)
    p = sample_paths(other, "train", 2)["meta"]
    m = read_meta(p)
    m["side"] = "left"
    write_pickle(p, m)
    s = export_sdf_dataset(other, tmp_path / "out", "gsdf", n_points=POINTS)
    assert s.exported == 2 and s.left_out == {"left hand (the reader models right hands only)": 1}
    assert json.loads((tmp_path / "out" / "splits" / "train_all.json").read_text()) == ["00000000", "00000001"]


def test_verify_checks_the_render_time_sdf_files(rendered, tmp_path):
    """verify accepts the SDF files as written and one whose distances are 2 µm off (float32 storage moves
    them by ~0.01 µm; its tolerance is 10 µm), and names distances 0.1 mm off, a file that is missing
    beside the others, and pos rows that hold an inside point."""
    from obman_gen.atomic import write_bytes
    from obman_gen.dataset.npz import npz_bytes
    from obman_gen.dataset.verify import verify_dataset

    assert verify_dataset(rendered).ok
    bad = tmp_path / "bad"
    shutil.copytree(rendered, bad)
    p = sdf_paths(bad, "train", 0)
    f = read_npz(p["sdf_obj"])
    scale = float(read_npz(p["sdf_norm"])["scale"][0])
    near = tmp_path / "near"
    shutil.copytree(rendered, near)
    g = read_npz(sdf_paths(near, "train", 0)["sdf_obj"])
    g["neg"][:, 3] -= np.float32(2e-6 * scale)  # 2 µm: within the tolerance
    write_bytes(sdf_paths(near, "train", 0)["sdf_obj"], npz_bytes(g))
    assert verify_dataset(near).ok
    f["neg"][:, 3] -= np.float32(1e-4 * scale)  # 0.1 mm deeper: still neg
    write_bytes(p["sdf_obj"], npz_bytes(f))
    p1 = sdf_paths(bad, "train", 1)
    p1["sdf_hand"].unlink()
    p2 = sdf_paths(bad, "train", 2)
    g = read_npz(p2["sdf_hand"])
    g["pos"][0, 3] = -0.01
    write_bytes(p2["sdf_hand"], npz_bytes(g))
    probs = verify_dataset(bad).problems
    assert any("train/00000000" in x and "object mesh off by" in x for x in probs), probs
    assert any("train/00000001" in x and "without ['sdf_hand']" in x for x in probs), probs
    assert any("train/00000002" in x and "pos holds sdf <= 0" in x for x in probs), probs


def test_a_damaged_meta_fails_its_sample_alone_naming_the_file(without_sdf, tmp_path):
    bad = tmp_path / "bad"
    shutil.copytree(without_sdf, bad)
    (bad / "train" / "meta" / "00000001.pkl").write_bytes(b"garbage")
    s = export_sdf_dataset(bad, tmp_path / "out", "gsdf", n_points=POINTS)
    assert s.exported == 2 and len(s.failed) == 1
    assert str(bad / "train" / "meta" / "00000001.pkl") in s.failed[0] and "meta unreadable" in s.failed[0]
    assert json.loads((tmp_path / "out" / "splits" / "train_all.json").read_text()) == ["00000000", "00000002"]
