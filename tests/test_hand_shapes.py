"""Shaped hands in the renderer: a grasp carrying ``betas`` renders the hand of that shape (stills,
other views of a scene, clip frames), its meta's ``shape`` is the grasp's, and the meta's pose,
shape and translation reproduce the stored vertices (the camera-frame translation is taken about the
shaped hand's own rest wrist: the mean hand's would put it millimetres off)."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from obman_gen.checksums import seal
from obman_gen.dataset.layout import sample_paths
from obman_gen.dataset.writer import read_meta
from tiny_pipeline import render_cfg, render_shard0

BETAS = np.array([1.5, -1.0, 0.8, 0.0, 0.5, -0.5, 0.3, 0.0, -0.2, 0.1])


@pytest.fixture(scope="module")
def shaped_manifests(planned, tmp_path_factory):
    """The render tests' planned objects with every grasp given the shape BETAS."""
    root = tmp_path_factory.mktemp("shaped")
    shutil.copytree(planned / "manifests", root / "manifests")
    if (planned / "meshes").is_dir():
        shutil.copytree(planned / "meshes", root / "meshes")
    for p in (root / "manifests" / "grasps").rglob("*.json"):
        doc = json.loads(p.read_text())
        for g in doc.get("grasps", []):
            g["betas"] = BETAS.tolist()
        p.write_text(json.dumps(seal(doc)))  # as a planner with shapes would have sealed it
    return root / "manifests"


def _check(out, n, hand_model):
    from obman_gen.dataset.verify import verify_dataset

    mean_J0 = hand_model.rest_joints[0]
    shaped_J0 = hand_model.rest_joints_of(BETAS)[0]
    assert np.linalg.norm(shaped_J0 - mean_J0) > 1e-4  # the two wrists differ: a wrong one shows at 1e-5
    for i in range(n):
        m = read_meta(sample_paths(out, "train", i)["meta"])
        assert np.allclose(m["shape"], BETAS, atol=1e-6)
        fwd = hand_model.forward(pose=m["hand_pose"][None].astype(float), betas=m["shape"][None].astype(float),
                                 trans=m["hand_trans"][None].astype(float)).verts[0]
        assert np.abs(fwd - m["verts_3d"]).max() < 1e-5
        mean = hand_model.forward(pose=m["hand_pose"][None].astype(float),
                                  trans=m["hand_trans"][None].astype(float)).verts[0]
        assert np.abs(mean - m["verts_3d"]).max() > 2e-3  # it is not the mean hand
    rep = verify_dataset(out, hand=hand_model)
    assert rep.problems == []


def test_stills_and_views_render_the_grasps_shape(shaped_manifests, tmp_path, hand_model):
    out = tmp_path / "ds"
    cfg = render_cfg(shaped_manifests, out, n_train=4, extra=("render.views_per_scene=2",))
    assert render_shard0(cfg).rendered == 4
    _check(out, 4, hand_model)


def test_clip_frames_render_the_grasps_shape(shaped_manifests, tmp_path, hand_model):
    out = tmp_path / "clips"
    cfg = render_cfg(shaped_manifests, out, n_train=8, extra=(
        "sequence.frames=4", "sequence.cameras=2", "sequence.fps=4", "sequence.z_min=0.5", "sequence.z_max=0.6",
        "grasps.max_penetration_mm=50", "sequence.max_lift_displacement_mm=1000"))  # planned on the mean hand
    assert render_shard0(cfg).rendered == 8
    _check(out, 8, hand_model)


