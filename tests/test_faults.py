"""Faults around real renders (tiny Blender renders): a full disk at the start and mid-render,
``kill -9`` of the ``render`` command, two renders of one shard at once."""
from __future__ import annotations

import contextlib
import errno
import json
import os
import pathlib
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from procs import alive

from obman_gen.config import load_config
from obman_gen.dataset.verify import verify_dataset
from obman_gen.dataset.plan import plan_from_config

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


@pytest.fixture(scope="module")
def planned(planned_objects):
    """The session's manifest with two train objects and their planned grasps (conftest)."""
    return planned_objects


def _sets(root: Path, out: Path, n: int, extra: tuple[str, ...] = ()) -> list[str]:
    return [f"paths.manifests_dir={json.dumps(str(root / 'manifests'))}", f"paths.out_dir={json.dumps(str(out))}",
            f"render.n_train={n}", "render.n_val=0", "render.n_test=0", f"render.shard_size={n}",
            "render.width=48", "render.height=48", "render.cycles_samples=1", "render.denoise=false",
            "render.min_hand_pixels=12", "render.min_obj_pixels=12", "render.body=false", *extra]


def _cfg(root: Path, out: Path, n: int, extra: tuple[str, ...] = ()):
    return load_config(None, _sets(root, out, n, extra))


def _cli(root: Path, out: Path, n: int, extra: tuple[str, ...] = ()) -> list[str]:
    return [sys.executable, "-m", "obman_gen.cli", *(f"--set={s}" for s in _sets(root, out, n, extra)),
            "render", "--shard", "0"]


# ------------------------------------------------------------------------------------ full disk
class _TmpfsDisk:
    """A real small filesystem (tmpfs, needs root): ``set_free(n)`` resizes it to what it holds plus n bytes."""

    def __init__(self, path: Path):
        self.path = path

    def _used(self) -> int:
        st = os.statvfs(self.path)
        return (st.f_blocks - st.f_bfree) * st.f_frsize

    def set_free(self, nbytes: int) -> None:
        size = self._used() + nbytes
        subprocess.run(["mount", "-o", f"remount,size={max(size, 4096)}", str(self.path)], check=True)


class _QuotaDisk:
    """Where no tmpfs can be mounted: file writes under ``path`` raise ENOSPC past a byte budget."""

    def __init__(self, path: Path, monkeypatch):
        self.path, self.left = path, 1 << 40
        real = pathlib.Path.write_bytes
        disk = self

        def write_bytes(p, data):
            if Path(os.path.abspath(p)).is_relative_to(disk.path):
                if len(data) > disk.left:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(p))
                disk.left -= len(data)
            return real(p, data)

        monkeypatch.setattr(pathlib.Path, "write_bytes", write_bytes)

    def set_free(self, nbytes: int) -> None:
        self.left = nbytes


@pytest.fixture
def small_disk(tmp_path, monkeypatch):
    mnt = tmp_path / "disk"
    mnt.mkdir()
    try:
        mounted = not subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64m", "tmpfs", str(mnt)],
                                     capture_output=True).returncode
    except OSError:  # no mount(8)
        mounted = False
    if not mounted:
        yield _QuotaDisk(mnt, monkeypatch)
        return
    try:
        yield _TmpfsDisk(mnt)
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_disk_full_at_the_start_then_a_rerun_completes_the_dataset_files(planned, small_disk):
    from render.shard import render_shard

    out = small_disk.path / "ds"
    cfg = _cfg(planned, out, n=1)
    from obman_gen.assets import embedded_hand_bytes

    shipped = {side: embedded_hand_bytes(side) for side in ("right", "left")}
    # Room for the first hand file only: the export stops half way.
    small_disk.set_free(len(shipped["right"]) + 256 * 1024)
    with pytest.raises((OSError, RuntimeError), match="No space left"):
        render_shard(cfg, 0, progress=False, in_process=True)
    small_disk.set_free(64 << 20)
    s = render_shard(cfg, 0, progress=False, in_process=True)
    assert s.rendered == 1 and not s.failed
    for side, content in shipped.items():  # the rerun skipped the export: the left file was never written
        exported = out / "hand_model" / f"EMBEDDED_{side.upper()}.pkl"
        assert exported.is_file() and exported.read_bytes() == content, side
    rep = verify_dataset(out)
    assert rep.ok, rep.problems


