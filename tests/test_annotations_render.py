"""The added annotations on real tiny Blender renders: contact maps against the planner's contacts,
several views of one grasp agreeing in world coordinates, resume of a view, verify and the loader
on datasets with and without the added keys."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from obman_gen.config import load_config
from obman_gen.dataset.layout import BOX_KEYS, CONTACT_KEYS, VIEW_KEYS, VISIBILITY_KEYS
from obman_gen.dataset.layout import sample_paths
from obman_gen.dataset.verify import verify_dataset
from obman_gen.dataset.writer import read_meta

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]
ADDED = CONTACT_KEYS + VISIBILITY_KEYS + BOX_KEYS + VIEW_KEYS


def _cfg(root: Path, out: Path, n: int, views: int = 1, extra: tuple[str, ...] = ()):
    return load_config(None, [
        f"paths.manifests_dir={json.dumps(str(root / 'manifests'))}", f"paths.out_dir={json.dumps(str(out))}",
        f"render.n_train={n}", "render.n_val=0", "render.n_test=0", f"render.shard_size={n}",
        "render.width=40", "render.height=40", "render.cycles_samples=1", "render.denoise=false",
        "render.min_hand_pixels=10", "render.min_obj_pixels=10", f"render.views_per_scene={views}", *extra,
    ])


def _render(cfg):
    from render.shard import render_shard

    return render_shard(cfg, 0, progress=False, in_process=True)


def _world(meta: dict, points: np.ndarray) -> np.ndarray:
    Wi = np.linalg.inv(np.asarray(meta["world_to_cam"], np.float64))
    return np.asarray(points, np.float64) @ Wi[:3, :3].T + Wi[:3, 3]


@pytest.fixture(scope="module")
def multiview(planned_objects, tmp_path_factory, hand_model):
    out = tmp_path_factory.mktemp("multiview") / "ds"
    summary = _render(_cfg(planned_objects, out, n=4, views=4))
    assert summary.rendered == 4 and not summary.failed
    return planned_objects, out


def test_four_views_agree_in_world_coordinates(multiview, hand_model):
    _, out = multiview
    rep = verify_dataset(out, hand=hand_model)
    assert rep.ok, rep.problems
    metas = [read_meta(sample_paths(out, "train", i)["meta"]) for i in range(4)]
    assert [m["scene_id"] for m in metas] == [0] * 4 and [m["view_index"] for m in metas] == [0, 1, 2, 3]
    assert len({(m["object_id"], m["grasp_index"], m["attempt"], m["bg_path"]) for m in metas}) == 1
    pts = np.asarray(read_meta(out / Path(metas[0]["obj_path"]).parent / "surface_points.pkl"), np.float64)
    ref = metas[0]
    for m in metas[1:]:
        for key in ("verts_3d", "coords_3d"):
            assert np.abs(_world(m, m[key]) - _world(ref, ref[key])).max() < 1e-6, key
        A, A0 = np.asarray(m["affine_transform"], np.float64), np.asarray(ref["affine_transform"], np.float64)
        obj, obj0 = pts @ A[:3, :3].T + A[:3, 3], pts @ A0[:3, :3].T + A0[:3, 3]
        assert np.abs(_world(m, obj) - _world(ref, obj0)).max() < 1e-6
        # distances do not depend on the camera; the cameras do differ
        np.testing.assert_allclose(m["hand_obj_dist"], ref["hand_obj_dist"], atol=1e-6)
        assert np.abs(m["world_to_cam"][:3, :3] - ref["world_to_cam"][:3, :3]).max() > 1e-2
        assert 0.5 <= m["z"] <= 0.8
    # the embedded body, posed from each view's own parameters, is one body in the world
    from obman_gen.body.body_file import embedded_body

    body = embedded_body()
    posed = [_world(m, body.pose(m["body_pose"][None], m["body_root_rot"][None], m["body_root_trans"][None])[0][0])
             for m in metas]
    assert max(np.abs(p - posed[0]).max() for p in posed[1:]) < 1e-5  # float32 parameters
    segms = [np.asarray(__import__("cv2").imread(str(sample_paths(out, "train", i)["segm"]))) for i in range(4)]
    assert all((s[..., 0] == 100).any() for s in segms)
    assert len({s.tobytes() for s in segms}) == 4


def test_smplh_views_keep_the_body_in_the_world(planned_objects, tmp_path, hand_model):
    pytest.importorskip("smplx")
    from obman_gen.body.body_file import embedded_body
    from obman_gen.body.smplh import load_smplh
    from obman_gen.body.smplh_export import write_embedded_smplh

    models = tmp_path / "smplh"
    write_embedded_smplh(models, embedded_body(), hand_model, gender="female", hand_scale=1.04)
    out = tmp_path / "smplh_views"
    cfg = _cfg(planned_objects, out, n=2, views=2, extra=(f"paths.smplh_dir={json.dumps(str(models))}",))
    assert _render(cfg).rendered == 2
    assert verify_dataset(out, hand=hand_model).ok
    body = load_smplh(models, "female")
    metas = [read_meta(sample_paths(out, "train", i)["meta"]) for i in range(2)]
    joints = []
    for m in metas:  # each view's SMPL+H parameters pose the body its full_body_3d describes
        o = body.pose(m["smplh_body_pose"], m["smplh_right_hand_pose"], m["smplh_global_orient"], m["smplh_transl"],
                      mano_right_hand=False)
        assert np.abs(o.joints[0, :22] - m["full_body_3d"]).max() < 1e-4
        assert np.array_equal(m["pose"][:3], m["smplh_global_orient"]) and np.array_equal(m["trans"], m["smplh_transl"])
        joints.append(_world(m, m["full_body_3d"]))
        assert np.abs(_world(m, m["verts_3d"]) - _world(metas[0], metas[0]["verts_3d"])).max() < 1e-6
    assert np.abs(joints[1] - joints[0]).max() < 1e-5


def test_a_view_rerendered_alone_is_the_same(multiview):
    planned, out = multiview
    copy = out.parent / "resumed"
    shutil.copytree(out, copy)
    p = sample_paths(copy, "train", 2)
    before = read_meta(p["meta"])
    for f in p.values():
        f.unlink()
    (copy / "shards" / "shard_0000.json").unlink()
    summary = _render(_cfg(planned, copy, n=4, views=4))  # a fresh renderer: the scene comes from view 0's meta
    assert summary.rendered == 1 and summary.resumed == 3
    after = read_meta(p["meta"])
    assert sorted(after) == sorted(before)
    for k, v in before.items():
        if isinstance(v, np.ndarray):
            assert np.array_equal(v, after[k], equal_nan=True), k
    assert p["segm"].read_bytes() == sample_paths(out, "train", 2)["segm"].read_bytes()


def test_contact_map_matches_the_planners_contacts(planned_objects, tmp_path, hand_model):
    out = tmp_path / "k1"
    assert _render(_cfg(planned_objects, out, n=2)).rendered == 2
    for i in range(2):
        m = read_meta(sample_paths(out, "train", i)["meta"])
        assert m["scene_id"] == i and m["view_index"] == 0 and m["views_per_scene"] == 1
        g = json.loads((planned_objects / "manifests" / "grasps" / f"{m['object_id']}.json").read_text())
        g = g["grasps"][m["grasp_index"]]
        d = m["hand_obj_dist"]
        names = list(hand_model.joint_names)
        for link, mm in zip(g["links_in_contact"], g["contact_distances_mm"]):
            part = d[hand_model.part_labels == names.index(link)]
            # the planner measured the same skinned hand against the same mesh: each credited part's
            # vertex nearest the surface (exact unsigned distance, signed), rounded to 1e-3 mm
            k = np.argmin(np.abs(part))
            assert part[k] == pytest.approx(mm / 1e3, abs=1e-5), link
        if g["penetration_mm"] > 0:  # and its deepest vertex inside the object
            assert d.min() == pytest.approx(-g["penetration_mm"] / 1e3, abs=1e-5)
        touching = np.isin(hand_model.part_labels, [names.index(x) for x in g["links_in_contact"]])
        assert m["hand_contact"].any() and np.median(d[~touching]) > 0.01


def test_loader_returns_the_added_fields_and_old_datasets_still_load(multiview, tmp_path, hand_model):
    from obman_gen.loader.dataset import ObManDataset
    from obman_gen.loader.errors import ObManSampleError

    _, out = multiview
    ds = ObManDataset(out, fields=("contacts", "visibility", "boxes", "views"), n_obj_points=50)
    item = ds[1]
    meta = read_meta(sample_paths(out, "train", 1)["meta"])
    assert item["scene_id"] == 0 and item["view_index"] == 1
    assert item["hand_obj_dist"].shape == (778,) and item["hand_contact"].dtype.is_floating_point is False
    assert item["obj_points_hand_dist"].shape == (50,)
    from obman_gen.geometry.distance import signed_distance

    # the distances returned are those of the object points returned beside them
    d = signed_distance(item["obj_points"].numpy(), item["verts3d"].numpy(), hand_model.faces)
    np.testing.assert_allclose(item["obj_points_hand_dist"].numpy(), d, atol=1e-5)
    np.testing.assert_array_equal(item["hand_box"].numpy(), meta["hand_box"])
    assert item["joints_visibility"].tolist() == meta["keypoint_visibility"].tolist()
    # boxes contain the masks the loader returns
    x0, y0, x1, y1 = item["hand_box"].numpy()
    rows, cols = np.nonzero(item["hand_mask"].numpy())
    assert cols.min() >= x0 and cols.max() < x1 and rows.min() >= y0 and rows.max() < y1
    # a crop moves the boxes with the image
    crop = ObManDataset(out, fields=("boxes",), crop="hand", image_size=64)[1]
    rows, cols = np.nonzero(crop["hand_mask"].numpy())
    bx = crop["hand_box"].numpy()
    # nearest warp: an output pixel is in the mask when its centre maps into a mask pixel of the source
    assert cols.min() + 0.5 >= bx[0] - 1e-4 and cols.max() + 0.5 <= bx[2] + 1e-4
    assert rows.min() + 0.5 >= bx[1] - 1e-4 and rows.max() + 0.5 <= bx[3] + 1e-4
    # a dataset without the added keys (older, or the original ObMan) loads and verifies
    old = tmp_path / "old"
    shutil.copytree(out, old)
    shutil.rmtree(old / "shards")
    from obman_gen.atomic import write_pickle

    for i in range(4):
        p = sample_paths(old, "train", i)["meta"]
        m = read_meta(p)
        write_pickle(p, {k: v for k, v in m.items() if k not in ADDED + ("view_attempt",)}, protocol=2)
    assert verify_dataset(old).ok
    assert len(ObManDataset(old)) == 4 and "hand_obj_dist" not in ObManDataset(old)[0]
    with pytest.raises(ObManSampleError, match="hand_obj_dist"):  # each sample says so when read
        ObManDataset(old, fields=("contacts",))[0]


def test_verify_catches_tampered_annotations(multiview, tmp_path):
    from obman_gen.atomic import write_pickle

    _, out = multiview
    bad = tmp_path / "bad"
    shutil.copytree(out, bad)
    shutil.rmtree(bad / "shards")
    edits = {0: ("hand_obj_dist", lambda v: v + np.float32(0.003)), 1: ("keypoint_visibility", lambda v: (v + 1) % 5),
             2: ("obj_box", lambda v: v + np.float32(1)), 3: ("obj_points_hand_dist", lambda v: v * np.float32(1.5))}
    for i, (key, f) in edits.items():
        p = sample_paths(bad, "train", i)["meta"]
        m = read_meta(p)
        m[key] = f(m[key])
        if key == "hand_obj_dist":
            m["hand_contact"] = m[key] < 0.002  # consistent with the distances, yet not with the meshes
        write_pickle(p, m, protocol=2)
    probs = verify_dataset(bad).problems
    for i, (key, _) in edits.items():
        assert any(f"train/{i:08d}" in p and key in p for p in probs), (key, probs)


def test_views_of_a_scene_without_an_accepted_attempt_fail_at_once(planned_objects, tmp_path):
    """View 0's search finds no scene (a hand-pixel threshold no 40 px frame meets): the scene's
    later views fail with the reason, without path-tracing the same failing search again."""
    from render.sample import RejectedAll, SampleRenderer

    cfg = _cfg(planned_objects, tmp_path / "ds", n=2, views=2,
               extra=("render.min_hand_pixels=100000", "render.max_attempts=2", "render.prepass=false",
                      "render.body=false"))  # no body: every attempt reaches Cycles
    r = SampleRenderer(cfg, "train")
    calls = []
    real = r.engine.render

    def counted(scene, views, **kw):
        calls.append(views)
        return real(scene, views=views, **kw)

    r.engine.render = counted
    try:
        with pytest.raises(RejectedAll, match="all 2 attempts rejected"):
            r.render_index(0)
        assert len(calls) == 2  # view 0 path-traced both attempts (HO only: the early hand check)
        with pytest.raises(RejectedAll, match="scene 0 has no accepted attempt"):
            r.render_index(1)
        assert len(calls) == 2
    finally:
        r.close()
