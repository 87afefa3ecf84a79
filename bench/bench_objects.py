"""Procedural object generation time per instance, per category (ms)."""
from __future__ import annotations

import time

import numpy as np

from obman_gen.objects.procedural import category_names, generate
from obman_gen.seeding import derive_rng


def measure(n: int = 20) -> dict:
    """{category: {"ms_median": ..., "faces_mean": ...}} over ``n`` instances per category."""
    out = {}
    for cat in category_names():
        times, faces = [], []
        for i in range(n):
            rng = derive_rng(0, "bench_objects", f"{cat}/{i}")
            t0 = time.perf_counter()
            m = generate(cat, rng)
            times.append(time.perf_counter() - t0)
            faces.append(len(m.faces))
        out[cat] = {"ms_median": 1e3 * float(np.median(times)), "faces_mean": float(np.mean(faces)), "n": n}
    return out


def main(n: int = 20) -> None:
    print(f"{'category':16s} {'ms/instance (median)':>22s} {'faces (mean)':>13s}")
    for cat, r in measure(n).items():
        print(f"{cat:16s} {r['ms_median']:22.1f} {r['faces_mean']:13.0f}")


if __name__ == "__main__":
    main()
