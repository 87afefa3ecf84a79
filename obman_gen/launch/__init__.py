"""``obman-gen launch grasps|render --engine local|ray``: the stages spread over many workers.

The driver lists the tasks still to do (objects without a finished grasp file, shards
without a completion record), hands them to an engine -- a local process pool or Ray --
shows one progress bar, records what failed and ends with a summary line. Tasks are the
same idempotent, resumable units as ``obman-gen grasps`` / ``obman-gen render --shard n``, so a
launch can be killed and run again, and shards launched here mix freely with SLURM jobs.
"""
from __future__ import annotations

import copy
import json
import logging
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from obman_gen.atomic import write_text
from obman_gen.config import Config
from obman_gen.errors import UserError

from .progress import Progress
from .tasks import Task, TaskResult, absolute_paths, grasp_tasks, render_tasks

log = logging.getLogger(__name__)

STAGES = ("grasps", "render")
ENGINES = ("local", "ray")


class LaunchError(UserError, RuntimeError):
    pass


@dataclass
class LaunchSummary:
    stage: str
    engine: str
    tasks: int  # tasks submitted
    skipped: int  # objects / shards already finished before the launch
    units_done: int  # objects planned / samples rendered by this launch
    units_resumed: int = 0  # found finished when a task (or its retry after a crash) started
    failed_tasks: list[str] = field(default_factory=list)
    failed_units: int = 0
    retries: int = 0
    seconds: float = 0.0
    worker_pids: dict[str, list[int]] = field(default_factory=dict)  # per task, one pid per attempt

    @property
    def ok(self) -> bool:
        return not self.failed_tasks and not self.failed_units

    def __str__(self) -> str:
        unit = "objects" if self.stage == "grasps" else "samples"
        what = "objects" if self.stage == "grasps" else "shards"
        rate = self.units_done / self.seconds if self.seconds else 0.0
        return (f"launch {self.stage} ({self.engine}): {self.tasks} tasks, {self.skipped} {what} already done; "
                f"{self.units_done} {unit} done ({self.units_resumed} more found done), {self.failed_units} {unit} "
                f"failed, {len(self.failed_tasks)} tasks failed, "
                f"{self.retries} retries; {rate:.3f} {unit}/s ({self.seconds:.0f} s wall)")


def _probe_local_device(device: str) -> None:
    """Fail before any task starts when a GPU is asked for and this machine has none (checked in a
    subprocess: importing bpy here would leak its script folders into every spawned worker)."""
    if device.upper() in ("CPU", "AUTO"):
        return
    code = "import json; from render.blender_scene import available_gpus; print(json.dumps(available_gpus()))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    try:
        found = json.loads(res.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError) as exc:
        raise LaunchError(f"could not probe the render devices: {res.stderr.strip()[-500:]}") from exc
    if not found.get(device.upper()):
        have = {k: v for k, v in found.items() if v} or "none"
        raise LaunchError(f"render.device={device} but Cycles finds no {device.upper()} device on this machine "
                          f"(GPUs found: {have}); set render.device=CPU or AUTO, or install the GPU driver")


def make_engine(name: str, *, address: str | None, jobs: int, retries: int, recycle: int,
                cpus_per_task: float, gpus_per_task: float):
    if name == "local":
        from .local import LocalEngine

        return LocalEngine(jobs=jobs or os.cpu_count() or 1, retries=retries, recycle=recycle)
    if name == "ray":
        from .ray_engine import RayEngine

        return RayEngine(address=address, jobs=jobs, retries=retries, recycle=recycle,
                         cpus_per_task=cpus_per_task, gpus_per_task=gpus_per_task)
    raise LaunchError(f"unknown engine {name!r}; use one of {ENGINES}")


