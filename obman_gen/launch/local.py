"""Local engine: a ``concurrent.futures`` process pool on this machine.

Workers are spawned (never forked: bpy and BLAS do not survive a fork) and recycled after
``recycle`` tasks (Blender leaks across scenes): the pool takes ``jobs * recycle`` tasks, is shut
down and replaced. (``max_tasks_per_child`` would be the obvious tool, but Python 3.11's executor
can stop replacing exited workers and hang: measured here, a 26-shard launch stalled after 8.)
A task that raises is resubmitted; a worker that dies (SIGKILL, OOM, segfault) breaks the pool,
which is rebuilt and every unfinished task resubmitted -- only the tasks that had started count
the failed attempt.
"""
from __future__ import annotations

import multiprocessing as mp
import queue as queue_mod
from collections import Counter
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from .progress import Progress
from .tasks import Task, TaskResult, run_task

_EVENTS = None  # the worker's end of the event queue, set by the pool initializer


def _init_worker(events) -> None:
    import sys
    from pathlib import Path

    # A driver that imported bpy passes bpy's script folders on sys.path; they shadow the real module.
    sys.path[:] = [p for p in sys.path if "bpy" not in Path(p).parts]
    global _EVENTS
    _EVENTS = events


def _report(kind: str, key: str, n: int) -> None:
    _EVENTS.put((kind, key, n))


def _pool_task(cfg_dict: dict, task: Task, threads: int) -> TaskResult:
    return run_task(cfg_dict, task, _report, threads=threads)


class LocalEngine:
    name = "local"

    def __init__(self, jobs: int = 1, retries: int = 2, recycle: int = 0):
        self.jobs, self.retries, self.recycle = max(1, jobs), max(0, retries), max(0, recycle)

    def describe(self) -> str:
        return f"local process pool, {self.jobs} workers"

    def execute(self, cfg_dict: dict, tasks: list[Task], threads: int, progress: Progress) -> dict[str, TaskResult | str]:
        ctx = mp.get_context("spawn")
        events = ctx.Queue()
        pending = {t.key: t for t in tasks}
        attempts: Counter = Counter()
        out: dict[str, TaskResult | str] = {}

        def fail_or_retry(key: str, why: str) -> bool:
            """Count a failed attempt; True when the task goes round again."""
            attempts[key] += 1
            if attempts[key] > self.retries:
                out[key] = f"{why} (after {attempts[key]} attempts)"
                pending.pop(key)
                return False
            progress.retried(key, why)
            return True

        while pending:
            running: set[str] = set()
            # One pool per round of jobs * recycle tasks: every worker process does about `recycle`.
            keys = list(pending)[: self.jobs * self.recycle] if self.recycle else list(pending)
            with ProcessPoolExecutor(max_workers=min(self.jobs, len(keys)), mp_context=ctx,
                                     initializer=_init_worker, initargs=(events,)) as pool:
                futs = {pool.submit(_pool_task, cfg_dict, pending[k], threads): k for k in keys}
                broken = False
                while futs and not broken:
                    done, _ = wait(list(futs), timeout=0.5, return_when=FIRST_COMPLETED)
                    self._drain(events, progress, running)
                    for f in done:
                        key = futs.pop(f)
                        try:
                            out[key] = f.result()
                            pending.pop(key)
                            running.discard(key)
                            progress.finished(out[key])
                        except BrokenProcessPool:
                            broken = True
                        except Exception as exc:  # the task raised: resubmit it to the same pool
                            running.discard(key)
                            if fail_or_retry(key, f"{type(exc).__name__}: {exc}"):
                                futs[pool.submit(_pool_task, cfg_dict, pending[key], threads)] = key
                self._drain(events, progress, running)
            if broken:  # a worker died; whoever was running pays an attempt, the rest just go round
                for key in sorted(running):
                    if key in pending:
                        fail_or_retry(key, "worker process died")
        return out

    @staticmethod
    def _drain(events, progress: Progress, running: set[str]) -> None:
        while True:
            try:
                kind, key, n = events.get_nowait()
            except queue_mod.Empty:
                return
            if kind == "start":
                running.add(key)
            progress.event(kind, key, n)
