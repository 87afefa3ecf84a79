"""The tiny settings shared by the tests that plan and render for real: a short annealing budget
and 48 px, 1-sample Cycles renders with thresholds scaled to that size."""
from __future__ import annotations

import json
from pathlib import Path

TINY_RENDER = ("render.width=48", "render.height=48", "render.cycles_samples=1", "render.denoise=false",
               "render.min_hand_pixels=12", "render.min_obj_pixels=12")


def tiny_planner(n_chains: int = 8, n_steps: int = 60, best_list: int = 8):
    """PlannerParams without the simulation check and with a short annealing budget."""
    from grasp_planner.planner import PlannerParams

    p = PlannerParams(simulate=False)
    p.anneal.n_chains, p.anneal.n_steps, p.anneal.best_list = n_chains, n_steps, best_list
    return p


def render_cfg(manifests: Path, out: Path, n_train: int, n_val: int = 0, n_test: int = 0,
               shard_size: int | None = None, extra: tuple[str, ...] = ()):
    """The config of a tiny render of ``manifests`` into ``out`` (``shard_size`` defaults to ``n_train``)."""
    from obman_gen.config import load_config

    return load_config(None, [
        f"paths.manifests_dir={json.dumps(str(manifests))}", f"paths.out_dir={json.dumps(str(out))}",
        f"render.n_train={n_train}", f"render.n_val={n_val}", f"render.n_test={n_test}",
        f"render.shard_size={shard_size or n_train}", *TINY_RENDER, *extra])


def shard_cfg(root: Path, out: Path, n: int = 3, extra: tuple[str, ...] = ()):
    """The tiny render config of ``n`` train samples of the ``planned_objects`` tree ``root`` into ``out``."""
    return render_cfg(root / "manifests", out, n_train=n, extra=extra)


def render_shard0(cfg, in_process: bool = True):
    """Render shard 0 of ``cfg`` without a progress bar; its ShardSummary."""
    from render.shard import render_shard

    return render_shard(cfg, 0, progress=False, in_process=in_process)
