"""obman_gen.executor with real spawned processes (no mocks): results, retries of a task that raised
or whose worker was SIGKILLed, permanent errors, recycling, setup once per worker, progress events,
and workers dying with a SIGKILLed driver."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from procs import alive

import executor_tasks as et
from obman_gen.executor import Event, Executor, SetupFailed, Task, WorkerDied

pytestmark = pytest.mark.timeout(300)




def test_results_come_back_for_every_task():
    tasks = [Task(k, (k,)) for k in range(7)]
    res = Executor(et.square, jobs=2).run(tasks)
    assert list(res) == list(range(7))  # the tasks' order
    assert all(r.ok and r.value == k * k and r.attempts == 1 for k, r in res.items())
    pids = {r.pids[0] for r in res.values()}
    assert os.getpid() not in pids and len(pids) == 2  # two workers, neither of them this process


def test_in_process_runs_here_with_the_same_rules(tmp_path):
    res = Executor(et.fail_first, in_process=True, retries=1).run([Task("a", (str(tmp_path), "a"))])
    assert res["a"].ok and res["a"].attempts == 2 and res["a"].pids == [os.getpid()] * 2


def test_a_task_that_raises_is_retried_then_reported(tmp_path):
    events: list[Event] = []
    ex = Executor(et.always_raises, jobs=1, retries=2)
    res = ex.run([Task("bad", (str(tmp_path), "bad"))], events.append)
    r = res["bad"]
    assert not r.ok and r.attempts == 3 and isinstance(r.exception, RuntimeError)
    assert r.error == "RuntimeError: bad is broken" and "always_raises" in r.traceback
    assert len((tmp_path / "bad.attempts").read_text().split()) == 3
    assert [e.kind for e in events if e.kind in ("start", "retry", "done")] == ["start", "retry"] * 2 + ["start", "done"]
    # a task that fails once succeeds on its retry
    res = Executor(et.fail_first, jobs=1, retries=1).run([Task("x", (str(tmp_path), "x"))])
    assert res["x"].ok and res["x"].attempts == 2 and res["x"].value.startswith("x ok")


def test_a_permanent_error_is_not_retried(tmp_path):
    res = Executor(et.raises_permanent, jobs=1, retries=3, permanent=(et.Permanent,)).run(
        [Task("p", (str(tmp_path), "p"))])
    r = res["p"]
    assert not r.ok and r.attempts == 1 and isinstance(r.exception, et.Permanent)
    assert len((tmp_path / "p.attempts").read_text().split()) == 1


def test_a_worker_killed_mid_task_is_replaced_and_its_task_retried(tmp_path):
    marks = tmp_path
    killed = []

    def killer():
        deadline = time.time() + 120
        pid_file = marks / "victim.pid"
        while time.time() < deadline and not pid_file.is_file():
            time.sleep(0.05)
        time.sleep(0.2)
        pid = int(pid_file.read_text())
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    th = threading.Thread(target=killer)
    th.start()
    events: list[Event] = []
    res = Executor(et.hang_first, jobs=1, retries=1).run([Task("victim", (str(marks), "victim"))], events.append)
    th.join()
    r = res["victim"]
    assert killed and r.ok and r.attempts == 2
    assert r.pids[0] == killed[0] and r.value == r.pids[1] != killed[0]  # a new process did it
    retry = [e for e in events if e.kind == "retry"]
    assert len(retry) == 1 and "worker process died (exit code -9)" in retry[0].payload


def test_a_worker_dying_every_time_fails_its_task_only(tmp_path):
    """Retries exhausted by deaths: a WorkerDied result; the other tasks still run."""
    def killer():
        seen: set[int] = set()
        deadline = time.time() + 120
        while time.time() < deadline and len(seen) < 2:
            for f in tmp_path.glob("worker_*.pid"):
                pid = int(f.read_text())
                if pid not in seen:
                    seen.add(pid)
                    time.sleep(0.1)
                    os.kill(pid, signal.SIGKILL)
            time.sleep(0.05)

    th = threading.Thread(target=killer)
    th.start()
    tasks = [Task("doomed", (str(tmp_path),))]
    res = Executor(et.hang, jobs=1, retries=1).run(tasks)
    th.join()
    r = res["doomed"]
    assert not r.ok and isinstance(r.exception, WorkerDied) and r.exception.exitcode == -9 and r.attempts == 2
    assert len(set(r.pids)) == 2
    res = Executor(et.square, jobs=1).run([Task(1, (3,))])  # nothing left behind in the module's state
    assert res[1].value == 9


def test_recycling_after_n_tasks_starts_a_new_process():
    tasks = [Task(k, (k,)) for k in range(6)]
    res = Executor(et.pid_of_worker, jobs=1, recycle_after=2).run(tasks)
    pids = [res[k].value for k in range(6)]
    assert pids[0] == pids[1] != pids[2] == pids[3] != pids[4] == pids[5] and len(set(pids)) == 3
    same = Executor(et.pid_of_worker, jobs=1).run(tasks)  # no recycling: one worker does all
    assert len({r.value for r in same.values()}) == 1


def test_setup_runs_once_per_worker_and_its_state_is_passed():
    ex = Executor(et.Counter.bump, setup=et.Counter, setup_args=(100,), jobs=1, recycle_after=3)
    ready: list[Event] = []
    res = ex.run([Task(k, (k,)) for k in range(5)], lambda e: ready.append(e) if e.kind == "ready" else None)
    got = [res[k].value for k in range(5)]
    assert [g[3] for g in got] == [100, 101, 102, 103, 104]
    assert [g[2] for g in got] == [1, 2, 3, 1, 2]  # a fresh state in the recycled worker
    assert all(g[1] == 1 for g in got)  # one Counter per process
    assert len(ready) == 2 and all(e.payload["wall_s"] > 0 and e.payload["cpu_s"] > 0 for e in ready)


def test_a_permanent_setup_error_fails_every_task_at_once():
    ex = Executor(et.square, setup=et.broken_setup, setup_args=(0,), jobs=2, permanent=(et.Permanent,))
    res = ex.run([Task(k, (k,)) for k in range(5)])
    assert all(not r.ok and isinstance(r.exception, SetupFailed) for r in res.values())
    assert isinstance(next(iter(res.values())).exception.__cause__, et.Permanent)
    assert sum(r.attempts for r in res.values()) <= 2  # at most one setup per worker, no respawns


def test_progress_events_reach_the_driver_per_task():
    events: list[Event] = []
    res = Executor(et.count_up, jobs=2).run([Task("a", (3,)), Task("b", (2,))], events.append)
    assert res["a"].value == 3 and res["b"].value == 2
    prog = {k: [e.payload for e in events if e.kind == "progress" and e.key == k] for k in "ab"}
    assert prog == {"a": [0, 1, 2], "b": [0, 1]}
    for k in "ab":  # start, its progress, done: in that order, from the same worker
        kinds = [e.kind for e in events if e.key == k]
        assert kinds == ["start", *["progress"] * len(prog[k]), "done"]
        assert len({e.pid for e in events if e.key == k}) == 1
    inline: list[Event] = []
    Executor(et.count_up, in_process=True).run([Task("c", (2,))], inline.append)
    assert [e.payload for e in inline if e.kind == "progress"] == [0, 1]


def test_an_error_of_the_driver_stops_the_workers(tmp_path):
    pids: list[int] = []

    def on_event(e: Event) -> None:
        if e.kind == "start":
            pids.append(e.pid)
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        Executor(et.hang, jobs=2).run([Task(k, (str(tmp_path),)) for k in range(2)], on_event)
    assert pids and not any(alive(p) for p in pids)


def test_killing_the_driver_leaves_no_workeralive(tmp_path):
    """SIGKILL of a driver process (its parent's death is all a worker sees): its workers exit."""
    from procs import worker_pids

    here = Path(__file__).resolve().parent
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(here), str(here.parent), os.environ.get("PYTHONPATH", "")])}
    driver = subprocess.Popen([sys.executable, str(here / "executor_tasks.py"), str(tmp_path)], env=env,
                              start_new_session=True)
    workers: list[int] = []
    try:
        deadline = time.time() + 120
        while time.time() < deadline and len(list(tmp_path.glob("worker_*.pid"))) < 2:
            time.sleep(0.05)
        workers = worker_pids(b"multiprocessing", parent=driver.pid)
        assert len(workers) == 2 and all(alive(w) for w in workers), workers
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait()
        deadline = time.time() + 10
        while time.time() < deadline and any(alive(w) for w in workers):
            time.sleep(0.05)
        assert not any(alive(w) for w in workers), "a worker outlived its driver"
        ticks = {f: f.read_text() for f in tmp_path.glob("worker_*.tick")}
        time.sleep(0.5)
        assert ticks == {f: f.read_text() for f in tmp_path.glob("worker_*.tick")}  # no work behind a rerun's back
    finally:
        for w in workers:
            if alive(w):
                os.kill(w, signal.SIGKILL)
        if driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
