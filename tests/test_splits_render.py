"""Train, val and test rendered for real: each split's samples use only that split's objects and
background images (splits by object instance and by image), and the dataset verifies."""
from __future__ import annotations


import pytest

pytest.importorskip("bpy")

from grasp_planner.run import plan_manifest  # noqa: E402
from obman_gen.backgrounds import library_from_config  # noqa: E402
from obman_gen.dataset.layout import sample_paths  # noqa: E402
from obman_gen.dataset.verify import verify_dataset  # noqa: E402
from obman_gen.dataset.writer import read_meta  # noqa: E402
from obman_gen.objects.library import ObjectLibrary  # noqa: E402
from obman_gen.objects.manifest import build_object_manifest  # noqa: E402
from tiny_pipeline import render_cfg, tiny_planner  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]


def test_val_and_test_splits_render_from_their_own_objects_and_backgrounds(tmp_path, hand_model):
    man = tmp_path / "manifests"
    build_object_manifest(out_dir=man, mesh_dir=tmp_path / "meshes", base_seed=0, per_category=3,
                          categories=("can",), split_fractions=(0.2, 0.2, 0.6), verbose=False)
    lib = ObjectLibrary(man / "objects.jsonl")
    by_split = {s: set(lib.ids(split=s)) for s in ("train", "val", "test")}
    assert all(len(v) == 1 for v in by_split.values()), by_split  # one object per split (seed 0)
    assert plan_manifest(man / "objects.jsonl", man / "grasps", 0, params=tiny_planner()).planned == 3

    from render.shard import render_shard

    out = tmp_path / "ds"
    cfg = render_cfg(man, out, n_train=1, n_val=1, n_test=1, shard_size=1, extra=("render.body=false",))
    for shard in range(3):  # the plan: train, val, test
        s = render_shard(cfg, shard, progress=False, in_process=True)
        assert s.rendered == 1 and not s.failed
    rep = verify_dataset(out, hand=hand_model)
    assert rep.ok, rep.problems
    assert rep.samples == {"train": 1, "val": 1, "test": 1}
    bgs = library_from_config(cfg)
    for split in ("train", "val", "test"):
        meta = read_meta(sample_paths(out, split, 0)["meta"])
        assert meta["split"] == split and meta["object_id"] in by_split[split], (split, meta["object_id"])
        own = {src.path_of(k) for src in bgs.sources for k in src.ids(split)}
        assert meta["bg_path"] in own, (split, meta["bg_path"])
    seeds = {read_meta(sample_paths(out, s, 0)["meta"])["seed"] for s in ("train", "val", "test")}
    assert len(seeds) == 3  # index 0 of each split is its own sample
