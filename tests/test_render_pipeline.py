"""The render pipeline end to end with real Blender renders at tiny sizes: sampling, filters,
writer, shards, resume after a kill, bad inputs, verify."""
from __future__ import annotations

import json
import os
import shutil
import signal
import time

import cv2
import numpy as np
import pytest

from obman_gen.dataset.layout import sample_paths
from obman_gen.dataset.verify import verify_dataset
from obman_gen.dataset.writer import read_meta
from tiny_pipeline import render_shard0 as _render
from tiny_pipeline import shard_cfg as _cfg

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


def test_shard_renders_valid_obman_samples(planned, tmp_path, hand_model):
    out = tmp_path / "ds"
    summary = _render(_cfg(planned, out))
    assert summary.rendered == 3 and not summary.failed
    rep = verify_dataset(out, hand=hand_model)
    assert rep.ok, rep.problems
    assert rep.samples == {"train": 3}
    meta = read_meta(sample_paths(out, "train", 0)["meta"])
    assert meta["side"] == "right" and meta["verts_3d"].shape == (hand_model.n_verts, 3)
    segms = [cv2.imread(str(sample_paths(out, "train", i)["segm"])) for i in range(3)]
    body = set(range(1, 22)) | {23}
    for segm in segms:
        assert set(np.unique(segm)) <= set(range(25)) | {100}
        assert (segm[..., 0] == 100).any() and np.isin(segm[..., 0], [22, 24]).any()
        assert not (segm[..., 1] == 100).any()  # H: object hidden
        assert not np.isin(segm[..., 2], list(body | {22, 24})).any()  # O: hand and body hidden
    # The body holds the hand: its arm shows in most frames, with SMPL+H part labels.
    assert sum(bool(set(np.unique(sg[..., 0])) & body) for sg in segms) >= 2
    assert (out / "shards" / "shard_0000.json").is_file()
    # The dataset carries the shipped hand and body, byte for byte, whatever machine rendered it.
    from obman_gen.assets import BODY_FILE, embedded_hand_bytes, shipped_bytes

    for side in ("right", "left"):
        assert (out / "hand_model" / f"EMBEDDED_{side.upper()}.pkl").read_bytes() == embedded_hand_bytes(side)
    assert (out / "body_model" / "EMBEDDED_BODY.npz").read_bytes() == shipped_bytes(BODY_FILE)
    assert (out / meta["obj_path"]).is_file() and (out / meta["obj_path"]).parent.joinpath("surface_points.pkl").is_file()
    # docs/dataset_format.md's meta contract, from the files themselves.
    from obman_gen.loader.io import read_exr_channel

    for i in range(3):
        paths = sample_paths(out, "train", i)
        assert paths["meta"].read_bytes()[:2] == b"\x80\x02"  # pickle protocol 2 (Python 2 readers)
        m = read_meta(paths["meta"])
        for key in ("coords_2d", "coords_3d", "verts_3d", "hand_pose", "pca_pose", "affine_transform"):
            assert m[key].dtype == np.float32, key
        np.testing.assert_allclose(m["pca_pose"], m["hand_pose"][3:] @ np.linalg.inv(hand_model.hands_components),
                                   atol=1e-4)
        # 8-bit depth: '*depth_min' holds the far value, '*depth_max' the near one, as the EXR shows.
        for view, prefix in (("HO", ""), ("H", "hand_"), ("O", "obj_")):
            exr = read_exr_channel(paths["depth_exr"], view, i)
            fg = exr[exr > 0]
            assert m[f"{prefix}depth_min"] == pytest.approx(fg.max(), abs=1e-4) == m[f"{prefix}depth_far"]
            assert m[f"{prefix}depth_max"] == pytest.approx(fg.min(), abs=1e-4) == m[f"{prefix}depth_near"]


def test_resume_redoes_only_missing_samples(planned, tmp_path):
    out = tmp_path / "ds"
    cfg = _cfg(planned, out)
    _render(cfg)
    p1 = sample_paths(out, "train", 1)
    before = {k: v.read_bytes() for k, v in p1.items() if k != "meta"}
    keep_mtime = sample_paths(out, "train", 0)["meta"].stat().st_mtime_ns
    p1["meta"].unlink()  # sample 1 now looks half-written (images present, no meta)
    p1["rgb"].write_bytes(b"garbage")
    s = _render(cfg)
    assert s.rendered == 1 and s.resumed == 2
    assert sample_paths(out, "train", 0)["meta"].stat().st_mtime_ns == keep_mtime
    assert p1["segm"].read_bytes() == before["segm"]
    assert verify_dataset(out).ok