def test_smplx_mano_gives_a_shaped_samples_vertices(shaped_manifests, tmp_path):
    """smplx's MANO fed the dataset's hand file, the meta's pose and the meta's shape gives the meta's
    vertices (the issue's acceptance check, on shaped samples)."""
    smplx = pytest.importorskip("smplx")
    import torch

    out = tmp_path / "ds"
    cfg = render_cfg(shaped_manifests, out, n_train=2)
    assert render_shard0(cfg).rendered == 2
    mano_root = tmp_path / "mano"
    mano_root.mkdir()
    shutil.copyfile(out / "hand_model" / "EMBEDDED_RIGHT.pkl", mano_root / "MANO_RIGHT.pkl")
    layer = smplx.MANO(str(mano_root), is_rhand=True, use_pca=False, flat_hand_mean=True)
    t = lambda a: torch.tensor(np.asarray(a, np.float32)[None])  # noqa: E731
    for i in range(2):
        m = read_meta(sample_paths(out, "train", i)["meta"])
        assert np.allclose(m["shape"], BETAS, atol=1e-6)
        v = layer(global_orient=t(m["hand_pose"][:3]), hand_pose=t(m["hand_pose"][3:]), betas=t(m["shape"]),
                  transl=t(m["hand_trans"])).vertices.detach().numpy()[0]
        assert np.abs(v - m["verts_3d"]).max() < 1e-5


@pytest.fixture(scope="module")
def shaped_plan(shaped_planned_objects):
    return shaped_planned_objects


def _obj_in(out, meta) -> tuple[np.ndarray, np.ndarray]:
    """The sample's object mesh in its camera frame (vertices (V,3) m, faces (F,3))."""
    from obman_gen.safe_pickle import safe_load

    model = safe_load(out / Path(meta["obj_path"]).with_suffix(".pkl"))
    A = np.asarray(meta["affine_transform"], np.float64)
    return np.asarray(model["vertices"], np.float64) @ A[:3, :3].T + A[:3, 3], np.asarray(model["faces"], np.int64)


def test_a_shaped_run_plans_each_grasp_on_its_own_hand(shaped_plan, hand_model):
    """hand.shape_std = 1: every kept grasp carries its own betas (the seeded draws, distinct), and on
    the hand of those betas its penetration is the file's and <= 2 mm, its credited parts touch the
    object within 2 mm and its simulated displacement is within the threshold; the mean hand in the
    same pose is another hand (millimetres away). A resumed run with another shape_std re-plans."""
    from grasp_planner.grasp_file import grasp_path, read_grasp_file
    from grasp_planner.physics import penetration_depth, surface_distance
    from grasp_planner.run import GraspWorker
    from obman_gen.objects.library import ObjectLibrary
    from obman_gen.seeding import derive_rng

    root, ids, params = shaped_plan
    lib = ObjectLibrary(root / "manifests" / "objects.jsonl")
    w = GraspWorker("right", None, root / "manifests" / "objects.jsonl")
    labels = hand_model.part_labels
    n_kept = 0
    for oid in ids:
        path = grasp_path(root / "manifests" / "grasps", oid)
        doc = read_grasp_file(path)
        assert doc["planner"]["shape_std"] == 1.0
        mesh = lib.load(oid)
        draws = [derive_rng(0, "grasps/shape/right", oid, k).standard_normal(10) for k in range(2 * params.keep)]
        gs = doc["grasps"]
        n_kept += len(gs)
        for g in gs:
            b = np.asarray(g["betas"])
            assert any(np.allclose(b, d) for d in draws)
            v = hand_model.forward(pose=np.asarray(g["mano_pose"])[None], trans=np.asarray(g["mano_trans"])[None],
                                   betas=b[None]).verts[0]
            pen = penetration_depth(v, hand_model.faces, mesh.vertices, mesh.faces)
            assert pen <= 0.002 and 1e3 * pen == pytest.approx(g["penetration_mm"], abs=1e-6)
            d = surface_distance(mesh.vertices, mesh.faces, v)
            assert all(d[labels == hand_model.joint_names.index(n)].min() <= 0.002 for n in g["links_in_contact"])
            assert g["sim_displacement_mm"] is not None and g["sim_displacement_mm"] <= 30.0
            mean = hand_model.forward(pose=np.asarray(g["mano_pose"])[None],
                                      trans=np.asarray(g["mano_trans"])[None]).verts[0]
            assert np.abs(mean - v).max() > 2e-3
        if len(gs) > 1:
            assert not np.allclose(gs[0]["betas"], gs[1]["betas"])
        assert w.is_done(oid, path, None, 1.0)
        assert not w.is_done(oid, path, None, 0.0)
    assert n_kept >= 2


