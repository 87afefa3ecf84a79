"""Cycles on a GPU: dataset samples per second at 256² on the default (demo) render settings, per
backend (OPTIX, CUDA, then the CPU as the baseline in the same run), and the share of a sample's
wall time spent outside Cycles' render calls (the CPU part of the pipeline a GPU does not speed up).

NOT RUN: written for a machine with an NVIDIA GPU, none was lent when it was written, so no figure
from it is quoted anywhere. Usage on such a machine::

    .venv/bin/python bench/gpu_cycles.py [n_samples=12]

It plans grasps for a few procedural objects with a reduced search (bench_render.plan_reduced),
then renders ``n_samples`` samples in this process per backend with the real SampleRenderer
(HO+H+O, every pass, the pre-pass on), after one warm-up sample (kernel compilation/loading).
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from bench_render import plan_reduced, render_config  # noqa: E402


def run_backend(man: Path, root: Path, device: str, n: int) -> dict:
    from obman_gen.dataset.card import load_or_create_plan
    from render.sample import SampleRenderer
    from render.shard import prepare_dataset_dir

    out = root / f"ds_{device}"
    cfg = render_config(man, out, n + 1, 256, True, [f"render.device={device}"])
    prepare_dataset_dir(cfg, out, load_or_create_plan(cfg))
    r = SampleRenderer(cfg, "train")
    try:
        r.render_index(0)  # warm-up: kernels, BVH, textures
        t0, c0 = time.perf_counter(), time.process_time()
        cycles = 0.0
        for i in range(1, n + 1):
            cycles += r.render_index(i)["render_seconds"]
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        r.close()
    return {"device": device, "devices": r.engine.devices, "samples_s": n / wall, "wall_s_per_sample": wall / n,
            "cycles_s_per_sample": cycles / n, "outside_share": 1 - cycles / wall, "cpu_s_per_sample": cpu / n,
            "spp": cfg.render.cycles_samples}


def main() -> None:
    from render.blender_scene import available_gpus

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 12
    found = available_gpus()
    print(f"GPUs Cycles finds: {found}")
    with tempfile.TemporaryDirectory(prefix="bench_gpu_") as tmp:
        root = Path(tmp)
        man = plan_reduced(root)
        for device in [d for d in ("OPTIX", "CUDA") if found.get(d)] + ["CPU"]:
            x = run_backend(man, root, device, n)
            print(f"{device} ({', '.join(x['devices'])}): {x['samples_s']:.2f} dataset samples/s at 256² "
                  f"({x['spp']} spp, HO+H+O), {x['cycles_s_per_sample']:.3f} s/sample in Cycles' render calls, "
                  f"{100 * x['outside_share']:.0f}% of the wall time outside them, {x['cpu_s_per_sample']:.2f} "
                  f"CPU-s/sample in this process")


if __name__ == "__main__":
    main()
