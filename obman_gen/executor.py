"""One executor for every process pool of the pipeline: grasp planning (``grasps --jobs``), a render
shard's worker and ``launch --engine local``.

Workers are spawned, never forked (bpy and BLAS do not survive a fork). A worker runs ``setup``
once (the hand and library, a Blender scene: seconds to build) and then tasks one at a time; after
``recycle_after`` tasks it is retired and a fresh process takes its place (Blender leaks across
scenes). A task whose worker died (SIGKILL, OOM, segfault) or that raised goes round again up to
``retries`` times, each death costing only the task that worker held; an exception of a
``permanent`` type (an input error: the same inputs would fail again) fails its task at once.
Workers die with the driver (``PR_SET_PDEATHSIG``, and a check of the parent between tasks and at
each progress report where that is missing), so a killed driver's rerun never races an orphan.

Inside a task, :func:`report` sends a progress payload to the driver's ``on_event``.

Base layer: imports nothing of obman_gen's subpackages, grasp_planner or render.
"""
from __future__ import annotations

import logging
import multiprocessing as mp
import os
import pickle
import threading
import time
import traceback
from collections import Counter, deque
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any, Callable, Hashable, Iterable

from obman_gen.orphans import die_with_parent, exit_if_orphaned

log = logging.getLogger(__name__)

__all__ = ["Event", "Executor", "Result", "SetupFailed", "Task", "WorkerDied", "report"]


class WorkerDied(RuntimeError):
    """The worker process holding a task exited before returning its result."""

    exitcode: int | None = None


class SetupFailed(RuntimeError):
    """A worker's ``setup`` raised, so no task could run in it; the setup's error is ``__cause__``."""


@dataclass(frozen=True)
class Task:
    """One unit of work: ``key`` names it in events and results (unique per run), ``args`` are
    passed to the executor's function (picklable)."""

    key: Hashable
    args: tuple = ()


@dataclass
class Result:
    """How a task ended: its return value, or the exception of its last attempt."""

    key: Hashable
    ok: bool
    value: Any = None
    #: The last attempt's exception (rebuilt in the driver; a :class:`WorkerDied` for a dead worker).
    exception: BaseException | None = None
    #: Its traceback as text (an exception crossing processes loses its own).
    traceback: str = ""
    attempts: int = 0
    pids: list[int] = field(default_factory=list)  # the process of each attempt

    @property
    def error(self) -> str | None:
        return None if self.exception is None else f"{type(self.exception).__name__}: {self.exception}"


@dataclass(frozen=True)
class Event:
    """What the driver's ``on_event`` hears, in order for each task.

    ``ready``: a worker finished its setup (``key`` None; payload ``{"wall_s", "cpu_s"}``: from its
    spawn, and the process's CPU seconds); ``start``: an attempt was handed to worker ``pid``
    (payload: the attempt's number, from 1); ``progress``: the task called :func:`report` (payload:
    what it passed); ``retry``: an attempt failed and the task goes round again (payload: why);
    ``done``: the task's :class:`Result` (payload)."""

    kind: str
    key: Hashable | None
    pid: int
    payload: Any = None


OnEvent = Callable[[Event], None]

#: Where :func:`report` sends, while a task runs in this process.
_channel: Callable[[Any], None] | None = None


def report(payload: Any) -> None:
    """Send ``payload`` (picklable) to the driver as a ``progress`` event of the task running here:
    a task's per-object or per-sample progress, while it is still running."""
    if _channel is None:
        raise RuntimeError("executor.report() called outside a task run by an Executor")
    _channel(payload)


