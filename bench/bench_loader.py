"""Dataset loader throughput (samples/s) on a fabricated 64-sample ObMan-layout dataset at 256².

Batch 32, DataLoader with num_workers 0 and 2 (persistent workers, one warm-up epoch so
fork and first-touch imports are not timed). Two per-core figures: samples/s divided by the
decoding processes (1 for num_workers=0, else num_workers), and samples per CPU-second
actually consumed by the main process and the workers (robust to other load on the
machine). Goal: ≥ 500 samples/s per core.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from obman_gen.data import ObManDataset, collate_obman
from obman_gen.data.fabricate import fabricate_dataset

CONFIGS = {  # name -> ObManDataset options (mode 'all' throughout)
    "full (EXR depth, segm, masks, 600 obj pts)": {},
    "full, 8-bit PNG depth": {"use_exr_depth": False},
    "image + annotations (no depth/segm)": {"with_depth": False, "with_segm": False},
    "hand crop 224 + augment, PNG depth": {"crop": "hand", "image_size": 224, "augment": True,
                                           "use_exr_depth": False},
}


def _cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process, all its threads (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def rate(ds: ObManDataset, workers: int, epochs: int, batch: int = 32) -> tuple[float, float]:
    """(samples per wall second, samples per CPU second of the main process + workers)."""
    loader = DataLoader(ds, batch_size=batch, num_workers=workers, collate_fn=collate_obman,
                        persistent_workers=workers > 0)
    it = iter(loader)
    for _ in it:  # warm-up epoch (forks the workers, first-touch imports)
        pass
    pids = [os.getpid()] + [w.pid for w in getattr(it, "_workers", [])]
    cpu0, t0 = sum(map(_cpu_seconds, pids)), time.perf_counter()
    for _ in range(epochs):
        for _ in loader:
            pass
    wall, cpu = time.perf_counter() - t0, sum(map(_cpu_seconds, pids)) - cpu0
    return epochs * len(ds) / wall, epochs * len(ds) / max(cpu, 1e-9)
def main() -> None:
    # One intra-op thread in the main process (workers get one anyway): with the default
    # (one per core) torch.stack in the collate spins on a busy 2-core machine, 20× slower.
    torch.set_num_threads(1)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=64)
    ap.add_argument("--epochs", type=int, default=8)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_loader_") as tmp:
        root = Path(tmp) / "ds"
        t0 = time.perf_counter()
        fabricate_dataset(root, "train", range(args.samples), size=256, original_ids=tuple(range(0, args.samples, 8)))
        print(f"fabricated {args.samples} samples at 256² in {time.perf_counter() - t0:.1f} s "
              f"(1 in 8 the original-ObMan way); {os.cpu_count()} CPU cores")
        t0 = time.perf_counter()
        ObManDataset(root, "train")
        print(f"index build (listdir + parse all metas): {1e3 * (time.perf_counter() - t0):.1f} ms")
        print(f"{'configuration':44s} {'workers':>7s} {'samples/s':>10s} {'/s per core (wall)':>19s} "
              f"{'/CPU-s':>7s}")
        for name, opts in CONFIGS.items():
            ds = ObManDataset(root, "train", **opts)
            for workers in (0, 2):
                r, per_cpu = rate(ds, workers, args.epochs)
                print(f"{name:44s} {workers:7d} {r:10.0f} {r / max(workers, 1):19.0f} {per_cpu:7.0f}")


if __name__ == "__main__":
    main()
