"""Resume equals an uninterrupted run: a shard killed mid-render (SIGKILL of the real CLI and its
worker) and run again writes the same files as a run that was never interrupted, and so does a
run with another shard size, rendering its shards in reverse order, in this process instead of a
worker, one spread over two concurrent workers, and one rendered as Ray tasks. Annotations,
segmentation, depth (PNG and EXR) and object models are compared bit for bit; JPEGs within ``RGB_TOL`` grey levels (they are identical when Cycles is, which it is here on CPU)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("bpy")

from tiny_pipeline import shard_cfg as _cfg  # noqa: E402
from tiny_pipeline import TINY_RENDER  # noqa: E402

from obman_gen.dataset.layout import sample_paths  # noqa: E402
from obman_gen.dataset.verify import verify_dataset  # noqa: E402
from obman_gen.dataset.writer import read_meta  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

N = 4
RGB_TOL = 2  # grey levels, max over pixels


def _same(a, b, where: str) -> None:
    assert type(a) is type(b), where
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=True), where
    else:
        assert a == b or (a != a and b != b), where


def _assert_same_samples(a: Path, b: Path, n: int) -> float:
    """Every file of samples 0..n-1 equal (JPEGs within RGB_TOL); returns the largest JPEG difference."""
    worst = 0.0
    for i in range(n):
        pa, pb = sample_paths(a, "train", i), sample_paths(b, "train", i)
        ma, mb = read_meta(pa["meta"]), read_meta(pb["meta"])
        _same(ma, mb, f"sample {i} meta")
        for key in ("segm", "depth", "depth_exr"):
            assert pa[key].read_bytes() == pb[key].read_bytes(), (i, key)
        for key in ("rgb", "rgb_hand", "rgb_obj"):
            x, y = (cv2.imread(str(p)).astype(int) for p in (pa[key], pb[key]))
            worst = max(worst, float(np.abs(x - y).max()))
            assert np.abs(x - y).max() <= RGB_TOL, (i, key, np.abs(x - y).max())
        obj = Path(ma["obj_path"]).with_suffix(".pkl")
        assert (a / obj).read_bytes() == (b / obj).read_bytes(), (i, obj)
    return worst


@pytest.fixture(scope="module")
def reference(planned, tmp_path_factory) -> Path:
    """The reference: never interrupted, shards of 2 rendered last-first, in this process."""
    from render.shard import render_shard

    ref = tmp_path_factory.mktemp("resume") / "ref"
    cfg = _cfg(planned, ref, n=N, extra=("render.shard_size=2",))
    for shard in (1, 0):
        s = render_shard(cfg, shard, progress=False, in_process=True)
        assert s.rendered == 2 and not s.failed
    rep = verify_dataset(ref)
    assert rep.ok, rep.problems
    # Resampled samples (attempt > 0) are among those compared.
    assert any(read_meta(sample_paths(ref, "train", i)["meta"])["attempt"] > 0 for i in range(N))
    # Different indices are different samples (the comparisons below are not vacuous).
    assert not np.array_equal(read_meta(sample_paths(ref, "train", 0)["meta"])["coords_3d"],
                              read_meta(sample_paths(ref, "train", 1)["meta"])["coords_3d"])
    return ref


def test_killed_and_resumed_shard_equals_an_uninterrupted_run(planned, reference, tmp_path):
    out = tmp_path / "killed"
    sets = [f"paths.manifests_dir={json.dumps(str(planned / 'manifests'))}", f"paths.out_dir={json.dumps(str(out))}",
            f"render.n_train={N}", "render.n_val=0", "render.n_test=0", f"render.shard_size={N}", *TINY_RENDER,
            "render.recycle_every=2"]
    cmd = [sys.executable, "-m", "obman_gen.cli", *(f"--set={s}" for s in sets), "render", "--shard", "0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    meta_dir = out / "train" / "meta"
    deadline = time.time() + 300
    while time.time() < deadline and not (meta_dir.is_dir() and any(meta_dir.glob("*.pkl"))):
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its render worker: its own session
    proc.wait()
    done = len(list(meta_dir.glob("*.pkl")))
    assert 1 <= done < N, "the kill came too late or too early; the test proves nothing"
    assert not (out / "shards" / "shard_0000.json").exists()  # no completion record for a killed shard
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    assert f"{N - done} rendered" in res.stdout

    rep = verify_dataset(out)
    assert rep.ok, rep.problems
    assert rep.samples == {"train": N}
    assert json.loads((out / "shards" / "shard_0000.json").read_text())["n_samples"] == N
    ref = reference
    worst = _assert_same_samples(out, ref, N)
    # A third: shards of one sample over two concurrent workers (obman-gen launch, local pool).
    from obman_gen.launch import launch

    pool = tmp_path / "pool"
    s = launch(_cfg(planned, pool, n=N, extra=("render.shard_size=1",)), "render", "local", jobs=2, progress=False)
    assert s.tasks == N and not s.failed_tasks and len({p for v in s.worker_pids.values() for p in v}) == 2
    worst = max(worst, _assert_same_samples(pool, ref, N))
    print(f"largest JPEG difference: {worst} grey levels")


def test_ray_workers_render_the_same_samples(planned, reference, tmp_path):
    """The same samples rendered as Ray tasks (a local Ray instance, two workers, shards of 2, one
    Cycles thread each) as in this process: annotations bit-exact, JPEGs within RGB_TOL."""
    pytest.importorskip("ray")
    from obman_gen.launch import launch

    out = tmp_path / "ray"
    s = launch(_cfg(planned, out, n=N, extra=("render.shard_size=2",)), "render", "ray", jobs=2, retries=0,
               progress=False)
    assert s.tasks == 2 and not s.failed_tasks and s.units_done == N, s
    pids = {p for v in s.worker_pids.values() for p in v}
    assert pids and os.getpid() not in pids, s.worker_pids  # rendered in Ray worker processes, not here
    rep = verify_dataset(out)
    assert rep.ok, rep.problems
    print(f"largest JPEG difference (ray vs in-process): {_assert_same_samples(out, reference, N)} grey levels")
