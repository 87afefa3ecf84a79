"""Local engine: the tasks on this machine, in :mod:`obman_gen.executor`'s worker processes.

Workers are spawned (bpy and BLAS do not survive a fork) and recycled after ``recycle`` tasks
(Blender leaks across scenes). A task that raises, or whose worker died (SIGKILL, OOM, segfault),
goes round again up to ``retries`` times; a death costs only the task that worker held. Input
errors come back as a :class:`TaskResult` with ``error`` set (see :func:`run_task`), not retried.
"""
from __future__ import annotations

import sys
from pathlib import Path

from obman_gen.executor import Event, Executor
from obman_gen.executor import Task as ExecutorTask
from obman_gen.executor import report as report_progress

from .progress import Progress
from .tasks import Task, TaskResult, run_task


def _local_task(cfg_dict: dict, task: Task, threads: int) -> TaskResult:
    """One task in a worker process; its progress events travel through the executor."""
    # A driver that imported bpy passes bpy's script folders on sys.path; they shadow the real module.
    sys.path[:] = [p for p in sys.path if "bpy" not in Path(p).parts]
    return run_task(cfg_dict, task, lambda kind, key, n: report_progress((kind, n)), threads=threads)


class LocalEngine:
    name = "local"

    def __init__(self, jobs: int = 1, retries: int = 2, recycle: int = 0):
        self.jobs, self.retries, self.recycle = max(1, jobs), max(0, retries), max(0, recycle)

    def describe(self) -> str:
        return f"local process pool, {self.jobs} workers"

    def execute(self, cfg_dict: dict, tasks: list[Task], threads: int, progress: Progress) -> dict[str, TaskResult | str]:
        """Run ``tasks``; each key maps to its :class:`TaskResult`, or to why its last attempt failed."""
        ex = Executor(_local_task, jobs=self.jobs, recycle_after=self.recycle, retries=self.retries)

        def on_event(ev: Event) -> None:
            if ev.kind == "progress":
                kind, n = ev.payload
                progress.event(kind, ev.key, n)
            elif ev.kind == "retry":
                progress.retried(ev.key, ev.payload)
            elif ev.kind == "done" and ev.payload.ok:
                progress.finished(ev.payload.value)

        results = ex.run([ExecutorTask(t.key, (cfg_dict, t, threads)) for t in tasks], on_event)
        return {key: r.value if r.ok else f"{r.error} (after {r.attempts} attempts)" for key, r in results.items()}
