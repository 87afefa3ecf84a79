"""The SMPL+H render path end to end with real Blender renders at tiny sizes.

The SMPL+H file is fabricated: an SMPL+H-format export of the embedded body holding the embedded
hand (:mod:`obman_gen.body.smplh_export`) that ``smplx`` loads like the real model. Its right hand
is the MANO-format hand scaled by :data:`HAND_SCALE` about the wrist, so (as with the real SMPL+H)
the hand that renders differs from the MANO hand and the Procrustes carry is not the identity.
"""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh

pytest.importorskip("smplx")

from tiny_pipeline import render_shard0 as _render  # noqa: E402
from tiny_pipeline import shard_cfg as _cfg  # noqa: E402

from grasp_planner.grasp_file import grasp_path, read_grasp_file  # noqa: E402
from obman_gen.body.smplh import SJ, SMPLHFileError, hand_joint_correspondence, load_smplh, procrustes  # noqa: E402
from obman_gen.dataset.layout import sample_paths  # noqa: E402
from obman_gen.dataset.verify import verify_dataset  # noqa: E402
from obman_gen.dataset.writer import read_meta  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

HAND_SCALE = 1.04
N = 3
SIZE = 64


@pytest.fixture(scope="module")
def smplh_dir(tmp_path_factory, hand_model):
    from obman_gen.body.smplh_export import write_embedded_smplh
    from obman_gen.body.body_file import embedded_body

    d = tmp_path_factory.mktemp("smplh_models")
    write_embedded_smplh(d, embedded_body(), hand_model, gender="female", hand_scale=HAND_SCALE)
    return d


@pytest.fixture(scope="module")
def smplh_body(smplh_dir):
    return load_smplh(smplh_dir, "female")


def _smplh_cfg(root: Path, out: Path, smplh_dir: Path, n: int = N, extra: tuple[str, ...] = ()):
    return _cfg(root, out, n=n, extra=(f"paths.smplh_dir={json.dumps(str(smplh_dir))}", f"render.width={SIZE}",
                                       f"render.height={SIZE}", *extra))


