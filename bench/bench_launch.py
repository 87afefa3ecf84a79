"""Render throughput scaling over local workers: ``obman_gen.launch.launch(cfg, "render", "local", jobs=n)``.

The same plan (BENCH_LAUNCH_SHARDS shards x BENCH_LAUNCH_SHARD_SIZE samples at 256², default
quality, body on; defaults 4 x 8) is rendered with 1 worker into one fresh dataset folder, then
with 2 (and os.cpu_count() when larger) into another. ``launch`` gives each worker
cpu_count // jobs Cycles threads. samples/s is over the whole launch (worker start included);
the speed-up is relative to 1 worker. Grasps come from a reduced search (bench_render).
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _benchutil import ChildPeakRSS  # noqa: E402
from bench_render import plan_reduced, render_config  # noqa: E402


def measure(manifests: str | os.PathLike | None = None, n_shards: int = 4, shard_size: int = 8, size: int = 256,
            jobs=(1, 2), body: bool = True, root: str | os.PathLike | None = None) -> dict:
    """{"runs": {jobs: {samples, seconds, samples_s, speedup, worker_peak_rss_mb, ...}}, ...}."""
    from obman_gen.launch import launch

    out: dict = {"n_shards": n_shards, "shard_size": shard_size, "size": size, "body": body,
                 "cpus": os.cpu_count(), "runs": {}}
    with tempfile.TemporaryDirectory(prefix="bench_launch_") as tmp:
        root = Path(root or tmp)
        man = Path(manifests) if manifests else plan_reduced(root)
        for j in jobs:
            cfg = render_config(man, root / f"ds_jobs{j}", n_shards * shard_size, size, body,
                                [f"render.shard_size={shard_size}"])
            load0 = os.getloadavg()[0]
            with ChildPeakRSS() as rss:
                s = launch(cfg, "render", "local", jobs=j, progress=False)
            out["runs"][j] = {"samples": s.units_done, "seconds": s.seconds, "ok": s.ok,
                              "failed": s.failed_units + len(s.failed_tasks),
                              "samples_s": s.units_done / s.seconds if s.seconds else float("nan"),
                              "threads_per_worker": max(1, (os.cpu_count() or 1) // j),
                              "worker_peak_rss_mb": rss.peak_mb(), "load_before": load0}
    base = out["runs"].get(jobs[0], {}).get("samples_s")
    for r in out["runs"].values():
        r["speedup"] = r["samples_s"] / base if base else float("nan")
    return out


def main() -> None:
    jobs = [1, 2] + ([os.cpu_count()] if (os.cpu_count() or 1) > 2 else [])
    r = measure(n_shards=int(os.environ.get("BENCH_LAUNCH_SHARDS", "4")),
                shard_size=int(os.environ.get("BENCH_LAUNCH_SHARD_SIZE", "8")), jobs=jobs)
    print(f"render launch scaling, {r['n_shards']} shards x {r['shard_size']} samples at {r['size']}², body "
          f"{'on' if r['body'] else 'off'}, {r['cpus']} CPUs:")
    for j, x in r["runs"].items():
        print(f"  jobs {j} ({x['threads_per_worker']} Cycles threads each): {x['samples']} samples in "
              f"{x['seconds']:.1f} s = {x['samples_s']:.3f} samples/s, speed-up x{x['speedup']:.2f}, "
              f"worker peak RSS {x['worker_peak_rss_mb']:.0f} MB, load average before {x['load_before']:.2f}"
              + ("" if x["ok"] else f", {x['failed']} FAILED"))


if __name__ == "__main__":
    main()