def test_a_shaped_run_renders_its_shapes_without_penetration(shaped_plan, tmp_path, hand_model):
    """Samples rendered from the shaped run: the meta's shape is a planned grasp's betas, MANO(pose,
    shape) is the stored hand, the hand penetrates the posed object <= 2 mm, and verify passes."""
    from grasp_planner.physics import penetration_depth
    from obman_gen.dataset.verify import verify_dataset

    root, ids, _ = shaped_plan
    planned_betas = [np.asarray(g["betas"]) for p in (root / "manifests" / "grasps").rglob("*.json")
                     for g in json.loads(p.read_text())["grasps"]]
    out = tmp_path / "ds"
    assert render_shard0(render_cfg(root / "manifests", out, n_train=3)).rendered == 3
    for i in range(3):
        m = read_meta(sample_paths(out, "train", i)["meta"])
        assert any(np.allclose(m["shape"], b, atol=1e-6) for b in planned_betas)
        fwd = hand_model.forward(pose=m["hand_pose"][None].astype(float), betas=m["shape"][None].astype(float),
                                 trans=m["hand_trans"][None].astype(float)).verts[0]
        assert np.abs(fwd - m["verts_3d"]).max() < 1e-5
        ov, of = _obj_in(out, m)
        assert penetration_depth(np.asarray(m["verts_3d"], np.float64), hand_model.faces, ov, of) <= 0.002 + 1e-5
    assert verify_dataset(out, hand=hand_model).problems == []


def test_the_planners_rigid_hand_takes_the_shape(hand_model):
    """The rigid hand the search collides is built on the shape it is given (zero betas: the mean hand)."""
    from grasp_planner.rigid_hand import RigidHand

    mean, shaped = RigidHand.from_model(hand_model), RigidHand.from_model(hand_model, BETAS)
    assert np.abs(mean.rest_joints - shaped.rest_joints).max() > 1e-3
    assert np.allclose(mean.rest_joints, RigidHand.from_model(hand_model, np.zeros(10)).rest_joints)


def test_a_grasp_file_with_bad_betas_is_refused_naming_the_file(tmp_path):
    """betas that are not 10 finite numbers within +-MAX_ABS_BETA: the file is damaged, named, and
    the message says how to plan it again; 10 numbers read, and a grasp without betas is the mean hand."""
    from grasp_planner.grasp_file import MAX_ABS_BETA, GraspFileDamaged, read_grasp_file, write_grasp_file

    def _grasp(**extra) -> dict:
        return {"mano_pose": [0.0] * 48, "mano_trans": [0.0] * 3, "epsilon": 0.1, **extra}

    def _doc(grasps: list[dict]) -> dict:
        return {"object_id": "x", "hand": {}, "object_mesh": {}, "grasps": grasps}

    path = tmp_path / "grasps" / "procedural" / "can" / "000001.json"
    write_grasp_file(path, _doc([_grasp(betas=BETAS.tolist()), _grasp()]))
    assert read_grasp_file(path)["grasps"][0]["betas"] == BETAS.tolist()
    for bad in ([0.0] * 9, [float("nan")] * 10, [MAX_ABS_BETA + 1.0] + [0.0] * 9, "flat", [None] * 10):
        write_grasp_file(path, _doc([_grasp(betas=bad)]))
        with pytest.raises(GraspFileDamaged, match=r"000001\.json.*'betas' is not a list of 10 numbers"):
            read_grasp_file(path)
