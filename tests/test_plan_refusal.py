"""The render plan (``manifests/render_plan.json``) is never rewritten under a started dataset: a
configuration with another plan is refused before the file is touched; a plan file that merely
differs (a dataset not started yet) is rewritten, with a warning. No Blender needed."""
from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from obman_gen.config import load_config
from obman_gen.dataset.fabricate import fabricate_dataset
from obman_gen.dataset.card import load_or_create_plan
from obman_gen.dataset.plan import PlanError, plan_from_config
from render.shard import prepare_dataset_dir


def _cfg(out: Path, n: int, shard_size: int):
    return load_config(None, [
        f"paths.out_dir={json.dumps(str(out))}", f"paths.manifests_dir={json.dumps(str(out.parent / 'manifests'))}",
        f"render.n_train={n}", "render.n_val=0", "render.n_test=0", f"render.shard_size={shard_size}",
        "render.width=64", "render.height=64", "render.min_hand_pixels=12", "render.min_obj_pixels=12",
        "render.min_obj_visibility=0.05"])


def _ranges(plan: dict) -> list[tuple[str, int, int]]:
    return [(x["split"], x["start"], x["stop"]) for x in plan["shards"]]


def test_other_plan_refused_before_the_plan_file_is_touched(tmp_path):
    out = tmp_path / "ds"
    a = _cfg(out, 4, 2)
    plan_file = tmp_path / "manifests" / "render_plan.json"
    assert _ranges(load_or_create_plan(a)) == [("train", 0, 2), ("train", 2, 4)]  # 4 samples in shards of 2
    assert _ranges(json.loads(plan_file.read_text())) == [("train", 0, 2), ("train", 2, 4)]
    prepare_dataset_dir(a, out, plan_from_config(a))
    fabricate_dataset(out, ids=range(2), size=64)  # shard 0 rendered under plan a
    before = plan_file.read_bytes()
    for b in (_cfg(out, 6, 2), _cfg(out, 4, 3)):  # more samples; another shard size
        with pytest.raises(PlanError, match="another render plan"):
            load_or_create_plan(b)
        assert plan_file.read_bytes() == before
        from render.shard import render_shard

        with pytest.raises(PlanError):
            render_shard(b, 0, progress=False, in_process=True)
        assert plan_file.read_bytes() == before
    assert load_or_create_plan(a) == json.loads(before)  # the dataset's own plan still loads


def test_plan_of_a_dataset_not_started_is_rewritten_with_a_warning(tmp_path, caplog):
    out = tmp_path / "ds"
    a, b = _cfg(out, 4, 2), _cfg(out, 6, 2)
    load_or_create_plan(a)
    prepare_dataset_dir(a, out, plan_from_config(a))  # a card, no sample yet
    with caplog.at_level(logging.WARNING, logger="obman_gen.dataset.card"):
        assert _ranges(load_or_create_plan(b)) == [("train", 0, 2), ("train", 2, 4), ("train", 4, 6)]
    assert "rewritten" in caplog.text and "'train': 4" in caplog.text and "'train': 6" in caplog.text
    assert _ranges(json.loads((tmp_path / "manifests" / "render_plan.json").read_text())) == \
        [("train", 0, 2), ("train", 2, 4), ("train", 4, 6)]
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="obman_gen.dataset.card"):
        load_or_create_plan(b)  # unchanged: nothing written, nothing said
    assert not caplog.text


def test_plan_command_prints_the_shard_count_and_renders_nothing(tmp_path, capsys):
    """`obman-gen render --plan` (the SLURM recipe): the shard count N of the plan, nothing rendered."""
    from obman_gen.cli import main

    out, man = tmp_path / "ds", tmp_path / "manifests"
    sets = [f"paths.manifests_dir={json.dumps(str(man))}", f"paths.out_dir={json.dumps(str(out))}",
            "render.n_train=5", "render.n_val=1", "render.n_test=0", "render.shard_size=2"]
    assert main([*(f"--set={s}" for s in sets), "render", "--plan", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    want = [("train", 0, 2), ("train", 2, 4), ("train", 4, 5), ("val", 0, 1)]  # ceil(5/2) + ceil(1/2)
    assert doc["shards"] == len(want) and _ranges(json.loads(Path(doc["plan"]).read_text())) == want
    assert not out.exists()  # no card, no sample: a plan only