def test_corrupt_backgrounds_are_skipped_and_named(planned, tmp_path):
    bg = tmp_path / "bgs"
    bg.mkdir()
    for k in range(3):
        (bg / f"broken{k}.jpg").write_bytes(b"not a jpeg")
    cv2.imwrite(str(bg / "good.png"), np.full((64, 64, 3), 90, np.uint8))
    out = tmp_path / "ds"
    # Every image goes to one split so the broken ones are drawn.
    cfg = _cfg(planned, out, n=3, extra=(f"paths.backgrounds_dir={json.dumps(str(bg))}",))
    from obman_gen.backgrounds import sources

    orig = sources.split_of
    sources.split_of = lambda key, fractions=(1.0, 0.0, 0.0): "train"
    try:
        s = _render(cfg)
    finally:
        sources.split_of = orig
    assert s.rendered == 3 and not s.failed
    errors = [e for i in range(3) for e in read_meta(sample_paths(out, "train", i)["meta"])["background_errors"]]
    assert errors and all("broken" in e and "not a decodable image" in e for e in errors)


def test_missing_grasp_file_is_reported_and_other_objects_used(planned, tmp_path):
    root = tmp_path / "copy"
    shutil.copytree(planned / "manifests", root / "manifests")
    os.symlink(planned / "meshes", root / "meshes")
    files = sorted((root / "manifests" / "grasps").rglob("*.json"))
    files[0].unlink()
    out = tmp_path / "ds"
    s = _render(_cfg(root, out, n=2))
    assert s.rendered == 2
    used = {read_meta(sample_paths(out, "train", i)["meta"])["object_id"] for i in range(2)}
    assert files[0].stem not in {u.split("/")[-1] for u in used}
    for f in files[1:]:
        f.unlink()
    from grasp_planner.grasp_file import GraspFileError
    from render.shard import render_shard

    with pytest.raises(GraspFileError, match="make grasps"):
        render_shard(_cfg(root, tmp_path / "ds2", n=2), 0, progress=False, in_process=True)


def test_visibility_filter_thresholds():
    from render.filters import visibility

    o = np.zeros((20, 20), np.uint8)
    o[5:15, 5:15] = 100  # 100 object pixels alone
    ho = o.copy()
    ho[5:15, 5:11] = 24  # the hand covers 60% of the object: 40% visible, 60 hand pixels
    v = visibility(ho, o)
    assert (v.hand_pixels, v.obj_pixels_o, v.obj_pixels_ho) == (60, 100, 40) and v.ratio == 0.4
    assert v.reject_reason(60, 100, 0.4) is None
    assert v.reject_reason(61, 100, 0.4) == "hand_pixels"
    assert v.reject_reason(60, 101, 0.4) == "obj_pixels"
    assert v.reject_reason(60, 100, 0.41) == "obj_occluded"


def test_body_switch_off_renders_hand_and_object_alone(planned, tmp_path):
    out = tmp_path / "ds"
    _render(_cfg(planned, out, n=2, extra=("render.body=false",)))
    for i in range(2):
        segm = cv2.imread(str(sample_paths(out, "train", i)["segm"]))
        assert set(np.unique(segm)) <= {0, 22, 24, 100}
        assert read_meta(sample_paths(out, "train", i)["meta"])["body_tex"] is None
    assert not (out / "body_model").exists()  # no body rendered, none carried


