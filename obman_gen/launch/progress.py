"""One progress bar over every worker of an engine (a cluster's included).

Tasks send ``("start", key, pid)`` when an attempt begins and ``("unit", key, n)`` per finished
object or sample; the engine forwards them here from its queue. Units are only reported for
work done by the attempt (a retry skips what its predecessor finished), so the bar never
counts a sample twice.
"""
from __future__ import annotations

import time
from collections import Counter

from tqdm import tqdm

from .tasks import TaskResult


class Progress:
    def __init__(self, total: int, unit: str, desc: str, enabled: bool | None = None):
        self.bar = tqdm(total=total, unit=unit, desc=desc, disable=None if enabled is None else not enabled)
        self.starts: Counter = Counter()
        self.pids: dict[str, list[int]] = {}  # worker process of each attempt, per task
        self.retries: list[tuple[str, str]] = []
        self.units = 0
        self.t0 = time.perf_counter()

    def event(self, kind: str, key: str, n: int) -> None:
        if kind == "start":
            self.starts[key] += 1
            self.pids.setdefault(key, []).append(n)
        elif kind == "unit":
            self.units += n
            self.bar.update(n)

    def retried(self, key: str, why: str) -> None:
        self.retries.append((key, why))
        self.bar.write(f"retrying {key}: {why.splitlines()[0]}")

    def finished(self, result: TaskResult) -> None:
        self.bar.set_postfix_str(f"last {result.key}", refresh=False)

    def close(self) -> None:
        self.bar.close()

    @property
    def seconds(self) -> float:
        return time.perf_counter() - self.t0
