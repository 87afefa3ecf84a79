"""A ShapeNet-layout object planned and rendered for real: the dataset keeps ShapeNet's own
normalised coordinates (model_normalized, the model id as sample id) and the manifest's real-world
scale goes into affine_transform and obj_scale (the ShapeNet branch of render/sample.py)."""
from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
import trimesh

pytest.importorskip("bpy")

from shapenet_tree import BOTTLE, cylinder_uv, normalise, write_shapenet_obj  # noqa: E402
from tiny_pipeline import render_cfg, tiny_planner  # noqa: E402

from grasp_planner.run import plan_manifest  # noqa: E402
from obman_gen.dataset.layout import sample_paths  # noqa: E402
from obman_gen.dataset.verify import verify_dataset  # noqa: E402
from obman_gen.dataset.writer import read_meta  # noqa: E402
from obman_gen.objects.manifest import build_object_manifest  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]


def test_shapenet_object_is_rendered_at_its_manifest_scale(tmp_path, hand_model):
    sn = tmp_path / "ShapeNetCore.v2"
    cyl = trimesh.creation.cylinder(radius=0.25, height=1.0, sections=24)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # ShapeNet: +y up
    cyl = normalise(cyl)
    cyl.apply_scale(0.9)  # a normalised frame whose diagonal is not exactly 1 (as after a repair drops a part)
    write_shapenet_obj(sn / BOTTLE / "9c1bottle", cyl, cylinder_uv(cyl))
    man = tmp_path / "manifests"
    build_object_manifest(out_dir=man, mesh_dir=tmp_path / "meshes", base_seed=0, per_category=0,
                          categories=("bottle",), shapenet_root=sn, split_fractions=(1.0, 0.0, 0.0), verbose=False)
    rec = json.loads((man / "objects.jsonl").read_text().splitlines()[1])
    assert rec["source"] == "shapenet" and rec["id"] == f"shapenet/{BOTTLE}/9c1bottle"
    summary = plan_manifest(man / "objects.jsonl", man / "grasps", 0, ids=[rec["id"]],
                             params=tiny_planner(n_chains=12, n_steps=90))
    assert summary.planned == 1 and summary.kept >= 1, summary

    from render.shard import render_shard

    out = tmp_path / "ds"
    cfg = render_cfg(man, out, n_train=2, extra=("render.body=false",))
    s = render_shard(cfg, 0, progress=False, in_process=True)
    assert s.rendered == 2 and not s.failed
    rep = verify_dataset(out, hand=hand_model)  # includes: the model, moved by affine_transform, on its pixels
    assert rep.ok, rep.problems
    for i in range(2):
        meta = read_meta(sample_paths(out, "train", i)["meta"])
        assert meta["class_id"] == BOTTLE and meta["sample_id"] == "9c1bottle"
        assert meta["obj_path"].startswith(f"objects/{BOTTLE}/9c1bottle/models/model_normalized")
        assert meta["obj_scale"] == pytest.approx(rec["scale"], rel=1e-6)
        A = np.asarray(meta["affine_transform"], np.float64)
        assert abs(np.linalg.det(A[:3, :3])) ** (1 / 3) == pytest.approx(rec["scale"], rel=1e-5)
        model = pickle.loads((out / meta["obj_path"]).with_suffix(".pkl").read_bytes())
        v = np.asarray(model["vertices"], np.float64)
        # The model's own normalised coordinates (not metres, not renormalised to a unit diagonal).
        np.testing.assert_allclose(v.min(0), cyl.bounds[0], atol=2e-3)
        np.testing.assert_allclose(v.max(0), cyl.bounds[1], atol=2e-3)