class Executor:
    """Run tasks as ``fn(*task.args)`` -- or, with ``setup``, ``fn(state, *task.args)`` where
    ``state = setup(*setup_args)`` is built once per worker process (its ``close()``, if it has
    one, runs when the worker retires) -- in ``jobs`` spawned worker processes, or in this process
    with ``in_process`` (no recycling, no deaths; retries and permanent errors as in workers).

    ``recycle_after`` > 0 retires a worker after that many tasks; ``retries`` is how many further
    attempts a failed task gets; ``permanent`` lists the exception types that fail a task at once.
    A permanent error of ``setup`` fails every task not yet started (each worker would raise it
    again).

    In workers, ``fn``, ``setup`` and the arguments must be picklable (module-level functions,
    classes, their methods), and a driver script keeps its own code under ``if __name__ ==
    "__main__"`` (a spawned worker imports the driver's main module).
    """

    def __init__(self, fn: Callable[..., Any], *, setup: Callable[..., Any] | None = None, setup_args: tuple = (),
                 jobs: int = 1, recycle_after: int = 0, retries: int = 1,
                 permanent: tuple[type[BaseException], ...] = (), in_process: bool = False):
        if jobs < 1 or recycle_after < 0 or retries < 0:
            raise ValueError(f"jobs >= 1, recycle_after >= 0, retries >= 0 (got {jobs}, {recycle_after}, {retries})")
        self.fn, self.setup, self.setup_args = fn, setup, tuple(setup_args)
        self.jobs, self.recycle_after, self.retries = jobs, recycle_after, retries
        self.permanent, self.in_process = tuple(permanent), in_process

    def run(self, tasks: Iterable[Task], on_event: OnEvent | None = None) -> dict[Hashable, Result]:
        """Run every task; returns one :class:`Result` per task, in the tasks' order. An exception
        raised by ``on_event`` stops the workers and propagates."""
        tasks = list(tasks)
        by_key = {t.key: t for t in tasks}
        if len(by_key) != len(tasks):
            raise ValueError("task keys must be unique")
        book = _Book(self.retries, on_event or (lambda ev: None))
        if tasks:
            (self._run_here if self.in_process else self._run_spawned)(by_key, book)
        return {t.key: book.results[t.key] for t in tasks}

    # ---------------------------------------------------------------------------------- here
    def _run_here(self, by_key: dict[Hashable, Task], book: _Book) -> None:
        global _channel
        pid = os.getpid()
        todo = deque(by_key)
        state, have_state = None, self.setup is None
        while todo:
            key = todo.popleft()
            if not have_state:
                t0, c0 = time.perf_counter(), time.process_time()
                try:
                    state, have_state = self.setup(*self.setup_args), True
                except Exception as exc:
                    book.begin(key, pid, announce=False)  # a failed setup costs its task an attempt
                    tb = _format_tb(exc)
                    if self._is_permanent(exc):
                        book.abort(key, pid, _setup_failure(exc), tb, todo)
                    elif book.failed(key, pid, _setup_failure(exc), tb, False):
                        todo.appendleft(key)
                    continue
                book.notify(Event("ready", None, pid, {"wall_s": time.perf_counter() - t0,
                                                        "cpu_s": time.process_time() - c0}))
            book.begin(key, pid)
            prev, _channel = _channel, (lambda p, k=key: book.notify(Event("progress", k, pid, p)))
            try:
                value = self.fn(state, *by_key[key].args) if self.setup is not None else self.fn(*by_key[key].args)
            except Exception as exc:
                if book.failed(key, pid, exc, _format_tb(exc), self._is_permanent(exc)):
                    todo.appendleft(key)
                continue
            finally:
                _channel = prev
            book.succeeded(key, pid, value)
        if have_state:
            _close(state)

    def _is_permanent(self, exc: BaseException) -> bool:
        return isinstance(exc, self.permanent)

    # ------------------------------------------------------------------------------- spawned
    def _run_spawned(self, by_key: dict[Hashable, Task], book: _Book) -> None:
        ctx = mp.get_context("spawn")
        todo = deque(by_key)
        workers: list[_Worker] = []

        def give(w: _Worker, key: Hashable) -> None:
            w.key, w.started = key, True
            w.n_tasks += 1
            book.begin(key, w.pid)
            w.send(by_key[key].args)

        def next_task(w: _Worker) -> None:
            """Give ``w`` the next task, or retire it (recycled, or nothing left)."""
            w.key = None
            if todo and not (self.recycle_after and w.n_tasks >= self.recycle_after):
                give(w, todo.popleft())
            else:
                w.send(None)

        def setup_failed(w: _Worker, exc: BaseException, tb: str, permanent: bool) -> None:
            key, w.key = w.key, None
            book.begin(key, w.pid, announce=False)  # a failed setup costs its task an attempt
            if permanent:
                book.abort(key, w.pid, _setup_failure(exc), tb, todo)
            elif book.failed(key, w.pid, _setup_failure(exc), tb, False):
                todo.appendleft(key)

        def handle(w: _Worker, msg: tuple) -> None:
            kind = msg[0]
            if kind == "ready":  # hand over the task it was spawned for
                book.notify(Event("ready", None, w.pid, {"wall_s": time.perf_counter() - w.t_spawn, "cpu_s": msg[1]}))
                give(w, w.key)
            elif kind == "progress":
                book.notify(Event("progress", w.key, w.pid, msg[1]))
            elif kind == "ok":
                book.succeeded(w.key, w.pid, msg[1])
                next_task(w)
            elif kind == "raised":
                exc, tb, permanent = _unpack(*msg[1:])
                if book.failed(w.key, w.pid, exc, tb, permanent):
                    todo.appendleft(w.key)
                next_task(w)
            elif kind == "setup_failed":  # the worker exits after this message
                setup_failed(w, *_unpack(*msg[1:]))

        def ended(w: _Worker) -> None:
            w.proc.join()
            workers.remove(w)
            if w.key is None:  # retired, or exited after its setup failed
                return
            key, w.key = w.key, None
            if not w.started:
                book.begin(key, w.pid, announce=False)  # died in its setup: that costs an attempt too
            died = WorkerDied(f"worker process died (exit code {w.proc.exitcode})")
            died.exitcode = w.proc.exitcode
            if book.failed(key, w.pid, died, "", False):
                todo.appendleft(key)

        try:
            while todo or workers:
                while todo and len(workers) < self.jobs:  # retiring workers count: at most `jobs` processes
                    workers.append(_Worker.spawn(ctx, self, todo.popleft()))
                ready = set(wait([o for w in workers for o in w.waitables()]))
                for w in list(workers):
                    if w.conn in ready or w.proc.sentinel in ready:
                        for msg in w.drain():  # everything, when it has exited: it sent all before
                            handle(w, msg)
                    if w.proc.sentinel in ready:
                        ended(w)
        finally:
            for w in workers:  # only after an error in the driver: a finished run's workers have exited
                w.proc.terminate()
            for w in workers:
                w.proc.join(5)
                if w.proc.is_alive():
                    w.proc.kill()
                    w.proc.join()