def test_disk_full_mid_render_is_reported_in_the_summary(planned, small_disk, caplog):
    from render.shard import prepare_dataset_dir, render_shard

    out = small_disk.path / "ds"
    cfg = _cfg(planned, out, n=2)
    prepare_dataset_dir(cfg, out, plan_from_config(cfg))
    small_disk.set_free(0)
    s = render_shard(cfg, 0, progress=False, in_process=True)  # raised: the failure record could not be written
    text = caplog.text + str(s)
    assert s.failed == [0, 1]
    assert "2 samples failed" in text and "No space left" in text
    assert "failure record" in text and "could not be written" in text


def test_a_sample_written_in_the_background_fails_alone_and_the_next_is_written(planned, tmp_path, monkeypatch):
    """Each sample's files are written on a background thread while the next one renders: a write
    that fails is its own sample's failure (not the next one's), and the next sample is written."""
    import threading

    import render.write as write_mod
    from render.shard import render_shard

    out = tmp_path / "ds"
    real, threads = write_mod.write_sample, []

    def write_sample(root, split, index, files, meta):
        threads.append(threading.current_thread() is threading.main_thread())
        if index == 0:
            raise OSError(errno.EIO, "injected write error", str(root))
        return real(root, split, index, files, meta)

    monkeypatch.setattr(write_mod, "write_sample", write_sample)
    s = render_shard(_cfg(planned, out, n=3), 0, progress=False, in_process=True)
    assert s.failed == [0] and s.rendered == 2, s
    assert threads == [False, False, False]  # never on the rendering (main) thread
    assert not _done(out, 0) and _done(out, 1) and _done(out, 2)
    monkeypatch.setattr(write_mod, "write_sample", real)
    rerun = render_shard(_cfg(planned, out, n=3), 0, progress=False, in_process=True)  # renders the failed one
    assert rerun.rendered == 1 and rerun.resumed == 2 and not rerun.failed
    assert verify_dataset(out).ok


def _done(out: Path, i: int) -> bool:
    from obman_gen.dataset.layout import sample_paths

    return sample_paths(out, "train", i)["meta"].is_file()


# ------------------------------------------------------------------------------------ processes


def _n_done(out: Path) -> int:
    d = out / "train" / "meta"
    return len(list(d.glob("*.pkl"))) if d.is_dir() else 0


def _wait_first_sample(out: Path, proc: subprocess.Popen, timeout: float = 240) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline and _n_done(out) < 1 and proc.poll() is None:
        time.sleep(0.2)
    assert _n_done(out) >= 1, "the render wrote no sample"


def test_kill_9_of_render_takes_its_worker_with_it(planned, tmp_path):
    from procs import worker_pids

    out = tmp_path / "ds"
    n = 40  # far more than rendered before the kill: an orphan would go on for a minute
    proc = subprocess.Popen(_cli(planned, out, n, ("render.recycle_every=100",)), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    workers: list[int] = []
    try:
        _wait_first_sample(out, proc)
        workers = worker_pids(b"multiprocessing", parent=proc.pid)
        assert workers, "no render worker found"
        os.kill(proc.pid, signal.SIGKILL)  # the parent alone, as a scheduler or the OOM killer does
        proc.wait()
        deadline = time.time() + 10
        while time.time() < deadline and any(alive(w) for w in workers):
            time.sleep(0.1)
        assert not any(alive(w) for w in workers), "the worker outlived its parent"
        done = _n_done(out)
        assert done < n
        time.sleep(2)
        assert _n_done(out) == done  # nothing more is written behind a rerun's back
    finally:
        for w in workers:
            if alive(w):
                os.kill(w, signal.SIGKILL)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)


def test_second_render_of_a_running_shard_exits_with_a_message(planned, tmp_path):
    out = tmp_path / "ds"
    n = 20
    cmd = _cli(planned, out, n)
    first = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.time() + 120  # the card is written just before rendering starts
        while time.time() < deadline and not (out / "dataset_card.json").is_file() and first.poll() is None:
            time.sleep(0.1)
        second = subprocess.run(cmd, capture_output=True, text=True, timeout=150)
        said = second.stdout + second.stderr
        assert second.returncode != 0, said  # rendered the whole shard alongside the first
        assert "shard 0 is already being rendered" in said and f"pid {first.pid}" in said
        assert first.poll() is None, "the first render ended: the test proves nothing"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(first.pid, signal.SIGKILL)
        first.wait()
    # The killed holder's lock is gone with it: a rerun finishes the shard.
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=400)
    assert res.returncode == 0, res.stdout + res.stderr
    rep = verify_dataset(out)
    assert rep.ok, rep.problems
    assert rep.samples == {"train": n}
