"""Seconds per sample of gSDF/AlignSDF's SDF samples (``sdf_sampling.sample_pair``) on one core: the
embedded right hand in a grasp posture, touching a procedural object at the palm, 2 × 20,000 points,
and the split of that time into its stages.

The thread pools are pinned to one thread before numpy is imported. ``--reference`` also times
``TriangleSearch`` (the general exact search) on the same queries, for comparison. ``--render N``
also renders an N-sample 256² shard (body off, one spawned worker, Cycles on every core) with
``render.sdf_samples`` off and on, and prints the seconds per sample each way: the render-time cost
of writing the SDF files on the annotations' background thread. ``--export`` times
``obman-gen export --format gsdf`` of that shard (one worker): seconds per sample, SDF included.
"""
from __future__ import annotations

import os

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS")
for _var in THREAD_VARS:
    os.environ[_var] = "1"

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from obman_gen.geometry.distance import TriangleBVH, TriangleSearch, signed_closest, signed_distance  # noqa: E402
from obman_gen.geometry.sdf_sampling import (normalise, sample_pair, sdf_normalisation,  # noqa: E402
                                             sdf_sample_points)
from obman_gen.hand import load_hand_model  # noqa: E402
from obman_gen.hand.face_labels import face_labels  # noqa: E402
from obman_gen.hand.postures import posture_pose  # noqa: E402
from obman_gen.objects.procedural import generate  # noqa: E402
from obman_gen.seeding import derive_rng  # noqa: E402

CATEGORIES = ("can", "mug", "bottle", "knife", "cellphone")


def scene(model, category: str, posture: str = "power") -> tuple[np.ndarray, ...]:
    """(hand verts, hand faces, object verts, object faces), metres: the posed hand and the object
    moved along the palm's normal until it just touches the hand (bisection on the signed distance)."""
    hand = model.forward(pose=posture_pose(model, posture)).verts[0]
    obj = generate(category, derive_rng(0, "bench_sdf", category))
    ov = obj.vertices - obj.vertices.mean(axis=0)
    palm = hand[model.part_labels == 0].mean(axis=0)
    lo, hi = 0.0, 0.3
    for _ in range(20):
        s = (lo + hi) / 2
        if signed_distance(hand, ov + palm - [0, s, 0], obj.faces).min() < 0:
            lo = s
        else:
            hi = s
    return hand, model.faces, ov + palm - [0, hi, 0], np.asarray(obj.faces)