def launch(cfg: Config, stage: str, engine: str = "local", *, address: str | None = None, jobs: int = 0,
           retries: int = 2, recycle: int | None = None, batch: int = 1, cpus_per_task: float = 1.0,
           split: str | None = None, category: str | None = None, limit: int | None = None,
           shards: list[int] | None = None, progress: bool | None = None) -> LaunchSummary:
    """Run ``stage`` over ``engine``; returns the summary (also printed). Resumes any earlier launch."""
    if stage not in STAGES:
        raise LaunchError(f"unknown stage {stage!r}; use one of {STAGES}")
    t0 = time.perf_counter()
    cfg = absolute_paths(copy.deepcopy(cfg))
    gpu = stage == "render" and cfg.render.device.upper() != "CPU"
    if stage == "grasps":
        tasks, skipped = grasp_tasks(cfg, split=split, category=category, limit=limit, batch=batch)
        unit, total = "obj", sum(t.units for t in tasks)
        recycle = 0 if recycle is None else recycle
    else:
        tasks, skipped = render_tasks(cfg, shards)
        unit, total = "sample", sum(t.units for t in tasks)
        # Recycle workers about every render.recycle_every samples, as the single-machine runner does.
        recycle = max(1, cfg.render.recycle_every // cfg.render.shard_size) if recycle is None else recycle
        if engine == "local":
            _probe_local_device(cfg.render.device)
    n_workers = jobs or os.cpu_count() or 1
    # Each worker gets its share of the cores (Cycles and BLAS default to all of them).
    threads = max(1, int(cpus_per_task)) if engine == "ray" else max(1, (os.cpu_count() or 1) // n_workers)
    eng = make_engine(engine, address=address, jobs=jobs, retries=retries, recycle=recycle,
                      cpus_per_task=cpus_per_task,
                      gpus_per_task=1.0 if gpu and cfg.render.device.upper() != "AUTO" else 0.0)
    summary = LaunchSummary(stage=stage, engine=engine, tasks=len(tasks), skipped=skipped, units_done=0)
    if not tasks:
        summary.seconds = time.perf_counter() - t0
        log.info("%s", summary)
        return summary
    bar = Progress(total=total, unit=unit, desc=f"{stage} ({engine})", enabled=progress)
    try:
        if engine == "ray":
            eng.connect()
            if gpu and cfg.render.device.upper() == "AUTO":
                import ray

                eng.gpus_per_task = 1.0 if ray.cluster_resources().get("GPU", 0) >= 1 else 0.0
        bar.bar.write(f"{stage}: {len(tasks)} tasks on {eng.describe()}; {skipped} already done")
        results = eng.execute(cfg.to_dict(), tasks, threads, bar)
    finally:
        bar.close()
        if hasattr(eng, "close"):
            eng.close()
    summary.retries = len(bar.retries)
    summary.worker_pids = dict(bar.pids)
    by_key = {t.key: t for t in tasks}
    unit_failures: list[dict] = []
    for key, res in results.items():
        if isinstance(res, TaskResult) and res.error:
            results[key] = res.error
            summary.failed_tasks.append(key)
        elif isinstance(res, TaskResult):
            summary.units_done += res.done
            summary.units_resumed += res.resumed
            summary.failed_units += len(res.failures)
            unit_failures += [dict(f, task=key) for f in res.failures]
        else:
            summary.failed_tasks.append(key)
    _record_failures(cfg, stage, [(by_key[k], results[k]) for k in summary.failed_tasks], unit_failures)
    summary.seconds = time.perf_counter() - t0
    for key in summary.failed_tasks[:10]:
        log.warning(f"{key} failed: {results[key]}")
    if stage == "grasps":
        from grasp_planner.grasp_file import side_grasps_dir
        from grasp_planner.run import count_kept

        for side in cfg.hand.sides:
            ids = [oid for t in tasks for s, oid in t.items if s == side]
            kept, with2, eps = count_kept(side_grasps_dir(cfg.paths.manifests_dir, side, cfg.hand.sides), ids)
            log.info(f"grasps ({side} hand): {kept} grasps kept for the {len(ids)} objects launched, {with2} objects "
                     f"with 2, {100 * eps / max(kept, 1):.0f}% with epsilon > 0")
    log.info("%s", summary)
    return summary


def _append_jsonl(path: Path, rows: list[dict]) -> None:
    if rows:
        old = path.read_text() if path.is_file() else ""
        write_text(path, old + "".join(json.dumps(r, default=str) + "\n" for r in rows))


def _record_failures(cfg: Config, stage: str, failed_tasks: list[tuple[Task, str]], unit_failures: list[dict]) -> None:
    """grasps: one line per object in ``grasps/failed.jsonl`` (the single-machine runner's file);
    render: one line per task in ``<out>/shards/failed_tasks.jsonl`` (sample errors are in the shard's own file)."""
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S")
    if stage == "grasps":
        rows = [{"object_id": f["item"], "error": f["error"], "reason": f.get("reason", f["error"]),
                 "traceback": f.get("traceback"), "task": f["task"], "time": stamp} for f in unit_failures]
        # A task that died whole (worker lost, timeout) fails each of its objects for that reason.
        rows += [{"object_id": oid, "side": side, "error": why, "reason": why, "task": t.key, "time": stamp}
                 for t, why in failed_tasks for side, oid in t.items]
        _append_jsonl(Path(cfg.paths.manifests_dir) / "grasps" / "failed.jsonl", rows)
    else:
        rows = [{"task": t.key, "shard": t.items[0], "error": why, "time": stamp} for t, why in failed_tasks]
        _append_jsonl(Path(cfg.paths.out_dir) / "shards" / "failed_tasks.jsonl", rows)