def test_mocap_poses_drive_the_body(planned, tmp_path):
    """With an AMASS-style file, body poses come from its frames (mapped by joint name)."""
    rng = np.random.default_rng(0)
    poses = np.zeros((30, 156))
    poses[:, 3 + 3 * 15: 3 + 3 * 16] = [0.0, 0.0, -0.6]  # left shoulder lowered in every frame
    from obman_gen.body.mocap import split_of

    # Sequences are split by file name: take the first name that lands in train.
    name = next(f"seq{k}.npz" for k in range(100) if split_of(tmp_path / f"seq{k}.npz") == "train")
    mocap = tmp_path / name
    np.savez(mocap, poses=poses + rng.normal(scale=0.01, size=poses.shape), mocap_framerate=30)
    out = tmp_path / "ds"
    _render(_cfg(planned, out, n=2, extra=(f"paths.mocap={json.dumps(str(mocap))}",)))
    from obman_gen.body import JOINT_NAMES

    k = JOINT_NAMES.index("left_shoulder")
    for i in range(2):
        meta = read_meta(sample_paths(out, "train", i)["meta"])
        np.testing.assert_allclose(meta["body_pose"][k], [0.0, 0.0, -0.6], atol=0.05)



def test_user_body_textures_dress_the_body(planned, tmp_path):
    folder = tmp_path / "body_tex"
    for subject in ("alice", "bob", "carol", "dave", "erin"):
        (folder / subject).mkdir(parents=True)
        cv2.imwrite(str(folder / subject / "cloth.png"), np.full((32, 32, 3), (30, 30, 200), np.uint8))
    out = tmp_path / "ds"
    from obman_gen.textures import TextureFolder

    assert TextureFolder(folder).split("train"), "no subject hashed into train: pick other subject names"
    _render(_cfg(planned, out, n=2, extra=(f"paths.body_textures_dir={json.dumps(str(folder))}",)))
    for i in range(2):
        tex = read_meta(sample_paths(out, "train", i)["meta"])["body_tex"]
        assert all(v.startswith("folder:") for v in tex.values())


def test_loader_reads_rendered_dataset(planned, tmp_path):
    """The torch loader on a dataset the pipeline rendered: annotations line up with the pixels."""
    from obman_gen.loader import ObManDataset

    out = tmp_path / "ds"
    _render(_cfg(planned, out, n=2, extra=("render.body=false",)))
    ds = ObManDataset(out, split="train", mode="all")
    assert len(ds) == 2
    item = ds[0]
    meta = read_meta(sample_paths(out, "train", 0)["meta"])
    np.testing.assert_allclose(item["joints2d"].numpy(), meta["coords_2d"], atol=1e-4)
    K = item["K"].numpy().astype(np.float64)
    pts = item["obj_points_cv"].numpy().astype(np.float64)
    uv = pts @ K.T
    uv = np.rint(uv[:, :2] / uv[:, 2:]).astype(int)
    h, w = item["obj_mask"].shape
    ok = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    # Surface points may be hidden by the hand in HO, so test against the O view's mask.
    o_mask = cv2.imread(str(sample_paths(out, "train", 0)["segm"]))[..., 2] == 100
    o_mask = cv2.dilate(o_mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert ok.any() and o_mask[uv[ok, 1], uv[ok, 0]].mean() > 0.95  # (objects may leave the frame)
    depth = item["depth"].numpy()
    assert depth[item["hand_mask"].numpy()].min() > 0.3 and depth.max() < 1.2


def _spawned_children() -> list[int]:
    from procs import worker_pids

    return worker_pids(b"multiprocessing", parent=os.getpid())


def test_dead_worker_is_replaced_and_the_shard_completes(planned, tmp_path):
    """SIGKILL the render worker mid-shard: the runner starts a new one for the rest."""
    import threading

    from render.shard import render_shard

    out = tmp_path / "ds"
    cfg = _cfg(planned, out, n=6, extra=("render.body=false",))
    result = []
    th = threading.Thread(target=lambda: result.append(render_shard(cfg, 0, progress=False)))
    th.start()
    meta_dir = out / "train" / "meta"
    deadline = time.time() + 240
    while time.time() < deadline and not (meta_dir.is_dir() and any(meta_dir.glob("*.pkl"))):
        time.sleep(0.2)
    killed = _spawned_children()
    assert killed, "no worker process found"
    for pid in killed:
        os.kill(pid, signal.SIGKILL)
    done_at_kill = len(list(meta_dir.glob("*.pkl")))
    th.join(timeout=400)
    assert done_at_kill < 6, "the worker finished before it was killed; the test proves nothing"
    assert result and not result[0].failed and result[0].rendered == 6
    rep = verify_dataset(out)
    assert rep.ok, rep.problems
    assert rep.samples == {"train": 6}
