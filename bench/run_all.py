"""``make bench``: a quick run of every benchmark, printed as one Markdown table.

    .venv/bin/python bench/run_all.py [--grasp-objects 3] [--render-samples 8] [--cost-samples 8]
        [--cluster-cores 400] [--scale-shards 4] [--scale-shard-size 4] [--loader-samples 64]
        [--loader-epochs 3] [--verbose]

Runs, in turn and in this process: the hand forward (bench_hand), procedural object generation
(bench_objects), grasp planning of a few procedural objects with the default configuration's
planner (bench_grasps), one render shard at 256² with body off and on through the real
``render_shard`` pipeline (bench_render, reusing those grasps), CPU-seconds per object and per
sample at 1 and 2 Cycles threads with an ObMan-scale cluster estimate (bench_cost), the dataset
loader with 0 and 2 DataLoader workers (bench_loader), and the same small render plan launched
with 1 then 2 local workers (bench_launch). Every figure is measured in this run. The stages' own
output goes to a log in the temporary folder (--verbose: to the terminal); on a failure its tail
is printed. Each default can also be set by an environment variable: BENCH_GRASP_OBJECTS,
BENCH_RENDER_SAMPLES, BENCH_COST_SAMPLES, BENCH_COST_CORES, BENCH_SCALE_SHARDS,
BENCH_SCALE_SHARD_SIZE, BENCH_LOADER_SAMPLES, BENCH_LOADER_EPOCHS. The full, detailed benchmarks:
``make bench-full`` (each bench_*.py script).
"""
from __future__ import annotations

import argparse
import contextlib
import ctypes
import math
import os
import platform
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _benchutil import load_average  # noqa: E402

LOADER_CONFIGS = ("image + annotations (no depth/segm)", "full (EXR depth, segm, masks, 600 obj pts)")


def _env_int(name: str, default: int) -> int:
    return int(os.environ.get(name, default))


class LoadSampler:
    """The 1-minute load average every ``interval`` seconds while the benchmarks run."""

    def __init__(self, interval: float = 5.0):
        self.samples: list[float] = [load_average()[0]]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(interval,), daemon=True)

    def _run(self, interval: float) -> None:
        while not self._stop.wait(interval):
            self.samples.append(load_average()[0])

    def __enter__(self) -> "LoadSampler":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.samples.append(load_average()[0])