def _clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def stages(hv, hf, labels, ov, of, rng) -> dict[str, float]:
    """Wall seconds of each of sample_pair's stages, run one by one with the same public pieces."""
    t = {}
    t0 = time.perf_counter()
    offset, scale = sdf_normalisation(hv, ov)
    hn, on = normalise(hv, offset, scale), normalise(ov, offset, scale)
    ph, _ = sdf_sample_points(hn, hf, 20000, rng)
    po, _ = sdf_sample_points(on, of, 20000, rng)
    both = np.concatenate([ph, po])
    t["normalise + sample points"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    hs, os_ = TriangleBVH(hn, hf), TriangleBVH(on, of)
    t["build both BVHs"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    hc = hs.closest(both)
    t["closest on hand (40k points)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    oc = os_.closest(both)
    t["closest on object (40k points)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    signed_closest(both, hn, hf, search=_Cached(hc))
    signed_closest(both, on, of, search=_Cached(oc))
    t["signs (pseudonormals), both meshes"] = time.perf_counter() - t0
    return t


class _Cached:
    """A 'search' that returns a precomputed Closest (to time the sign on its own)."""

    def __init__(self, c):
        self.c = c

    def closest(self, points):
        return self.c


def measure(repeats: int = 3, reference: bool = False) -> dict:
    model = load_hand_model("right")
    labels = face_labels(model)
    out = {"per_category": {}, "load_avg": os.getloadavg()}
    for cat in CATEGORIES:
        hv, hf, ov, of = scene(model, cat)
        wall, cpu = [], []
        for r in range(repeats):
            w0, c0 = _clock()
            hand, obj, norm = sample_pair(hv, hf, labels, ov, of, derive_rng(0, "bench_sdf", cat, str(r)))
            w1, c1 = _clock()
            wall.append(w1 - w0)
            cpu.append(c1 - c0)
        split = stages(hv, hf, labels, ov, of, derive_rng(1, "bench_sdf", cat))
        res = {"faces": len(of), "wall_min": min(wall), "wall_median": float(np.median(wall)),
               "cpu_min": min(cpu), "split": split, "pos_neg": (len(hand["pos"]), len(hand["neg"]),
                                                               len(obj["pos"]), len(obj["neg"]))}
        if reference:
            offset, scale = sdf_normalisation(hv, ov)
            hn, on = normalise(hv, offset, scale), normalise(ov, offset, scale)
            rng = derive_rng(1, "bench_sdf", cat)
            both = np.concatenate([sdf_sample_points(hn, hf, 20000, rng)[0], sdf_sample_points(on, of, 20000, rng)[0]])
            t0 = time.perf_counter()
            TriangleSearch(hn, hf).closest(both)
            TriangleSearch(on, of).closest(both)
            res["triangle_search_wall"] = time.perf_counter() - t0
        out["per_category"][cat] = res
    return out


def render_figures(n: int, export: bool) -> None:
    """Render an n-sample shard without and with render.sdf_samples (and export the first with --export)."""
    import sys
    import tempfile
    from pathlib import Path

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_render import plan_reduced, render_config

    from obman_gen.export.run import export_sdf_dataset
    from render.shard import render_shard

    for var in THREAD_VARS:  # the spawned render worker uses every core, as in a real render
        os.environ.pop(var, None)
    with tempfile.TemporaryDirectory(prefix="bench_sdf_render_") as tmp:
        man = plan_reduced(Path(tmp))
        per = {}
        for sdf in (False, True):
            ds = Path(tmp) / f"ds_sdf{int(sdf)}"
            s = render_shard(render_config(man, ds, n, 256, body=False, extra=(f"render.sdf_samples={str(sdf).lower()}",)),
                             0, progress=False)
            per[sdf] = s.seconds / max(s.rendered, 1)
            print(f"render {n} samples at 256², body off, render.sdf_samples={str(sdf).lower()}: "
                  f"{per[sdf]:.2f} s/sample ({s.rendered} rendered, worker start included)")
        print(f"render-time SDF files (2 x 20000 points): {per[True] - per[False]:+.2f} s/sample")
        if export:
            t0 = time.perf_counter()
            summary = export_sdf_dataset(Path(tmp) / "ds_sdf0", Path(tmp) / "gsdf", "gsdf")
            wall = time.perf_counter() - t0
            print(f"export --format gsdf of that shard, 1 worker: {wall / max(summary.exported, 1):.2f} s/sample "
                  f"({summary.exported} samples, SDF computed: {summary.exported - summary.sdf_reused})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--reference", action="store_true", help="also time TriangleSearch on the same queries")
    ap.add_argument("--render", type=int, default=0, metavar="N", help="also time an N-sample render with and "
                                                                     "without render.sdf_samples")
    ap.add_argument("--export", action="store_true", help="with --render: also time the gsdf export of that shard")
    args = ap.parse_args()
    if args.render:
        render_figures(args.render, args.export)
    r = measure(args.repeats, args.reference)
    print(f"sdf samples per sample, 1 thread, 2 x 20000 points, embedded hand (1552 faces) in 'power' posture; "
          f"load average {', '.join(f'{x:.2f}' for x in r['load_avg'])}")
    print(f"{'object':12s} {'faces':>6s} {'wall s (min)':>13s} {'wall s (median)':>16s} {'cpu s (min)':>12s}"
          + ("  TriangleSearch s" if args.reference else ""))
    for cat, x in r["per_category"].items():
        print(f"{cat:12s} {x['faces']:6d} {x['wall_min']:13.3f} {x['wall_median']:16.3f} {x['cpu_min']:12.3f}"
              + (f"  {x['triangle_search_wall']:16.3f}" if args.reference else ""))
    print("split (wall s, one run per object):")
    names = list(next(iter(r["per_category"].values()))["split"])
    print(f"  {'stage':38s}" + "".join(f"{c:>11s}" for c in r["per_category"]))
    for name in names:
        print(f"  {name:38s}" + "".join(f"{x['split'][name]:11.3f}" for x in r["per_category"].values()))


if __name__ == "__main__":
    main()
