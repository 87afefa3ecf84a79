"""Task functions for tests/test_executor.py: importable by name in spawned workers (a test module
is not), each a real piece of work with a visible side effect where the test needs one."""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from obman_gen.executor import report


class Permanent(ValueError):
    """An input error: the same task would fail again."""


def square(x: int) -> int:
    return x * x


def pid_of_worker(_: int) -> int:
    return os.getpid()


def fail_first(marks: str, key: str) -> str:
    """Raises on its first attempt (a mark file remembers it), returns the pid on the next."""
    mark = Path(marks) / f"{key}.tried"
    if not mark.exists():
        mark.write_text(str(os.getpid()))
        raise RuntimeError(f"{key}: first attempt fails")
    return f"{key} ok in {os.getpid()}"


def always_raises(marks: str, key: str) -> None:
    with open(Path(marks) / f"{key}.attempts", "a") as f:
        f.write(f"{os.getpid()}\n")
    raise RuntimeError(f"{key} is broken")


def raises_permanent(marks: str, key: str) -> None:
    with open(Path(marks) / f"{key}.attempts", "a") as f:
        f.write(f"{os.getpid()}\n")
    raise Permanent(f"{key}: bad input")


def hang_first(marks: str, key: str) -> int:
    """First attempt: write this process's pid and sleep (the test SIGKILLs it); next: return the pid."""
    mark = Path(marks) / f"{key}.pid"
    if not mark.exists():
        mark.write_text(str(os.getpid()))
        time.sleep(120)
        raise AssertionError("the worker was not killed")
    return os.getpid()


def hang(marks: str) -> None:
    """Write this process's pid, then work for a long time (for the parent-kill test)."""
    (Path(marks) / f"worker_{os.getpid()}.pid").write_text(str(os.getpid()))
    for _ in range(1200):
        time.sleep(0.1)
        (Path(marks) / f"worker_{os.getpid()}.tick").write_text(str(time.time()))


def count_up(n: int) -> int:
    for i in range(n):
        report(i)
    return n


class Counter:
    """Worker state built once per process: counts the tasks it ran."""

    instances = 0

    def __init__(self, start: int):
        Counter.instances += 1
        self.start, self.n, self.built = start, 0, Counter.instances

    def bump(self, x: int) -> tuple[int, int, int, int]:
        self.n += 1
        return os.getpid(), self.built, self.n, self.start + x


def broken_setup(_: int) -> None:
    raise Permanent("no such hand model")


def _drive(marks: str) -> None:
    """The parent-kill test's driver: two workers doing long tasks."""
    from obman_gen.executor import Executor, Task

    Executor(hang, jobs=2).run([Task(k, (marks,)) for k in range(2)])


if __name__ == "__main__":
    _drive(sys.argv[1])