@contextlib.contextmanager
def _captured(log: Path, enabled: bool):
    """Send file descriptors 1 and 2 (this process and the workers it starts) to ``log``."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(log, "ab", buffering=0) as f:
        os.dup2(f.fileno(), 1)
        os.dup2(f.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            with contextlib.suppress(Exception):  # C-level stdio buffers (pybullet prints there)
                ctypes.CDLL(None).fflush(None)
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)


class Runner:
    def __init__(self, log: Path, verbose: bool):
        self.log, self.verbose = log, verbose
        self.rows: list[tuple[str, str, str, str]] = []
        self.stage_seconds: dict[str, float] = {}

    def stage(self, key: str, name: str, fn):
        print(f"[bench] {name} ...", end="" if not self.verbose else "\n", flush=True)
        t0 = time.perf_counter()
        try:
            with _captured(self.log, not self.verbose):
                result = fn()
        except BaseException:
            print(" FAILED", flush=True)
            if not self.verbose and self.log.is_file():
                tail = self.log.read_text(errors="replace").splitlines()[-40:]
                print("\n".join(["[bench] last lines of the log:"] + tail), file=sys.stderr)
            raise
        dt = time.perf_counter() - t0
        self.stage_seconds[key] = dt
        print(f" {dt:.0f} s (load average {load_average()[0]:.2f})", flush=True)
        return result

    def row(self, figure: str, value: str, unit: str, how: str) -> None:
        self.rows.append((figure, value, unit, how))

    def table(self) -> str:
        head = ("figure", "value", "unit", "how measured (size, n)")
        cells = [head] + [tuple(c.replace("|", "\\|") for c in r) for r in self.rows]
        w = [max(len(r[i]) for r in cells) for i in range(4)]
        line = lambda r: "| " + " | ".join(c.ljust(w[i]) if i != 1 else c.rjust(w[i]) for i, c in enumerate(r)) + " |"
        sep = "|" + "|".join("-" * (w[i] + 1) + (":" if i == 1 else "-") for i in range(4)) + "|"
        return "\n".join([line(cells[0]), sep] + [line(r) for r in cells[1:]])


def _fmt(x: float, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if abs(x) >= 1000:
        return f"{x:,.0f}"
    if abs(x) >= 100:
        return f"{x:.0f}"
    return f"{x:.{digits}f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasp-objects", type=int, default=_env_int("BENCH_GRASP_OBJECTS", 3),
                    help="procedural objects planned, one per category in the default order (default 3)")
    ap.add_argument("--render-samples", type=int, default=_env_int("BENCH_RENDER_SAMPLES", 8),
                    help="samples in the render shard, for body off and for body on (default 8)")
    ap.add_argument("--scale-shards", type=int, default=_env_int("BENCH_SCALE_SHARDS", 4))
    ap.add_argument("--scale-shard-size", type=int, default=_env_int("BENCH_SCALE_SHARD_SIZE", 4))
    ap.add_argument("--scale-size", type=int, default=256, help="image side of the scaling plan")
    ap.add_argument("--cost-samples", type=int, default=_env_int("BENCH_COST_SAMPLES", 8),
                    help="samples per render shard for the CPU-s figures, at 1 and at 2 Cycles threads (default 8)")
    ap.add_argument("--cluster-cores", type=int, default=_env_int("BENCH_COST_CORES", 400),
                    help="cores of the cluster the ObMan-scale estimate is for (default 400)")
    ap.add_argument("--loader-samples", type=int, default=_env_int("BENCH_LOADER_SAMPLES", 64))
    ap.add_argument("--loader-epochs", type=int, default=_env_int("BENCH_LOADER_EPOCHS", 3))
    ap.add_argument("--verbose", action="store_true", help="show the stages' own output instead of logging it")
    args = ap.parse_args(argv)

    t_start = time.perf_counter()
    load0 = load_average()
    cpus = os.cpu_count()
    try:
        from importlib.metadata import version

        bpy_version = version("bpy")
    except Exception:
        bpy_version = "?"
    print(f"[bench] quick benchmarks on {platform.node()}: {cpus} CPUs, load average at start "
          f"{load0[0]:.2f} / {load0[1]:.2f} / {load0[2]:.2f} (1 / 5 / 15 min)", flush=True)

    with tempfile.TemporaryDirectory(prefix="obman_bench_") as tmp, LoadSampler() as loads:
        tmp = Path(tmp)
        run = Runner(tmp / "bench.log", args.verbose)
        with _captured(run.log, not args.verbose):  # pybullet announces itself on import
            import bench_cost
            import bench_grasps
            import bench_hand
            import bench_launch
            import bench_loader
            import bench_objects
            import bench_render
            from obman_gen.objects.categories import DEFAULT_CATEGORIES

        # -- hand forward
        h = run.stage("hand", "hand forward (bench_hand)", bench_hand.measure)
        how = f"batch {h['batch']}, {h['repeats']} passes after a warm-up, {h['n_verts']} verts"
        run.row("hand forward, numpy float64", _fmt(h["numpy_float64"]), "poses/s", how)
        run.row("hand forward, torch float32", _fmt(h["torch_float32"]), "poses/s", f"{how}, {h['torch_threads']} torch threads")
        run.row("hand forward, torch float64", _fmt(h["torch_float64"]), "poses/s", f"{how}, {h['torch_threads']} torch threads")

        # -- procedural objects
        o = run.stage("objects", "procedural objects (bench_objects)", lambda: bench_objects.measure(5))
        med = {c: r["ms_median"] for c, r in o.items()}
        slow = max(med, key=med.get)
        run.row("object generation (median of category medians)", _fmt(statistics.median(med.values()), 1),
                "ms/instance", f"5 instances x {len(med)} categories; slowest {slow} {med[slow]:.1f} ms")

        # -- grasps (full planner of the default config); the render stages reuse these grasps
        n_obj = max(1, args.grasp_objects)
        cats = DEFAULT_CATEGORIES[:min(n_obj, len(DEFAULT_CATEGORIES))]
        per_cat = math.ceil(n_obj / len(cats))
        g = run.stage("grasps", f"grasp planning, {per_cat * len(cats)} objects (bench_grasps)",
                      lambda: bench_grasps.measure(per_category=per_cat, categories=cats, root=tmp / "work"))
        t = g["s_per_object"]
        planner = f"{g['n_chains']} chains x {g['n_steps']} steps, simulation {'on' if g['simulate'] else 'off'}"
        run.row("grasp planning (median)", _fmt(t["median"], 1), "s/object",
                f"{g['objects']} objects ({', '.join(cats)}), default-config planner ({planner}), 1 core; "
                f"min {t['min']:.1f}, max {t['max']:.1f}")
        run.row("grasp success (2 kept grasps with epsilon > 0)", f"{g['ok2']}/{g['objects']}", "objects",
                f"same run; {g['kept']} kept grasps, max penetration {g['pen_max_mm']:.2f} mm, "
                f"median sim displacement {_fmt(g['sim_median_mm'], 1)} mm")
        man = tmp / "work" / "manifests"

        # -- render: the real render_shard pipeline, one spawned worker
        n = args.render_samples
        r = run.stage("render", f"render, {n}-sample shard x body off/on (bench_render)",
                      lambda: bench_render.measure(n, 256, manifests=man, root=tmp / "render"))
        reasons = sorted({k for key in ("body_off", "body_on") for k in r[key]["rejections"]})
        for key in ("body_off", "body_on"):
            b, body = r[key], key.replace("_", " ")
            run.row(f"render, {body}", _fmt(b["s_per_sample"]), "s/sample",
                    f"render_shard, {b['rendered']}/{b['samples']} samples at {r['size']}², {b['samples_per_quality']} "
                    f"spp{' + OIDN' if b['denoise'] else ''}, HO+H+O + all passes, 1 worker ({cpus} Cycles threads), its "
                    f"start included; "
                    f"{b['cycles_s_per_sample']:.2f} s/sample in Cycles' render calls")
            run.row(f"render steady-state pipeline/render-call time, {body}", _fmt(b["steady_over_render"]), "ratio",
                    f"same shard: wall inside the samples after the worker's first over wall inside their Cycles "
                    f"render calls ({_fmt(b['in_samples_over_render'])} with the first sample; worker start "
                    f"{_fmt(b['worker_start_s'], 1)} s excluded); pre-pass {1e3 * b['prepass_s_per_sample']:.0f} ms/sample")
        for key in ("body_off", "body_on"):
            b, body = r[key], key.replace("_", " ")
            att = max(b["n_attempts"], 1)
            run.row(f"render rejected attempts, {body}: all filters", _fmt(100 * b["rejected_attempts"] / att, 0),
                    "% of attempts", f"{b['rejected_attempts']} of {b['n_attempts']} attempts for {b['samples']} "
                    f"samples (shard completion record)")
            for reason in reasons:
                k = b["rejections"].get(reason, 0)
                run.row(f"render rejected attempts, {body}: {reason}", _fmt(100 * k / att, 0), "% of attempts",
                        f"{k} of {b['n_attempts']} attempts")
        for key in ("body_off", "body_on"):
            run.row(f"render worker peak RSS, {key.replace('_', ' ')}", _fmt(r[key]["worker_peak_rss_mb"], 0), "MB",
                    f"VmHWM of the render_shard worker (polled 4/s), {r[key]['samples']} samples at {r['size']}²")

        # -- cost figures: CPU-s per unit, peak RSS per worker, an ObMan-scale run on a cluster
        c = run.stage("cost", f"CPU cost, {args.cost_samples}-sample shards at 1 and 2 Cycles threads (bench_cost)",
                      lambda: bench_cost.measure(man, grasps=g, n_samples=args.cost_samples, threads=(1, 2),
                                                 cores=args.cluster_cores, root=tmp / "cost"))
        run.row("grasp planning CPU", _fmt(c["grasps"]["cpu_s_per_object"], 1), "CPU-s/object",
                f"getrusage (self + children) over the grasp planning above, {c['grasps']['objects']} objects")
        for t, x in sorted(c["render"].items()):
            run.row(f"render CPU, {t} Cycles thread{'s' if t > 1 else ''}", _fmt(x["warm_cpu_s_per_sample"]), "CPU-s/sample",
                    f"worker process_time inside the samples after its first ({x['cpu_s_per_sample']:.2f} with it), "
                    f"{x['rendered']}/{x['samples']} samples at 256², body on, "
                    f"worker start excluded; {x['wall_s_per_sample']:.2f} s/sample wall, "
                    f"{x['cycles_s_per_sample']:.2f} in Cycles, pre-pass {1e3 * x['prepass_s_per_sample']:.0f} ms")
            run.row(f"render steady-state pipeline/render-call time, {t} thread{'s' if t > 1 else ''}",
                    _fmt(x["steady_over_render"]), "ratio",
                    f"wall inside the samples after the worker's first over wall inside their Cycles render calls "
                    f"({_fmt(x['in_samples_over_render'])} with the first)")
            run.row(f"render worker start, {t} thread{'s' if t > 1 else ''}", _fmt(x["start_wall_s"]), "s",
                    f"spawn to SampleRenderer ready; {x['start_cpu_s']:.1f} CPU-s")
            run.row(f"render worker peak RSS, {t} thread{'s' if t > 1 else ''}", _fmt(x["worker_peak_rss_mb"], 0), "MB",
                    "VmHWM of the worker (polled 4/s)")
            by = x["rejected_by"]
            run.row(f"render rejected attempts by stage, {t} thread{'s' if t > 1 else ''}",
                    ", ".join(f"{k} {v}" for k, v in sorted(by.items())) or "none", "attempts",
                    "sampler: body at the camera; raster: the pre-pass, no Cycles; cycles: after Cycles renders")
        e = c["estimate"]
        run.row("ObMan-scale run, CPU", _fmt(e.core_h, 0), "core-hours",
                f"153K samples + 2,772 objects; grasps {e.grasp_core_h:,.0f}, render {e.render_core_h:,.0f} "
                f"(assumptions below the table)")
        run.row(f"ObMan-scale run on {c['cores']} cores", _fmt(e.wall_h, 2), "h wall",
                f"grasps {e.grasp_wall_h:.2f} h + render {e.render_wall_h:.2f} h, {e.workers} workers x "
                f"{e.render_threads} thread(s), {e.memory_gb:.0f} GB resident")
        cost_lines = c["lines"]

        # -- loader
        lo = run.stage("loader", "dataset loader (bench_loader)",
                       lambda: bench_loader.measure(args.loader_samples, args.loader_epochs, list(LOADER_CONFIGS),
                                                    root=tmp / "loader"))
        for name in LOADER_CONFIGS:
            for w, x in lo["rates"][name].items():
                run.row(f"loader, {name.split(' (')[0]}, {w} workers", _fmt(x["samples_s"], 0), "samples/s",
                        f"{lo['samples']} fabricated samples at 256², batch {lo['batch']}, {lo['epochs']} epochs "
                        f"after a warm-up; {x['per_cpu_s']:.0f} samples/CPU-s")

        # -- render scaling over local workers
        sh, ss, sz = args.scale_shards, args.scale_shard_size, args.scale_size
        s = run.stage("scaling", f"render scaling, {sh}x{ss} samples, jobs 1 and 2 (bench_launch)",
                      lambda: bench_launch.measure(man, sh, ss, sz, jobs=(1, 2), root=tmp / "launch"))
        for j, x in s["runs"].items():
            run.row(f"render throughput, launch local jobs={j}", _fmt(x["samples_s"], 3), "samples/s",
                    f"{x['samples']} samples ({sh} shards x {ss}) at {sz}², body on, {x['threads_per_worker']} Cycles "
                    f"threads/worker, starts included, {x['seconds']:.0f} s; peak RSS/worker "
                    f"{_fmt(x['worker_peak_rss_mb'], 0)} MB; load {x['load_before']:.1f} before"
                    + ("" if x["ok"] else f"; {x['failed']} FAILED"))
        if 2 in s["runs"]:
            run.row("render scaling 1 -> 2 workers", _fmt(s["runs"][2]["speedup"]), "x speed-up",
                    "samples/s with jobs=2 over jobs=1 (ideal 2.00 on 2 idle cores)")

    total = time.perf_counter() - t_start
    load1 = load_average()
    print()
    print(f"Machine: {cpus} CPUs ({platform.processor() or platform.machine()}), Python {platform.python_version()}, "
          f"bpy {bpy_version}. Load average at start {load0[0]:.2f} / {load0[1]:.2f} / {load0[2]:.2f} "
          f"(1 / 5 / 15 min); during the run (1 min, sampled every 5 s) mean {statistics.mean(loads.samples):.2f}, "
          f"max {max(loads.samples):.2f}; at the end {load1[0]:.2f}. Other jobs may share the machine.")
    print()
    print(run.table())
    print()
    print("Cost model (bench_cost):")
    print("\n".join(f"- {line}" for line in cost_lines))
    print()
    print(f"Total wall time: {total:.0f} s ("
          + ", ".join(f"{k} {v:.0f} s" for k, v in run.stage_seconds.items()) + ")")
    return 0


if __name__ == "__main__":
    sys.exit(main())
