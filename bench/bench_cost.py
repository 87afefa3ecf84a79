"""Cost figures that predict a cluster: CPU-seconds per unit, peak memory per worker, and from them
the cost of an ObMan-scale run in core-hours and its wall time on a cluster of N cores.

Measured here (CPU time, not wall time, so a shared machine's figures still count the work):

* grasp planning: CPU-s per object (this process and its children, ``resource.getrusage``) with
  the default configuration's planner (bench_grasps), procedural objects;
* rendering: CPU-s per sample (the worker's ``time.process_time``, every thread, Cycles'
  included; worker start excluded) at 1 and at 2 Cycles threads, through the real
  ``render_shard`` pipeline in a spawned worker, 256², default quality, body on; the CPU-s of a
  worker's start; each worker's peak RSS.

The cluster estimate (assumptions printed with it, see :func:`cluster_estimate`): every core runs
single-threaded work (one planner per object, one render worker per core at 1 Cycles thread, or
one per two cores at 2 threads, whichever gives more samples per core-second), units packed with
no idle time except the last round of objects, no I/O or scheduling cost, the cluster's cores as
fast as this machine's.

    .venv/bin/python bench/bench_cost.py  [BENCH_COST_SAMPLES=8 BENCH_COST_OBJECTS=3 BENCH_COST_CORES=400]
"""
from __future__ import annotations

import math
import os
import resource
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _benchutil import ChildPeakRSS, steady_figures  # noqa: E402

#: ObMan (Hasson et al. 2019): 141K train images, 6K val and 6K test; 2,772 ShapeNet objects, 2 grasps each.
OBMAN_SAMPLES = {"train": 141_000, "val": 6_000, "test": 6_000}
OBMAN_OBJECTS = 2_772


def cpu_seconds(who: int = resource.RUSAGE_SELF) -> float:
    """User + system CPU seconds of this process (RUSAGE_SELF) or of its waited-for children."""
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


def render_cpu(manifests: Path, root: Path, n: int, threads: int, size: int = 256, body: bool = True) -> dict:
    """One ``n``-sample shard in a spawned worker with ``threads`` Cycles threads: CPU and wall per sample."""
    from bench_render import render_config
    from render.shard import render_shard

    cfg = render_config(manifests, root / f"ds_threads{threads}", n, size, body, [f"render.threads={threads}"])
    c0 = cpu_seconds(resource.RUSAGE_CHILDREN)
    with ChildPeakRSS() as rss:
        s = render_shard(cfg, 0, progress=False)
    worker_cpu = cpu_seconds(resource.RUSAGE_CHILDREN) - c0  # the whole worker, start included
    k = max(s.rendered, 1)
    start_wall, start_cpu = s.worker_starts[0] if s.worker_starts else (float("nan"), float("nan"))
    return {"threads": threads, "samples": s.samples, "rendered": s.rendered, "failed": len(s.failed),
            "cpu_s_per_sample": s.cpu_seconds / k, "wall_s_per_sample": s.sample_seconds / k,
            "cycles_s_per_sample": s.render_seconds / k, "prepass_s_per_sample": s.prepass_seconds / k,
            **steady_figures(s),
            "worker_cpu_s": worker_cpu, "start_wall_s": start_wall, "start_cpu_s": start_cpu,
            "rejected_by": dict(s.rejected_by), "rejected_attempts": s.rejected_attempts,
            "worker_peak_rss_mb": rss.peak_mb(), "recycle_every": cfg.render.recycle_every}


@dataclass
class Estimate:
    grasp_core_h: float
    render_core_h: float
    grasp_wall_h: float
    render_wall_h: float
    render_threads: int
    workers: int
    memory_gb: float

    @property
    def core_h(self) -> float:
        return self.grasp_core_h + self.render_core_h

    @property
    def wall_h(self) -> float:
        return self.grasp_wall_h + self.render_wall_h


def cluster_estimate(grasp_cpu_s_per_object: float, render: dict[int, dict], cores: int = 400,
                     samples: int = sum(OBMAN_SAMPLES.values()), objects: int = OBMAN_OBJECTS) -> Estimate:
    """Core-hours and wall hours of planning ``objects`` and rendering ``samples`` on ``cores`` cores.

    ``render``: {threads: render_cpu(...)}; the thread count with the fewer core-seconds per sample
    is used, each worker holding ``threads`` cores: CPU-s at 1 thread (a dedicated core), threads x
    wall time (at least the CPU time) above, both of the samples after a worker's first. Worker
    starts and the first sample's extra are amortised over ``render.recycle_every`` samples.
    Objects are whole units: the planning wall time is ceil(objects / cores) rounds of the mean
    per-object time (one core each).
    """
    def core_s(t: int) -> float:
        # One thread on a dedicated core: its core-seconds are its CPU-seconds (this machine's wall
        # time is not used: other jobs share it). t threads hold t cores for the wall time, at least
        # the CPU time (the serial parts leave the other cores idle).
        r = render[t]
        # A worker's start and its first sample's extra (caches filling) are paid once per worker.
        once = sum(x for x in (r["start_cpu_s"], r["first_sample_extra_cpu_s"]) if math.isfinite(x))
        start = once / max(r["recycle_every"], 1)
        cpu, wall = r["warm_cpu_s_per_sample"], r["warm_wall_s_per_sample"]
        work = cpu if t == 1 else max(cpu, t * wall)
        return work + start

    t = min(render, key=core_s)
    r = render[t]
    core_s_per_sample = core_s(t)
    render_core_s = samples * core_s_per_sample
    grasp_core_s = objects * grasp_cpu_s_per_object
    workers = cores // t
    return Estimate(grasp_core_h=grasp_core_s / 3600, render_core_h=render_core_s / 3600,
                    grasp_wall_h=math.ceil(objects / cores) * grasp_cpu_s_per_object / 3600,
                    render_wall_h=render_core_s / cores / 3600, render_threads=t, workers=workers,
                    memory_gb=workers * r["worker_peak_rss_mb"] / 1024)