@pytest.fixture(scope="module")
def rendered(planned, smplh_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("smplh_render") / "ds"
    summary = _render(_smplh_cfg(planned, out, smplh_dir))
    return out, summary


def _posed(body, meta):
    """SMPL+H posed from the meta's parameters, independently of the renderer."""
    return body.pose(meta["smplh_body_pose"], meta["smplh_right_hand_pose"], meta["smplh_global_orient"],
                     meta["smplh_transl"], mano_right_hand=False)


def _right_hand_verts(body) -> np.ndarray:
    dom = np.argmax(body.lbs_weights, axis=1)
    return (dom == SJ["right_wrist"]) | (dom >= SJ["right_index1"])


def _project(meta, pts: np.ndarray) -> np.ndarray:
    K = np.asarray(meta["cam_intr"], np.float64)
    uv = (pts * np.array([1.0, -1.0, -1.0])) @ K.T
    return np.rint(uv[:, :2] / uv[:, 2:]).astype(int)


def _on_mask(uv: np.ndarray, mask: np.ndarray) -> float:
    h, w = mask.shape
    ok = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    assert ok.sum() > 20
    return float(mask[uv[ok, 1], uv[ok, 0]].mean())


def test_smplh_shard_renders_valid_samples(rendered, hand_model):
    out, summary = rendered
    assert summary.rendered == N and not summary.failed
    rep = verify_dataset(out, hand=hand_model)  # includes: hand_pose/hand_trans reproduce verts_3d
    assert rep.ok, rep.problems
    for i in range(N):
        meta = read_meta(sample_paths(out, "train", i)["meta"])
        assert meta["body_model"] == "smplh" and meta["smplh_gender"] == "female"
        assert meta["verts_3d"].shape == (hand_model.n_verts, 3)  # MANO topology, not SMPL+H's
        assert meta["pose"].shape == (156,) and meta["full_body_2d"].shape == (22, 2)
        assert meta["hand_texture"] is None  # SMPL+H's flat skin shows, not a MANO texture
    from obman_gen.loader import ObManDataset

    item = ObManDataset(out, split="train", mode="all")[0]  # the loader reads it as any ObMan sample
    assert tuple(item["verts3d"].shape) == (hand_model.n_verts, 3) and tuple(item["shape"].shape) == (10,)


def test_segmentation_comes_from_the_smplh_mesh(rendered, smplh_body):
    out, _ = rendered
    hand_v = _right_hand_verts(smplh_body)
    body_labels = set(range(1, 25)) - {22, 24}
    for i in range(N):
        p = sample_paths(out, "train", i)
        segm, meta = cv2.imread(str(p["segm"])), read_meta(p["meta"])
        ho, h, o = segm[..., 0], segm[..., 1], segm[..., 2]
        assert np.isin(ho, [22, 24]).any() and (ho == 100).any()
        assert np.isin(h, [22, 24]).any() and not (h == 100).any()  # H: object hidden, hand and body shown
        assert not np.isin(o, list(range(1, 25))).any()  # O: the whole SMPL+H (with its hand) hidden
        # The hand pixels are where SMPL+H's posed right hand projects.
        verts = _posed(smplh_body, meta).verts[0]
        hand_px = cv2.dilate(np.isin(h, [22, 24]).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        assert _on_mask(_project(meta, verts[hand_v]), hand_px | np.isin(h, list(body_labels))) > 0.95
        foot = np.zeros_like(hand_px)
        uv = _project(meta, verts[hand_v])
        ok = (uv >= 0).all(1) & (uv < SIZE).all(1)
        foot[uv[ok, 1], uv[ok, 0]] = True
        foot = cv2.dilate(foot.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        assert foot[np.isin(h, [22, 24])].mean() > 0.95


def test_object_is_carried_by_the_procrustes_fit(rendered, planned, smplh_body, hand_model):
    out, _ = rendered
    from obman_gen.objects.library import ObjectLibrary

    lib = ObjectLibrary(planned / "manifests" / "objects.jsonl")
    hv = _right_hand_verts(smplh_body)
    mi, si = hand_joint_correspondence(hand_model.joint_names)
    for i in range(N):
        meta = read_meta(sample_paths(out, "train", i)["meta"])
        doc = read_grasp_file(grasp_path(planned / "manifests" / "grasps", meta["object_id"]))
        g = doc["grasps"][meta["grasp_index"]]
        mano = hand_model.forward(pose=np.asarray(g["mano_pose"])[None], trans=np.asarray(g["mano_trans"])[None])
        s = meta["obj_scale"]
        T = np.asarray(meta["affine_transform"], np.float64) @ np.diag([1 / s, 1 / s, 1 / s, 1.0])
        move = lambda x: x @ T[:3, :3].T + T[:3, 3]  # noqa: E731  object frame -> camera
        # The MANO annotations keep the planned grasp: they move with the object.
        np.testing.assert_allclose(meta["verts_3d"], move(mano.verts[0]), atol=2e-5)
        posed = _posed(smplh_body, meta)
        J = posed.joints[0]
        # The object sits exactly at the Procrustes optimum of the MANO joints onto SMPL+H's hand joints ...
        R, t = procrustes(move(mano.joints[0])[mi], J[si])
        np.testing.assert_allclose(R, np.eye(3), atol=2e-5)
        np.testing.assert_allclose(t, 0.0, atol=2e-6)
        # ... which is a real move here (the SMPL+H hand is not the MANO hand: joints 1-2 mm apart) ...
        carry = np.asarray(meta["smplh_carry"], np.float64)
        assert np.abs(carry - np.eye(4)).max() > 2e-4 and meta["smplh_hand_fit_rmse"] > 1e-3
        # ... joint by joint within the 4% size difference (fingers mapped by name, not by position) ...
        carried = hand_model.forward(pose=meta["hand_pose"][None].astype(float),
                                     trans=meta["hand_trans"][None].astype(float))
        assert np.linalg.norm(carried.joints[0, mi] - J[si], axis=1).max() < 0.005
        # ... with SMPL+H's hand root on the optical axis at depth z.
        np.testing.assert_allclose(J[SJ["right_middle1"]], [0.0, 0.0, -meta["z"]], atol=1e-5)
        # The object stays in contact with the SMPL+H hand (as close as the planned grasp, plus the fit).
        mesh = lib.load(meta["object_id"])
        pts = move(trimesh.sample.sample_surface(mesh, 4000, seed=0)[0])
        hand_pts = posed.verts[0][hv]
        gap_smplh = float(np.min(np.linalg.norm(pts[:, None] - hand_pts[None, ::4], axis=2)))
        gap_mano = float(np.min(np.linalg.norm(pts[:, None] - meta["verts_3d"][None, ::4].astype(float), axis=2)))
        assert gap_smplh < gap_mano + 0.006 and gap_smplh < 0.01, (gap_smplh, gap_mano)


def test_meta_hand_projects_onto_the_rendered_hand(rendered):
    """Each annotated MANO vertex lands on the rendered (SMPL+H) hand, or behind something nearer."""
    from obman_gen.dataset.verify import read_depth_exr

    out, _ = rendered
    for i in range(N):
        p = sample_paths(out, "train", i)
        segm, meta = cv2.imread(str(p["segm"])), read_meta(p["meta"])
        v = meta["verts_3d"].astype(float)
        uv = _project(meta, v)
        ok = (uv >= 0).all(1) & (uv < SIZE).all(1)
        assert ok.mean() > 0.9
        hand_px = cv2.dilate(np.isin(segm[..., 1], [22, 24]).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        depth_h = read_depth_exr(p["depth_exr"], segm.shape[:2])["H"]  # planar depth (m) of the H view, 0 = background
        on_hand = hand_px[uv[ok, 1], uv[ok, 0]]
        d = depth_h[uv[ok, 1], uv[ok, 0]]
        hidden = (d > 0) & (d < -v[ok, 2] - 0.004)  # the hand's own far side, or the body in front
        assert on_hand.mean() > 0.5 and (on_hand | hidden).mean() > 0.97, (on_hand.mean(), (on_hand | hidden).mean())


def _sampler(planned, smplh_dir, z_range, mocap=None):
    from obman_gen.backgrounds import library_from_config
    from obman_gen.hand import load_hand_model
    from obman_gen.objects.library import ObjectLibrary
    from render.sampling import GraspIndex, SceneSampler

    cfg = _smplh_cfg(planned, planned / "unused", smplh_dir)
    model = load_hand_model("right")
    lib = ObjectLibrary(planned / "manifests" / "objects.jsonl")
    return SceneSampler(model, lib, GraspIndex(lib, planned / "manifests" / "grasps", model, "train"),
                        library_from_config(cfg), "train", z_range=z_range, body=True, smplh_dir=str(smplh_dir),
                        mocap=mocap)


def test_scenes_hold_smplh_not_the_mano_mesh_and_reject_bodies_near_the_camera(planned, smplh_dir,
                                                                                tmp_path):
    from obman_gen.body.mocap import split_of
    from render.body_scene import BodyCoversCamera

    name = next(f"seq{k}.npz" for k in range(100) if split_of(tmp_path / f"seq{k}.npz") == "train")
    frames = np.random.default_rng(0).normal(scale=0.2, size=(7, 156))
    np.savez(tmp_path / name, poses=frames, mocap_framerate=30.0)
    s = _sampler(planned, smplh_dir, (0.5, 0.8), mocap=str(tmp_path / name))
    kept = 0
    for seed in range(12):  # ~40% of random poses reach the camera, as with the embedded body
        try:
            sc = s.sample(np.random.default_rng(seed), seed)
        except BodyCoversCamera:
            continue
        kept += 1
        assert [m.role for m in sc.scene.meshes] == ["object", "body"]
        body = sc.scene.meshes[1]
        assert {22, 24} <= set(np.unique(body.face_labels()))
        assert (body.vertices[:, 2] < -0.1).all()
        bp = sc.annotations["body_meta"]["smplh_body_pose"].reshape(1, 63)
        assert np.abs(frames[:, 3:66] - bp).max(1).min() < 1e-6  # a MoCap frame, as it is
    assert kept >= 4
    near = _sampler(planned, smplh_dir, (0.06, 0.07))  # the hand itself within 10 cm of the camera
    for seed in range(3):
        with pytest.raises(BodyCoversCamera, match="body_covers_camera"):
            near.sample(np.random.default_rng(seed), seed)


def test_missing_or_garbled_smplh_file_is_named_with_the_fix(planned, tmp_path):
    from render.shard import render_shard

    with pytest.raises(SMPLHFileError) as e:
        render_shard(_smplh_cfg(planned, tmp_path / "a", tmp_path / "nowhere"), 0, progress=False, in_process=True)
    msg = str(e.value)
    assert "nowhere" in msg and "mano.is.tue.mpg.de" in msg and "paths.smplh_dir" in msg and "embedded" in msg
    models = tmp_path / "models"
    (models / "smplh").mkdir(parents=True)
    for name in ("SMPLH_FEMALE.pkl", "SMPLH_MALE.npz"):
        bad = models / "smplh" / name
        bad.write_bytes(b"this is not a model")
        with pytest.raises(SMPLHFileError) as e:
            render_shard(_smplh_cfg(planned, tmp_path / name, models), 0, progress=False, in_process=True)
        msg = str(e.value)
        assert str(bad) in msg and "mano.is.tue.mpg.de" in msg and "paths.smplh_dir" in msg, msg
        bad.unlink()