class _Book:
    """Attempts, results and events of one run."""

    def __init__(self, retries: int, notify: OnEvent):
        self.retries, self.notify = retries, notify
        self.attempts: Counter = Counter()
        self.pids: dict[Hashable, list[int]] = {}
        self.results: dict[Hashable, Result] = {}

    def begin(self, key: Hashable, pid: int, announce: bool = True) -> None:
        self.attempts[key] += 1
        self.pids.setdefault(key, []).append(pid)
        if announce:
            self.notify(Event("start", key, pid, self.attempts[key]))

    def succeeded(self, key: Hashable, pid: int, value: Any) -> None:
        self._final(key, pid, Result(key, True, value=value))

    def failed(self, key: Hashable, pid: int, exc: BaseException, tb: str, permanent: bool) -> bool:
        """Count a failed attempt; True when the task goes round again."""
        if permanent or self.attempts[key] > self.retries:
            self._final(key, pid, Result(key, False, exception=exc, traceback=tb))
            return False
        self.notify(Event("retry", key, pid, f"{type(exc).__name__}: {exc}"))
        return True

    def abort(self, key: Hashable, pid: int, failure: SetupFailed, tb: str, todo: deque) -> None:
        """A permanent setup error: ``key`` and every task not yet started fail with it."""
        self._final(key, pid, Result(key, False, exception=failure, traceback=tb))
        while todo:
            self._final(todo.popleft(), pid, Result(key, False, exception=failure, traceback=tb))

    def _final(self, key: Hashable, pid: int, res: Result) -> None:
        res.key, res.attempts, res.pids = key, self.attempts[key], list(self.pids.get(key, []))
        self.results[key] = res
        self.notify(Event("done", key, pid, res))


