"""Grasp planning on 40 procedural objects (5 per category), one core.

Prints the issue's targets: share of objects with 2 kept grasps with epsilon > 0,
max penetration of kept grasps, median simulation displacement, and the
distribution of planning time per object. Set BENCH_GRASP_OBJECTS=n to plan fewer.
"""
from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from grasp_planner.grasp_file import grasp_path, read_grasp_file
from grasp_planner.run import plan_manifest
from obman_gen.objects.manifest import build_object_manifest


def main() -> None:
    per_cat = int(os.environ.get("BENCH_GRASP_PER_CATEGORY", "5"))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        build_object_manifest(out_dir=tmp / "m", mesh_dir=tmp / "meshes", base_seed=0, per_category=per_cat,
                              verbose=False)
        t0 = time.perf_counter()
        plan_manifest(tmp / "m" / "objects.jsonl", tmp / "m" / "grasps", base_seed=0, jobs=1)
        wall = time.perf_counter() - t0
        docs = [read_grasp_file(p) for p in sorted((tmp / "m" / "grasps").rglob("*.json"))]
    docs = [d for d in docs if "grasps" in d]
    n = len(docs)
    ok2 = sum(len([g for g in d["grasps"] if g["epsilon"] > 0]) >= 2 for d in docs)
    pens = [g["penetration_mm"] for d in docs for g in d["grasps"]]
    sims = [g["sim_displacement_mm"] for d in docs for g in d["grasps"] if g["sim_displacement_mm"] is not None]
    times = np.array([d["stats"]["t_total_s"] for d in docs])
    by_cat: dict[str, list[int]] = {}
    for d in docs:
        by_cat.setdefault(d["object_cat"], []).append(len(d["grasps"]))
    print(f"objects planned: {n}; wall {wall:.0f} s")
    print(f"objects with 2 kept grasps with epsilon > 0: {ok2}/{n} ({100 * ok2 / max(n, 1):.0f}%)  [target >= 95%]")
    print(f"kept grasps: {len(pens)}; max penetration {max(pens, default=0):.2f} mm, median {np.median(pens):.2f} mm  [target <= 2 mm]")
    print(f"simulation displacement of kept grasps: median {np.median(sims):.1f} mm, mean {np.mean(sims):.1f} mm")
    print(f"planning s/object (one core): median {np.median(times):.1f}, p10 {np.percentile(times, 10):.1f}, "
          f"p90 {np.percentile(times, 90):.1f}, max {times.max():.1f}  [goal <= 20 s]")
    print("kept grasps per category:", json.dumps({k: sum(v) for k, v in sorted(by_cat.items())}))


if __name__ == "__main__":
    main()
