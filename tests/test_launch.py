"""`obman-gen launch` on a local process pool and on a local Ray instance: real grasp planning
and real Blender renders at tiny sizes, workers killed mid-shard, poisoned objects, resume."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from obman_gen.config import load_config
from obman_gen.dataset.verify import verify_dataset
from obman_gen.launch import LaunchError, launch
from obman_gen.objects.manifest import build_object_manifest
from procs import worker_pids
import tiny_pipeline

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

TINY_PLANNER = ("grasps.n_chains=8", "grasps.n_steps=60", "grasps.simulate=false")
TINY_RENDER = tiny_pipeline.TINY_RENDER + ("render.n_val=0", "render.n_test=0")


def _manifest(root: Path, per_category: int, categories=("can", "bottle")) -> Path:
    man = root / "manifests"
    build_object_manifest(out_dir=man, mesh_dir=root / "meshes", base_seed=0, per_category=per_category,
                          categories=categories, split_fractions=(1.0, 0.0, 0.0), verbose=False)
    return man


@pytest.fixture(scope="module")
def planned(planned_objects):
    """Two train objects with planned grasps, for the render launches (planned once per session)."""
    return planned_objects


def _sets(man: Path, out: Path, extra=()) -> list[str]:
    return [f"paths.manifests_dir={json.dumps(str(man))}", f"paths.out_dir={json.dumps(str(out))}", *extra]


def _poison(man: Path) -> str:
    """Overwrite the first object's mesh with garbage; returns its id."""
    from obman_gen.objects.library import ObjectLibrary

    lib = ObjectLibrary(man / "objects.jsonl")
    oid = lib.ids()[0]
    lib.mesh_path(oid).write_text("v 0 0 0\nthis is not an obj file\nf 1 2 99\n")
    return oid


@pytest.mark.parametrize("engine", ["local", "ray"])
def test_poisoned_object_fails_only_its_task(tmp_path, engine, hand_model):
    man = _manifest(tmp_path, 2, categories=("can",))
    poisoned = _poison(man)
    cfg = load_config(None, _sets(man, tmp_path / "ds", TINY_PLANNER))
    s = launch(cfg, "grasps", engine, jobs=2, retries=1, progress=False)
    ids = [json.loads(x)["id"] for x in (man / "objects.jsonl").read_text().splitlines()[1:]]
    assert s.tasks == len(ids) == 2 and s.units_done == 1 and s.failed_units == 1 and not s.failed_tasks
    fails = [json.loads(x) for x in (man / "grasps" / "failed.jsonl").read_text().splitlines()]
    assert [f["object_id"] for f in fails] == [poisoned]
    from obman_gen.objects.library import ObjectLibrary

    mesh_file = str(ObjectLibrary(man / "objects.jsonl").mesh_path(poisoned))
    assert mesh_file in fails[0]["error"] and mesh_file in fails[0]["reason"], fails  # names the file, as the local runner does
    good = [i for i in ids if i != poisoned]
    from grasp_planner.grasp_file import grasp_path, read_grasp_file

    doc = read_grasp_file(grasp_path(man / "grasps", good[0]))
    assert doc["object_id"] == good[0] and doc["grasps"]
    assert not grasp_path(man / "grasps", poisoned).exists()
    # Resume: only the poisoned object is tried again.
    s2 = launch(cfg, "grasps", engine, jobs=2, retries=0, progress=False)
    assert s2.tasks == 1 and s2.skipped == 1 and s2.units_done == 0


@pytest.mark.parametrize("engine", ["local", "ray"])
def test_workers_are_recycled_after_n_tasks(tmp_path, engine):
    """recycle=1: every task gets a fresh worker process (Blender leaks across scenes)."""
    man = _manifest(tmp_path, 2, categories=("can",))
    cfg = load_config(None, _sets(man, tmp_path / "ds", ("grasps.n_chains=2", "grasps.n_steps=5",
                                                         "grasps.simulate=false")))
    s = launch(cfg, "grasps", engine, jobs=1, recycle=1, progress=False)
    pids = [p for v in s.worker_pids.values() for p in v]
    assert s.tasks == 2 and len(pids) == 2 and len(set(pids)) == 2, s.worker_pids
    if engine == "local":  # without recycling, one worker does both
        for f in (man / "grasps").rglob("*.json"):
            f.unlink()
        s = launch(cfg, "grasps", engine, jobs=1, recycle=0, progress=False)
        assert len({p for v in s.worker_pids.values() for p in v}) == 1, s.worker_pids


def test_batch_puts_several_objects_in_one_task(tmp_path):
    """--batch 2: two objects, one task, both planned (and a second launch skips the batch)."""
    man = _manifest(tmp_path, 2, categories=("can",))
    cfg = load_config(None, _sets(man, tmp_path / "ds", ("grasps.n_chains=2", "grasps.n_steps=5",
                                                         "grasps.simulate=false")))
    s = launch(cfg, "grasps", "local", jobs=1, batch=2, progress=False)
    assert s.tasks == 1 and s.units_done == 2 and not s.failed_tasks, s
    from grasp_planner.grasp_file import grasp_path
    from obman_gen.objects.library import ObjectLibrary

    assert all(grasp_path(man / "grasps", i).is_file() for i in ObjectLibrary(man / "objects.jsonl").ids())
    again = launch(cfg, "grasps", "local", jobs=1, batch=2, progress=False)
    assert again.tasks == 0 and again.skipped == 2