def describe(g: dict, render: dict[int, dict], est: Estimate, cores: int) -> list[str]:
    """The printed lines: measured figures, the estimate, its assumptions."""
    n = sum(OBMAN_SAMPLES.values())
    lines = [f"grasp planning: {g['cpu_s_per_object']:.1f} CPU-s/object ({g['objects']} procedural objects, "
             f"default-config planner, 1 process; wall {g['wall_s_per_object']:.1f} s/object)"]
    for t, r in sorted(render.items()):
        lines.append(f"render, {t} Cycles thread{'s' if t > 1 else ''}: {r['warm_cpu_s_per_sample']:.2f} CPU-s/sample "
                     f"after the worker's first ({r['cpu_s_per_sample']:.2f} with it), "
                     f"{r['wall_s_per_sample']:.2f} s/sample wall ({r['cycles_s_per_sample']:.2f} in Cycles' render "
                     f"calls, steady-state pipeline/render-call {r['steady_over_render']:.2f} after the worker's first sample, "
                     f"{r['in_samples_over_render']:.2f} with it, whose extra is {r['first_sample_extra_s']:.1f} s); worker start "
                     f"{r['start_wall_s']:.1f} s wall, {r['start_cpu_s']:.1f} CPU-s; peak RSS/worker "
                     f"{r['worker_peak_rss_mb']:.0f} MB; {r['rendered']}/{r['samples']} samples at 256², body on; "
                     f"rejected attempts by stage {r['rejected_by']}")
    lines += [
        f"ObMan-scale run ({n:,} samples = {' + '.join(f'{v:,} {k}' for k, v in OBMAN_SAMPLES.items())}; "
        f"{OBMAN_OBJECTS:,} objects x 2 grasps): {est.core_h:,.0f} core-hours (grasps {est.grasp_core_h:,.0f}, "
        f"render {est.render_core_h:,.0f}); on {cores} cores {est.wall_h:.2f} h wall (grasps {est.grasp_wall_h:.2f} h, "
        f"render {est.render_wall_h:.2f} h with {est.workers} workers x {est.render_threads} Cycles thread(s), "
        f"{est.memory_gb:.0f} GB resident in all)",
        "assumptions: the cluster's cores as fast as this machine's, one unit per core (a planner per object, "
        "a render worker per core at 1 Cycles thread, its core-seconds = its CPU-seconds, or per two cores at 2 "
        "threads, 2 x its wall time, whichever is cheaper per sample), no idle cores except planning's last "
        f"round (ceil({OBMAN_OBJECTS}/{cores}) rounds of the mean object), no I/O, queueing or node start cost, "
        "worker starts and first samples amortised over render.recycle_every samples; procedural objects stand for ShapeNet's "
        "(bench_real_meshes' 11 real meshes plan in about the same time), rejection rates as measured on these "
        "few samples; CPU only (no GPU was measured: bench/gpu_cycles.py is written, not run)",
    ]
    return lines


def measure(manifests: Path | None = None, grasps: dict | None = None, n_samples: int = 8, n_objects: int = 3,
            threads=(1, 2), cores: int = 400, root: str | os.PathLike | None = None) -> dict:
    """Everything the cost lines need. ``grasps``: a bench_grasps.measure result to reuse (with
    ``cpu_s``), else ``n_objects`` procedural objects are planned; ``manifests``: planned grasps
    for the render shards (else those of the grasp run)."""
    import bench_grasps
    from obman_gen.objects.categories import DEFAULT_CATEGORIES

    with tempfile.TemporaryDirectory(prefix="bench_cost_") as tmp:
        root = Path(root or tmp)
        if grasps is None:
            cats = DEFAULT_CATEGORIES[:max(1, n_objects)]
            grasps = bench_grasps.measure(per_category=1, categories=cats, root=root / "grasps")
            manifests = manifests or root / "grasps" / "manifests"
        g = {"objects": grasps["objects"], "cpu_s_per_object": grasps["cpu_s"] / max(grasps["objects"], 1),
             "wall_s_per_object": grasps["wall_s"] / max(grasps["objects"], 1)}
        render = {t: render_cpu(Path(manifests), root / "render", n_samples, t) for t in threads}
    est = cluster_estimate(g["cpu_s_per_object"], render, cores)
    return {"grasps": g, "render": render, "estimate": est, "cores": cores, "lines": describe(g, render, est, cores)}


def main() -> None:
    r = measure(n_samples=int(os.environ.get("BENCH_COST_SAMPLES", "8")),
                n_objects=int(os.environ.get("BENCH_COST_OBJECTS", "3")),
                cores=int(os.environ.get("BENCH_COST_CORES", "400")))
    print("\n".join(r["lines"]))


if __name__ == "__main__":
    main()
