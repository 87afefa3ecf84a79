"""Planner A/B: this checkout against another git revision, on the same procedural objects.

Each side plans the same objects (same seeds, the default configuration's planner, one core)
in its own process, the sides alternating over a few rounds, so both see the same machine. Prints CPU and
wall seconds per object and the kept grasps' epsilon, volume, G, penetration and simulated
displacement of both sides, and whether the kept grasps are identical.

    python bench/bench_planner_ab.py [REF] [CATEGORY,...] [ROUNDS]   # HEAD~1, bottle,can,mug, 2

CPU seconds are the figure to compare on a shared machine (wall time follows the load).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: Runs inside each side's process, with that side's tree first on sys.path.
_SIDE = r"""
import json, resource, sys, tempfile, time
from pathlib import Path
from grasp_planner.planner import planner_params
from grasp_planner.run import plan_manifest
from obman_gen.config import load_config
from obman_gen.objects.manifest import build_object_manifest
cats = tuple(sys.argv[1].split(","))
root = Path(tempfile.mkdtemp(prefix="ab_"))
man = root / "manifests"
build_object_manifest(out_dir=man, mesh_dir=root / "meshes", base_seed=0, per_category=1, categories=cats,
                      split_fractions=(1.0, 0.0, 0.0), verbose=False)
from obman_gen.hand import load_hand_model
load_hand_model("right")  # hand loaded (or built) outside the timing
params = planner_params(load_config(None))
r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
plan_manifest(man / "objects.jsonl", man / "grasps", base_seed=0, jobs=1, params=params)
r1, wall = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter() - t0
docs = [json.loads(p.read_text()) for p in sorted((man / "grasps").rglob("*.json"))]
docs = [d for d in docs if "grasps" in d]
g = [x for d in docs for x in d["grasps"]]
print("AB_RESULT " + json.dumps({
    "objects": len(docs), "cpu": r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime, "wall": wall,
    "grasps": [{k: x.get(k) for k in ("epsilon", "volume", "quality", "penetration_mm", "sim_displacement_mm",
                                      "mano_pose", "mano_trans", "links_in_contact", "contact_distances_mm")}
               for x in g]}))
"""


def _run_side(tree: Path, cats: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", _SIDE, cats], cwd=tree, env=env, capture_output=True, text=True)
    for line in out.stdout.splitlines():
        if line.startswith("AB_RESULT "):
            return json.loads(line[len("AB_RESULT "):])
    raise RuntimeError(f"{tree}: planning failed:\n{out.stderr[-3000:]}")


def _summary(r: dict) -> str:
    n = max(r["objects"], 1)
    col = lambda k: np.array([x[k] for x in r["grasps"] if x[k] is not None], dtype=float)  # noqa: E731
    parts = [f"{r['cpu'] / n:.1f} CPU-s/object, {r['wall'] / n:.1f} s wall/object, {len(r['grasps'])} grasps"]
    for k, unit in (("epsilon", ""), ("volume", ""), ("quality", ""), ("penetration_mm", " mm"),
                    ("sim_displacement_mm", " mm")):
        v = col(k)
        if len(v):
            parts.append(f"{k} median {np.median(v):.4g}{unit} (min {v.min():.4g}, max {v.max():.4g})")
    return "; ".join(parts)


def main() -> None:
    ref = sys.argv[1] if len(sys.argv) > 1 else "HEAD~1"
    cats = sys.argv[2] if len(sys.argv) > 2 else "bottle,can,mug"
    rounds = int(sys.argv[3]) if len(sys.argv) > 3 else 2
    with tempfile.TemporaryDirectory(prefix="ab_ref_") as tmp:
        other = Path(tmp) / "ref"
        made = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "-q", "--detach", str(other), ref],
                              capture_output=True, text=True)
        if made.returncode:  # not a git checkout, or no such revision: nothing to compare against
            print(f"planner A/B skipped: cannot check out {ref!r} ({made.stderr.strip()[:200]})")
            return
        try:
            # Alternate the sides and keep each one's least CPU: on a shared machine a
            # neighbour's burst inflates one run's CPU time (caches, memory bandwidth) by 20-30%.
            runs = {"here": [], "there": []}
            for _ in range(rounds):
                runs["here"].append(_run_side(ROOT, cats))
                runs["there"].append(_run_side(other, cats))
            here, there = (min(runs[k], key=lambda r: r["cpu"]) for k in ("here", "there"))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(other)], check=False)
    print(f"objects: {cats} (one per category, seeds from base seed 0); least CPU of {rounds} alternating rounds")
    print(f"this checkout: {_summary(here)}")
    print(f"{ref}: {_summary(there)}")
    print(f"CPU speed-up: {there['cpu'] / max(here['cpu'], 1e-9):.2f}x; kept grasps: {_compare(here, there)}")


def _compare(a: dict, b: dict) -> str:
    """'identical', 'the same within R' (largest relative difference of any figure, pose and
    translation included: the joggled ranking hull rounds differently from one revision to
    another), or 'different'."""
    if a["grasps"] == b["grasps"]:
        return "identical"
    if len(a["grasps"]) != len(b["grasps"]):
        return "different"
    worst = 0.0
    for x, y in zip(a["grasps"], b["grasps"]):
        if x.get("links_in_contact") != y.get("links_in_contact"):
            return "different (parts in contact)"
        for k in x:
            if k == "links_in_contact" or x[k] is None or y[k] is None:
                if (x[k] is None) != (y[k] is None):
                    return "different"
                continue
            u, v = np.asarray(x[k], dtype=float), np.asarray(y[k], dtype=float)
            if u.shape != v.shape:
                return "different"
            worst = max(worst, float(np.max(np.abs(u - v) / np.maximum(np.maximum(np.abs(u), np.abs(v)), 1e-12),
                                            initial=0.0)))
    return f"the same within {worst:.1e} relative" if worst < 1e-6 else f"different (up to {worst:.1e} relative)"


if __name__ == "__main__":
    main()