def _launch_cmd(planned: Path, out: Path, engine: str, n_shards: int, shard_size: int) -> list[str]:
    sets = _sets(planned / "manifests", out, TINY_RENDER + (f"render.n_train={n_shards * shard_size}",
                                                            f"render.shard_size={shard_size}"))
    return [sys.executable, "-m", "obman_gen.cli", *(f"--set={s}" for s in sets), "launch", "render",
            "--engine", engine, "--jobs", "1", "--retries", "2"]


@pytest.mark.parametrize("engine", ["local", "ray"])
def test_worker_killed_mid_shard_is_retried_exact_counts(planned, tmp_path, engine):
    """SIGKILL the worker rendering a shard: the task is retried, resumes, and the dataset is exact."""
    out = tmp_path / "ds"
    n_shards, size = 2, 3
    proc = subprocess.Popen(_launch_cmd(planned, out, engine, n_shards, size), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    meta_dir = out / "train" / "meta"
    deadline = time.time() + 300
    while time.time() < deadline and not (meta_dir.is_dir() and any(meta_dir.glob("*.pkl"))):
        time.sleep(0.1)
    marker = b"ray::_ray_task" if engine == "ray" else b"multiprocessing.spawn"
    # Only this test's workers: descendants of the launch it started (Ray's through its raylet).
    victims = worker_pids(marker, parent=proc.pid, direct=engine != "ray")
    assert victims, "no worker process found to kill"
    done_at_kill = len(list(meta_dir.glob("*.pkl")))
    for pid in victims:
        os.kill(pid, signal.SIGKILL)
    try:
        log, _ = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert done_at_kill < n_shards * size, "every sample was done before the kill; the test proves nothing"
    assert proc.returncode == 0, log
    assert "retrying render/shard_" in log, log
    rep = verify_dataset(out)
    assert rep.ok, rep.problems
    assert rep.samples == {"train": n_shards * size}
    for k in range(n_shards):
        rec = json.loads((out / "shards" / f"shard_{k:04d}.json").read_text())
        assert rec["n_samples"] == size and len(rec["meta_sha256"]) == size
    # No sample was written twice: each index has exactly one file per kind.
    for kind in ("rgb", "segm", "depth", "meta"):
        names = [p.stem for p in (out / "train" / kind).iterdir() if not p.name.startswith(".")]
        assert sorted(names) == sorted(set(names)) and len(names) == n_shards * size, (kind, names)
    # Launching again finds everything done and writes nothing.
    mtimes = {p: p.stat().st_mtime_ns for p in meta_dir.iterdir()}
    res = subprocess.run(_launch_cmd(planned, out, engine, n_shards, size), capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    assert f"0 tasks, {n_shards} shards already done" in res.stdout
    assert mtimes == {p: p.stat().st_mtime_ns for p in meta_dir.iterdir()}


def test_render_without_grasps_fails_before_writing_anything(tmp_path):
    """Missing inputs are one clear error from the driver: no worker starts, no dataset folder appears."""
    from grasp_planner.grasp_file import GraspFileError

    man = _manifest(tmp_path, 1, categories=("can",))
    out = tmp_path / "ds"
    cfg = load_config(None, _sets(man, out, TINY_RENDER + ("render.n_train=2",)))
    with pytest.raises(GraspFileError, match="no usable grasps for split 'train'"):
        launch(cfg, "render", "local", jobs=1, progress=False)
    assert not out.exists() and not (man / "render_plan.json").exists()


def test_gpu_asked_for_but_absent_is_a_clear_error(planned, tmp_path):
    code = "import json; from render.blender_scene import available_gpus; print(json.dumps(available_gpus()))"
    found = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.splitlines()[-1])
    if found.get("CUDA"):
        pytest.skip("this machine has a CUDA device")
    cfg = load_config(None, _sets(planned / "manifests", tmp_path / "ds", TINY_RENDER + ("render.device=CUDA",
                                                                                          "render.n_train=2")))
    with pytest.raises(LaunchError, match="no CUDA device"):
        launch(cfg, "render", "local", jobs=1, progress=False)
    assert not (tmp_path / "ds" / "train").exists()  # nothing rendered


def test_a_dead_progress_queue_does_not_end_a_ray_launch():
    """The progress queue is an actor of its own; when its process dies, the driver goes on
    waiting for the tasks without progress events instead of raising RayActorError."""
    ray = pytest.importorskip("ray")
    from obman_gen.launch.ray_engine import RayEngine

    class DeadQueue:
        def qsize(self):
            raise ray.exceptions.RayActorError()

        def get_nowait_batch(self, n):
            raise AssertionError("nothing is read from a dead queue")

    RayEngine._drain(DeadQueue(), progress=None)
