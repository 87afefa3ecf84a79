"""Long runs under faults end byte-identical to an uninterrupted run (issue 30).

The reference: 104 tiny samples over 13 shards, rendered by ``obman-gen launch`` with one worker.
Then the same dataset:

- by the real CLI with two workers, SIGKILLed (its whole process group) at seeded random moments,
  half of them the moment a file is being written (a writer's temporary file appears), then run
  again until it completes;
- as Ray tasks with two workers, one Ray worker process SIGKILLed mid-task (the task is retried).

Every sample file, object model and hand model file is compared byte for byte, and each shard
record's checksums; ``verify`` passes on each. The second run is also the 1- against 2-worker
comparison: the same shards rendered by one worker and by two give the same bytes.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("bpy")

from tiny_pipeline import TINY_RENDER, shard_cfg  # noqa: E402

from obman_gen.dataset.verify import verify_dataset  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1800)]

N, SHARD = 104, 8
KILLS = 10
SEED = 30
COMPARED = ("train", "objects", "hand_model")


def _files(root: Path) -> dict[str, bytes]:
    out = {}
    for top in COMPARED:
        for p in sorted((root / top).rglob("*")):
            if p.is_file() and not p.name.startswith("."):
                out[str(p.relative_to(root))] = p.read_bytes()
    return out


def _record_sums(root: Path) -> dict[str, dict]:
    recs = {}
    for p in sorted((root / "shards").glob("shard_*.json")):
        rec = json.loads(p.read_text())
        recs[p.name] = {k: rec[k] for k in ("start", "stop", "meta_sha256", "file_sha256", "plan_hash")}
    return recs


def _assert_identical(a: Path, b: Path) -> int:
    fa, fb = _files(a), _files(b)
    assert fa.keys() == fb.keys(), sorted(set(fa) ^ set(fb))[:10]
    differ = [k for k in fa if fa[k] != fb[k]]
    assert not differ, f"{len(differ)} files differ, e.g. {differ[:5]}"
    assert _record_sums(a) == _record_sums(b)
    return len(fa)


@pytest.fixture(scope="module")
def reference(planned, tmp_path_factory) -> Path:
    from obman_gen.launch import launch

    out = tmp_path_factory.mktemp("faultruns") / "ref"
    s = launch(shard_cfg(planned, out, n=N, extra=(f"render.shard_size={SHARD}",)), "render", "local", jobs=1,
               progress=False)
    assert s.tasks == N // SHARD and not s.failed_tasks and s.units_done == N, s
    rep = verify_dataset(out)
    assert rep.ok, rep.problems[:5]
    metas = [p.read_bytes() for p in sorted((out / "train" / "meta").glob("*.pkl"))]
    assert len(metas) == N and len(set(metas)) == N
    return out


def _n_done(out: Path) -> int:
    meta = out / "train" / "meta"
    return len(list(meta.glob("*.pkl"))) if meta.is_dir() else 0


def _writing(out: Path) -> bool:
    """A writer's temporary file is in a sample folder right now."""
    for d in ("meta", "rgb", "segm", "depth", "depth_exr"):
        try:
            if any(e.name.startswith(".") for e in os.scandir(out / "train" / d)):
                return True
        except FileNotFoundError:
            pass
    return False


def test_killed_at_random_and_rerun_until_done_equals_the_uninterrupted_run(planned, reference, tmp_path):
    out = tmp_path / "killed"
    sets = [f"paths.manifests_dir={json.dumps(str(planned / 'manifests'))}", f"paths.out_dir={json.dumps(str(out))}",
            f"render.n_train={N}", "render.n_val=0", "render.n_test=0", f"render.shard_size={SHARD}", *TINY_RENDER]
    cmd = [sys.executable, "-m", "obman_gen.cli", *(f"--set={s}" for s in sets), "launch", "render", "--jobs", "2"]
    rng = np.random.default_rng(SEED)
    kills = during_writes = 0
    progress = []
    while kills < KILLS:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        # Each run is killed while it renders: after its first new sample, at a seeded random moment
        # (odd kills: the moment a writer's temporary file is seen, i.e. during a write).
        on_write, n0 = kills % 2 == 1, _n_done(out)
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None and _n_done(out) == n0:
            time.sleep(0.02)
        if on_write:
            while time.monotonic() < deadline and proc.poll() is None and not _writing(out):
                time.sleep(0.0005)
        else:
            time.sleep(float(rng.uniform(0.0, 3.0)))
        if proc.poll() is not None:  # it finished before the kill: the remaining kills cannot happen
            break
        during_writes += _writing(out)
        os.killpg(proc.pid, signal.SIGKILL)  # the CLI and both workers
        proc.wait()
        kills += 1
        progress.append(_n_done(out))
    runs = 0
    while True:
        runs += 1
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
        if res.returncode == 0:
            break
        assert runs < 3, res.stdout[-2000:] + res.stderr[-2000:]
    print(f"{kills} SIGKILLs ({during_writes} while a file was being written), samples done after each: "
          f"{progress}; {runs} final run(s)")
    assert kills >= KILLS, f"the run finished after {kills} kills: make the shards slower or the kills earlier"
    assert progress[-1] < N
    rep = verify_dataset(out)
    assert rep.ok, rep.problems[:5]
    n = _assert_identical(out, reference)
    print(f"{n} files byte-identical to the uninterrupted one-worker run")


def _busy_ray_workers() -> list[int]:
    """Ray worker processes running a render task (Ray titles a worker ``ray::<function>`` while it
    runs one, ``ray::IDLE`` otherwise; the progress queue is an actor of its own)."""
    import psutil

    pids = []
    for p in psutil.process_iter(["cmdline", "name"]):
        title = " ".join(p.info["cmdline"] or []) or (p.info["name"] or "")
        if title.startswith("ray::_ray_task"):
            pids.append(p.pid)
    return pids


def test_a_ray_worker_killed_mid_task_is_retried_and_the_bytes_are_the_same(planned, reference, tmp_path):
    pytest.importorskip("ray")
    from obman_gen.launch import launch

    out = tmp_path / "ray"
    cfg = shard_cfg(planned, out, n=N, extra=(f"render.shard_size={SHARD}",))
    result: dict = {}

    def run():
        try:
            result["summary"] = launch(cfg, "render", "ray", jobs=2, retries=2, progress=False)
        except BaseException as exc:  # noqa: BLE001 - reported below
            result["error"] = exc

    t = threading.Thread(target=run)
    t.start()
    meta = out / "train" / "meta"
    killed = None
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and t.is_alive() and killed is None:
        done = len(list(meta.glob("*.pkl"))) if meta.is_dir() else 0
        if 0 < done % SHARD < SHARD - 2 and done < N // 2:  # inside a shard: its task is mid-way
            workers = _busy_ray_workers()
            if workers:
                killed = workers[0]
                os.kill(killed, signal.SIGKILL)
        time.sleep(0.05)
    t.join(timeout=900)
    assert "error" not in result, result.get("error")
    s = result["summary"]
    assert killed is not None, "no Ray worker was seen mid-task"
    assert s.units_done + s.units_resumed == N and not s.failed_tasks and s.retries >= 1, s
    print(f"killed Ray worker {killed} mid-task; {s}")
    rep = verify_dataset(out)
    assert rep.ok, rep.problems[:5]
    print(f"{_assert_identical(out, reference)} files byte-identical to the uninterrupted one-worker run")
