"""Grasp planning on 40 procedural objects (5 per category), one core, the default config's planner.

Prints the issue's targets: share of objects with 2 kept grasps with epsilon > 0,
max penetration of kept grasps, median simulation displacement, and the
distribution of planning time per object. Set BENCH_GRASP_PER_CATEGORY=n to plan
n objects per category (default 5).
"""
from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from grasp_planner.grasp_file import read_grasp_file
from grasp_planner.run import plan_manifest
from obman_gen.config import load_config
from obman_gen.objects.categories import DEFAULT_CATEGORIES
from obman_gen.objects.manifest import build_object_manifest


def _cpu_seconds() -> float:
    """User + system CPU seconds of this process and its waited-for children (planning workers)."""
    import resource

    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                  resource.getrusage(resource.RUSAGE_CHILDREN)))


def default_params():
    """The planner parameters ``obman-gen grasps`` uses with the default configuration."""
    from grasp_planner.planner import planner_params

    return planner_params(load_config(None))


def measure(per_category: int = 5, categories=DEFAULT_CATEGORIES, root: str | os.PathLike | None = None,
            params=None, jobs: int = 1) -> dict:
    """Build ``per_category`` procedural objects for each of ``categories`` and plan them.

    The manifest goes to ``<root>/manifests`` (all objects in the train split, so a render
    benchmark can reuse the grasps); a temporary folder when ``root`` is None. ``params``
    defaults to the default configuration's planner (full search, with simulation)."""
    params = params or default_params()
    with tempfile.TemporaryDirectory(prefix="bench_grasps_") as tmp:
        root = Path(root or tmp)
        man = root / "manifests"
        build_object_manifest(out_dir=man, mesh_dir=root / "meshes", base_seed=0, per_category=per_category,
                              categories=tuple(categories), split_fractions=(1.0, 0.0, 0.0), verbose=False)
        t0, c0 = time.perf_counter(), _cpu_seconds()
        plan_manifest(man / "objects.jsonl", man / "grasps", base_seed=0, jobs=jobs, params=params)
        wall, cpu = time.perf_counter() - t0, _cpu_seconds() - c0
        docs = [read_grasp_file(p) for p in sorted((man / "grasps").rglob("*.json"))]
    docs = [d for d in docs if "grasps" in d]
    pens = [g["penetration_mm"] for d in docs for g in d["grasps"]]
    sims = [g["sim_displacement_mm"] for d in docs for g in d["grasps"] if g["sim_displacement_mm"] is not None]
    times = np.array([d["stats"]["t_total_s"] for d in docs]) if docs else np.array([np.nan])
    by_cat: dict[str, int] = {}
    for d in docs:
        by_cat[d["object_cat"]] = by_cat.get(d["object_cat"], 0) + len(d["grasps"])
    return {
        "objects": len(docs), "wall_s": wall, "cpu_s": cpu, "jobs": jobs,
        "n_chains": params.anneal.n_chains, "n_steps": params.anneal.n_steps, "simulate": params.simulate,
        "ok2": sum(len([g for g in d["grasps"] if g["epsilon"] > 0]) >= 2 for d in docs),
        "kept": len(pens), "pen_max_mm": max(pens, default=0.0), "pen_median_mm": float(np.median(pens)) if pens else 0.0,
        "sim_median_mm": float(np.median(sims)) if sims else float("nan"),
        "sim_mean_mm": float(np.mean(sims)) if sims else float("nan"),
        "s_per_object": {"median": float(np.median(times)), "min": float(times.min()), "p10": float(np.percentile(times, 10)),
                         "p90": float(np.percentile(times, 90)), "max": float(times.max())},
        "kept_by_category": dict(sorted(by_cat.items())),
    }


def main() -> None:
    r = measure(per_category=int(os.environ.get("BENCH_GRASP_PER_CATEGORY", "5")))
    n, ok2, t = r["objects"], r["ok2"], r["s_per_object"]
    print(f"objects planned: {n}; wall {r['wall_s']:.0f} s, {r['cpu_s'] / max(n, 1):.1f} CPU-s/object")
    print(f"objects with 2 kept grasps with epsilon > 0: {ok2}/{n} ({100 * ok2 / max(n, 1):.0f}%)  [target >= 95%]")
    print(f"kept grasps: {r['kept']}; max penetration {r['pen_max_mm']:.2f} mm, median {r['pen_median_mm']:.2f} mm  "
          f"[target <= 2 mm]")
    print(f"simulation displacement of kept grasps: median {r['sim_median_mm']:.1f} mm, mean {r['sim_mean_mm']:.1f} mm")
    print(f"planning s/object (one core): median {t['median']:.1f}, p10 {t['p10']:.1f}, "
          f"p90 {t['p90']:.1f}, max {t['max']:.1f}  [goal <= 20 s]")
    print("kept grasps per category:", json.dumps(r["kept_by_category"]))


if __name__ == "__main__":
    main()