class _Worker:
    """The driver's side of one worker process."""

    def __init__(self, proc, conn: Connection, key: Hashable, t_spawn: float):
        self.proc, self.conn, self.t_spawn = proc, conn, t_spawn
        self.key: Hashable | None = key  # the task it holds (None: idle or retiring)
        self.started = False  # whether that task was handed over (the first waits for the setup)
        self.n_tasks = 0
        self.eof = False

    @classmethod
    def spawn(cls, ctx, ex: Executor, key: Hashable) -> _Worker:
        ours, theirs = ctx.Pipe(duplex=True)
        proc = ctx.Process(target=_worker_main, name="obman-gen-worker",
                           args=(theirs, os.getpid(), ex.fn, ex.setup, ex.setup_args, ex.permanent))
        t_spawn = time.perf_counter()
        proc.start()
        theirs.close()  # the child's end lives in the child only: its exit reads as EOF here
        return cls(proc, ours, key, t_spawn)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def waitables(self) -> tuple:
        return (self.proc.sentinel,) if self.eof else (self.conn, self.proc.sentinel)

    def send(self, msg: Any) -> None:
        try:
            self.conn.send(msg)
        except OSError:  # it just died: its sentinel says so next
            pass

    def drain(self) -> list[tuple]:
        out = []
        while not self.eof:
            try:
                if not self.conn.poll():
                    break
                out.append(self.conn.recv())
            except (EOFError, OSError):
                self.eof = True
        return out


def _format_tb(exc: BaseException) -> str:
    tb = exc.__traceback__
    # the executor's own frame says nothing about the task
    return "".join(traceback.format_exception(type(exc), exc, tb.tb_next if tb is not None else None))


def _setup_failure(exc: BaseException) -> SetupFailed:
    failure = SetupFailed(f"worker setup failed: {type(exc).__name__}: {exc}")
    failure.__cause__ = exc
    return failure


def _pack(exc: BaseException, permanent: tuple[type[BaseException], ...]) -> tuple:
    try:
        blob = pickle.dumps(exc)
    except Exception:
        blob = None
    return blob, f"{type(exc).__name__}: {exc}", _format_tb(exc), isinstance(exc, permanent)


def _unpack(blob: bytes | None, text: str, tb: str, permanent: bool) -> tuple[BaseException, str, bool]:
    """The worker's exception rebuilt here (its type kept where it unpickles), its traceback, permanence."""
    try:
        exc = pickle.loads(blob) if blob is not None else RuntimeError(text)
    except Exception:
        exc = RuntimeError(text)
    return exc, tb, permanent


def _close(state: Any) -> None:
    close = getattr(state, "close", None)
    if callable(close):
        try:
            close()
        except Exception:  # its tasks' results are in; a failing close must not lose them
            log.exception("closing a worker's state failed")


def _worker_main(conn: Connection, parent_pid: int, fn: Callable[..., Any], setup: Callable[..., Any] | None,
                 setup_args: tuple, permanent: tuple[type[BaseException], ...]) -> None:
    """A worker process: setup, then tasks until the driver says stop (None) or is gone."""
    global _channel
    die_with_parent(parent_pid)
    lock = threading.Lock()  # a task may report from its threads

    def send(msg: tuple) -> None:
        with lock:
            conn.send(msg)

    def progress(payload: Any) -> None:
        exit_if_orphaned(parent_pid)  # where prctl is missing: stop at the next report
        send(("progress", payload))

    try:
        state = setup(*setup_args) if setup is not None else None
    except Exception as exc:
        send(("setup_failed", *_pack(exc, permanent)))
        return
    send(("ready", time.process_time()))
    while True:
        exit_if_orphaned(parent_pid)
        try:
            args = conn.recv()
        except EOFError:  # the driver is gone: exit at once, its rerun owns the files now
            os._exit(3)
        if args is None:
            break
        _channel = progress
        try:
            value = fn(state, *args) if setup is not None else fn(*args)
        except Exception as exc:
            send(("raised", *_pack(exc, permanent)))
            continue
        finally:
            _channel = None
        try:
            send(("ok", value))
        except Exception as exc:  # a value that does not pickle: nothing was written, say why
            send(("raised", *_pack(exc, permanent)))
    _close(state)
