"""Procedural object generation time per instance, per category (ms)."""
from __future__ import annotations

import time

import numpy as np

from obman_gen.objects.procedural import category_names, generate
from obman_gen.seeding import derive_rng


def main(n: int = 20) -> None:
    print(f"{'category':16s} {'ms/instance (median)':>22s} {'faces (mean)':>13s}")
    for cat in category_names():
        times, faces = [], []
        for i in range(n):
            rng = derive_rng(0, "bench_objects", f"{cat}/{i}")
            t0 = time.perf_counter()
            m = generate(cat, rng)
            times.append(time.perf_counter() - t0)
            faces.append(len(m.faces))
        print(f"{cat:16s} {1e3 * np.median(times):22.1f} {np.mean(faces):13.0f}")


if __name__ == "__main__":
    main()
