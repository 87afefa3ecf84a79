"""Same outputs: this checkout against any git revision, on the demo's objects and samples.

Each side runs the README's `obman-gen demo` (its own tree first on sys.path, one seed and config:
the embedded hand, 4 objects per category, grasps for one per category, a rendered train shard) into
its own folder, one side after the other. Then the kept grasps are compared (pose, translation,
parts, epsilon, volume, G, penetration, displacement: within a relative 1e-9) and the rendered
samples (meta and segmentation identical, RGB within a JPEG's rounding, depth within float
rounding). Prints what differs, per file, and a verdict line.

    python bench/bench_same_outputs.py [REV] [SAMPLES]     # a506090, 8
    BENCH_KEEP=1 python ...                                 # keep the sides' folders

A refactor that must not change results passes with "same outputs"; a revision whose CLI lacks
a key this checkout passes (or the reverse) fails loudly rather than comparing different runs.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GRASP_KEYS_EXACT = ("links_in_contact", "palm_contact", "n_phalanges", "execution", "seed")
GRASP_KEYS_CLOSE = ("mano_pose", "mano_trans", "pca_pose", "epsilon", "volume", "quality", "penetration_mm",
                    "sim_displacement_mm", "contact_distances_mm", "energy")
#: Grasp-file statistics compared exactly (the rest are timings).
STATS_EXACT = ("n_best_list", "n_executions", "n_squeezed", "n_force_closure", "n_penetration_rejected",
               "n_simulation_rejected")
REL = 1e-9
#: Meta keys allowed to differ (provenance, not content).
META_PROVENANCE = {"obman_gen_version"}


def _side(tree: Path, out: Path, samples: int) -> float:
    cmd = [sys.executable, "-m", "obman_gen.cli", "--set", f"demo.out_dir={json.dumps(str(out))}",
           "--set", f"demo.render_samples={samples}", "--set", "demo.jobs=1", "demo"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONDONTWRITEBYTECODE": "1"}
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"{tree}: demo failed (exit {r.returncode}):\n{r.stderr[-3000:]}")
    return time.perf_counter() - t0


def _close(a, b) -> bool:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= REL * np.maximum(np.abs(a), np.abs(b)) + 1e-300))


def compare_grasps(a: Path, b: Path) -> list[str]:
    diffs = []
    fa = sorted(p.relative_to(a) for p in a.rglob("*.json") if p.name != "failed.jsonl")
    fb = sorted(p.relative_to(b) for p in b.rglob("*.json") if p.name != "failed.jsonl")
    if fa != fb:
        diffs.append(f"grasp files differ: {sorted(set(map(str, fa)) ^ set(map(str, fb)))}")
    for rel in sorted(set(fa) & set(fb)):
        ga, gb = json.loads((a / rel).read_text()), json.loads((b / rel).read_text())
        for key in STATS_EXACT:
            if ga.get("stats", {}).get(key) != gb.get("stats", {}).get(key):
                diffs.append(f"{rel}: stats {key} {ga.get('stats', {}).get(key)} against {gb.get('stats', {}).get(key)}")
        la, lb = ga.get("grasps", []), gb.get("grasps", [])
        if len(la) != len(lb):
            diffs.append(f"{rel}: {len(la)} against {len(lb)} kept grasps")
            continue
        for k, (x, y) in enumerate(zip(la, lb)):
            for key in GRASP_KEYS_EXACT:
                if x.get(key) != y.get(key):
                    diffs.append(f"{rel} grasp {k}: {key} {x.get(key)} against {y.get(key)}")
            for key in GRASP_KEYS_CLOSE:
                if (key in x) != (key in y) or (key in x and x[key] is not None and not _close(x[key], y[key])):
                    diffs.append(f"{rel} grasp {k}: {key} differs beyond {REL:g} relative")
    return diffs


def _meta_equal(x, y) -> bool:
    if isinstance(x, dict) and isinstance(y, dict):
        return x.keys() == y.keys() and all(_meta_equal(x[k], y[k]) for k in x)
    if isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
        return len(x) == len(y) and all(_meta_equal(p, q) for p, q in zip(x, y))
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        x, y = np.asarray(x), np.asarray(y)
        return x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
    return x == y


def compare_samples(a: Path, b: Path) -> tuple[list[str], dict[str, float]]:
    import cv2
    import OpenEXR

    from obman_gen.safe_pickle import safe_load

    diffs: list[str] = []
    worst = {"rgb": 0.0, "depth_exr_m": 0.0}
    metas_a = sorted(p.relative_to(a) for p in a.glob("*/meta/*.pkl"))
    metas_b = sorted(p.relative_to(b) for p in b.glob("*/meta/*.pkl"))
    if metas_a != metas_b:
        diffs.append(f"samples differ: {len(metas_a)} against {len(metas_b)}")
    for rel in sorted(set(metas_a) & set(metas_b)):
        split, _, name = rel.parts
        stem = name[:-4]
        ma, mb = safe_load(a / rel), safe_load(b / rel)
        for k in sorted((set(ma) | set(mb)) - META_PROVENANCE):
            if k not in ma or k not in mb or not _meta_equal(ma[k], mb[k]):
                diffs.append(f"{split}/{stem}: meta {k!r} differs")
        for folder in ("segm", "depth"):
            pa, pb = a / split / folder / f"{stem}.png", b / split / folder / f"{stem}.png"
            if not np.array_equal(cv2.imread(str(pa), cv2.IMREAD_UNCHANGED), cv2.imread(str(pb), cv2.IMREAD_UNCHANGED)):
                diffs.append(f"{split}/{stem}: {folder} differs")
        for folder in ("rgb", "rgb_hand", "rgb_obj"):
            ia = cv2.imread(str(a / split / folder / f"{stem}.jpg")).astype(np.int16)
            ib = cv2.imread(str(b / split / folder / f"{stem}.jpg")).astype(np.int16)
            worst["rgb"] = max(worst["rgb"], float(np.abs(ia - ib).max()))
        ea = {k: v.pixels for k, v in OpenEXR.File(str(a / split / "depth_exr" / f"{stem}.exr")).channels().items()}
        eb = {k: v.pixels for k, v in OpenEXR.File(str(b / split / "depth_exr" / f"{stem}.exr")).channels().items()}
        worst["depth_exr_m"] = max(worst["depth_exr_m"], max(float(np.abs(ea[k] - eb[k]).max()) for k in ea))
    # A float-rounding change moves a few JPEG levels at most, and the depth by micrometres.
    if worst["rgb"] > 8:
        diffs.append(f"RGB differs by up to {worst['rgb']:.0f} levels")
    if worst["depth_exr_m"] > 1e-5:
        diffs.append(f"EXR depth differs by up to {worst['depth_exr_m'] * 1e3:.3f} mm")
    return diffs, worst


def main() -> int:
    rev = sys.argv[1] if len(sys.argv) > 1 else "a506090"
    samples = int(sys.argv[2]) if len(sys.argv) > 2 else 8
    base = Path(tempfile.mkdtemp(prefix="obman_same_"))
    ref_tree = base / "ref_tree"
    subprocess.run(["git", "worktree", "add", "--detach", str(ref_tree), rev], cwd=ROOT, check=True,
                   capture_output=True)
    try:
        t_ref = _side(ref_tree, base / "ref", samples)
        t_new = _side(ROOT, base / "new", samples)
        print(f"demo with {samples} samples: {rev} {t_ref:.0f} s, this checkout {t_new:.0f} s")
        g = compare_grasps(base / "ref" / "manifests" / "grasps", base / "new" / "manifests" / "grasps")
        n_grasps = sum(len(json.loads(p.read_text()).get("grasps", []))
                       for p in (base / "new" / "manifests" / "grasps").rglob("*.json"))
        s, worst = compare_samples(base / "ref" / "obman", base / "new" / "obman")
        print(f"kept grasps: {n_grasps}, {'same' if not g else f'{len(g)} differences'} (relative {REL:g})")
        print(f"samples: {samples}, {'same meta, segmentation and 8-bit depth' if not s else f'{len(s)} differences'}; "
              f"RGB within {worst['rgb']:.0f} levels, EXR depth within {worst['depth_exr_m'] * 1e3:.4f} mm")
        for d in (g + s)[:40]:
            print("  " + d)
        print("same outputs" if not g and not s else "DIFFERENT outputs")
        return 0 if not g and not s else 1
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(ref_tree)], cwd=ROOT, capture_output=True)
        if not os.environ.get("BENCH_KEEP"):
            shutil.rmtree(base, ignore_errors=True)
        else:
            print(f"kept {base}")


if __name__ == "__main__":
    sys.exit(main())
