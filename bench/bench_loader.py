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

from obman_gen.loader import ObManDataset, collate_obman
from obman_gen.dataset.fabricate import fabricate_dataset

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


def measure(samples: int = 64, epochs: int = 8, configs: list[str] | None = None, workers=(0, 2),
            root: str | os.PathLike | None = None) -> dict:
    """{config name: {workers: {"samples_s", "per_core", "per_cpu_s"}}} plus the fabrication and index times.

    ``configs``: names from CONFIGS (default all). The dataset is fabricated in ``root`` (a
    temporary folder when None)."""
    # One intra-op thread in the main process (workers get one anyway): with the default
    # (one per core) torch.stack in the collate spins on a busy 2-core machine, 20× slower.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with tempfile.TemporaryDirectory(prefix="bench_loader_") as tmp:
            ds_root = Path(root or tmp) / "ds"
            t0 = time.perf_counter()
            fabricate_dataset(ds_root, "train", range(samples), size=256, original_ids=tuple(range(0, samples, 8)))
            out: dict = {"samples": samples, "epochs": epochs, "batch": 32, "fabricate_s": time.perf_counter() - t0}
            t0 = time.perf_counter()
            ObManDataset(ds_root, "train")
            out["index_ms"] = 1e3 * (time.perf_counter() - t0)
            out["rates"] = {}
            for name in configs or list(CONFIGS):
                ds = ObManDataset(ds_root, "train", **CONFIGS[name])
                for w in workers:
                    r, per_cpu = rate(ds, w, epochs)
                    out["rates"].setdefault(name, {})[w] = {"samples_s": r, "per_core": r / max(w, 1),
                                                            "per_cpu_s": per_cpu}
    finally:
        torch.set_num_threads(threads)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=64)
    ap.add_argument("--epochs", type=int, default=8)
    args = ap.parse_args()
    r = measure(args.samples, args.epochs)
    print(f"fabricated {args.samples} samples at 256² in {r['fabricate_s']:.1f} s "
          f"(1 in 8 the original-ObMan way); {os.cpu_count()} CPU cores")
    print(f"index build (listdir + parse all metas): {r['index_ms']:.1f} ms")
    print(f"{'configuration':44s} {'workers':>7s} {'samples/s':>10s} {'/s per core (wall)':>19s} "
          f"{'/CPU-s':>7s}")
    for name, by_w in r["rates"].items():
        for workers, x in by_w.items():
            print(f"{name:44s} {workers:7d} {x['samples_s']:10.0f} {x['per_core']:19.0f} {x['per_cpu_s']:7.0f}")


if __name__ == "__main__":
    main()
