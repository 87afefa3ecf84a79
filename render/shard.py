"""Render one shard of the plan: resumable, deterministic, recycled worker processes.

A sample index always gets the same content: its attempts draw from
``derive_rng(seed, "render/<split>", index, attempt)`` and the first attempt that
passes the visibility filter is written. Finished samples (meta present) are never
redone; a worker process renders at most ``render.recycle_every`` samples before a
fresh one replaces it (Blender leaks across thousands of scenes). When every sample
exists, the shard writes its completion record ``<out>/shards/shard_NNNN.json``.

One process renders a shard at a time (``shards/shard_NNNN.lock``, released by the kernel when
its holder dies): a second run of the same shard (a scheduler's requeue) exits with a message.
Workers die with the runner, so a killed runner's rerun never races its orphan.
"""
from __future__ import annotations

import contextlib
import logging
import sys
import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from obman_gen.atomic import write_json
from obman_gen.config import Config, apply_overrides
from obman_gen.dataset.card import load_or_create_plan, prepare_dataset
from obman_gen.errors import UserError
from obman_gen.dataset.layout import sample_paths
from obman_gen.executor import Event, Executor, SetupFailed, Task, WorkerDied
from obman_gen.executor import report as report_progress
from obman_gen.locks import LockBusy, file_lock
from obman_gen.dataset.plan import Shard, plan_hash, shards_of

log = logging.getLogger(__name__)


class ShardError(UserError, RuntimeError):
    pass


class ShardBusy(ShardError):
    """Another live process is rendering this shard."""


@dataclass
class ShardSummary:
    shard: int
    split: str
    samples: int
    rendered: int
    resumed: int
    rejected_attempts: int
    failed: list[int]
    seconds: float
    render_seconds: float
    #: Rejected attempts by where they were decided: "sampler" (body at the camera), "raster" (the
    #: pre-pass, no Cycles render), "cycles" (after one or two Cycles renders).
    rejected_by: dict[str, int] = field(default_factory=dict)
    #: Seconds spent in the rasterised pre-pass (inside ``seconds``, outside ``render_seconds``).
    prepass_seconds: float = 0.0
    #: CPU seconds of the renderer's process (all threads) inside its samples (worker starts excluded).
    cpu_seconds: float = 0.0
    #: Wall seconds inside the samples (steady state: worker starts and the shard's set-up excluded).
    sample_seconds: float = 0.0
    #: The samples after each renderer's first (its caches filled: textures, meshes, Cycles' kernels),
    #: what a long run spends per sample: how many, and their wall, render-call and CPU seconds.
    warm_samples: int = 0
    warm_sample_seconds: float = 0.0
    warm_render_seconds: float = 0.0
    warm_cpu_seconds: float = 0.0
    #: (wall, CPU) seconds of each spawned worker's start, to its renderer being ready (none in process).
    worker_starts: list[tuple[float, float]] = field(default_factory=list)
    #: Records this run could not write (a full disk, say): the shard is not known complete.
    record_errors: list[str] = field(default_factory=list)

    def __str__(self) -> str:
        per = self.seconds / max(self.rendered, 1)
        share = self.seconds / self.render_seconds if self.render_seconds else float("nan")
        text = (f"shard {self.shard} ({self.split}): {self.samples} samples ({self.rendered} rendered, "
                f"{self.resumed} already done, {len(self.failed)} failed), {self.rejected_attempts} rejected attempts "
                f"({', '.join(f'{v} by {k}' for k, v in sorted(self.rejected_by.items())) or 'none'}); "
                f"{per:.2f} s/sample, pipeline/render time {share:.2f}")
        return "; ".join([text, *self.record_errors])


def sample_done(out: str | Path, split: str, i: int) -> bool:
    """Whether sample ``i`` of ``split`` is finished (its meta file marks it): a resumed run skips it."""
    return sample_paths(Path(out), split, i)["meta"].is_file()


def record_path(out: Path, shard: int) -> Path:
    return out / "shards" / f"shard_{shard:04d}.json"


def lock_path(out: Path, shard: int) -> Path:
    return out / "shards" / f"shard_{shard:04d}.lock"


def _worker_renderer(cfg_dict: dict, split: str):
    """A render worker's setup: its :class:`render.sample.SampleRenderer` (closed when it retires)."""
    # A parent that imported bpy passes bpy's script folders on sys.path; they shadow the real module.
    sys.path[:] = [p for p in sys.path if "bpy" not in Path(p).parts]
    from render.sample import SampleRenderer

    cfg = Config()
    apply_overrides(cfg, cfg_dict, "worker")
    return SampleRenderer(cfg, split)


def _render_batch(renderer, out: str, indices: list[int]) -> None:
    """A render worker's task: the samples of ``indices`` not yet on disk (a retry after a dead
    worker skips what it wrote), each reported to the driver as ``(index, info, error)``."""
    def sent(i: int, info: dict | None, exc: BaseException | None) -> None:
        if exc is None:
            report_progress((i, info, None))
        else:  # one bad sample is reported, the worker goes on
            tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__, limit=4))
            report_progress((i, None, f"{type(exc).__name__}: {exc}\n{tb}"))

    render_in_order(renderer, [i for i in indices if not sample_done(out, renderer.split, i)], sent)


def render_in_order(renderer, indices: list[int],
                    report: Callable[[int, dict | None, BaseException | None], None]) -> None:
    """Render ``indices`` in order with ``renderer`` (a :class:`render.sample.SampleRenderer`), each
    sample's files written while the next one renders; ``report(index, info, None)`` once a sample
    is on disk, ``report(index, None, exc)`` when it failed.

    ``info`` is ``render_index``'s plus the CPU seconds of this process (every thread, Cycles'
    included) and the wall seconds from this sample's start to the next one's (the wait for the
    previous sample's files included), so their sums are the loop's; ``first_in_run`` marks the
    first sample written in this call, the one that fills the renderer's caches."""
    pending = None  # (PendingSample, CPU and wall clock at its start)
    cold = True

    def settle(upto: tuple[float, float]) -> None:
        nonlocal cold
        p, (c0, t0) = pending
        try:
            info = p.result()
        except Exception as exc:
            report(p.index, None, exc)
            return
        info["cpu_seconds"], info["sample_seconds"] = upto[0] - c0, upto[1] - t0
        info["first_in_run"], cold = cold, False
        report(p.index, info, None)

    for k, i in enumerate(indices):
        start = (time.process_time(), time.perf_counter())
        try:
            begun = renderer.begin_index(i, prefetch=indices[k + 1] if k + 1 < len(indices) else None)
        except Exception as exc:
            begun = None
            report(i, None, exc)
        if pending is not None:
            settle(start)
        pending = (begun, start) if begun is not None else None
    if pending is not None:
        settle((time.process_time(), time.perf_counter()))


def render_shard(cfg: Config, shard_id: int, progress: bool = True, in_process: bool = False,
                 on_sample: Callable[[int, bool], None] | None = None, renderer=None) -> ShardSummary:
    """Render every missing sample of shard ``shard_id``; write the completion record when complete.

    ``on_sample(index, ok)`` is called after each sample (a cluster-wide progress bar listens there).
    ``renderer``: a :class:`render.sample.SampleRenderer` of this config and the shard's split to
    render with in this process (kept open: a worker reuses it across shards).
    """
    plan = load_or_create_plan(cfg)
    shards = shards_of(plan)
    if not 0 <= shard_id < len(shards):
        raise ShardError(f"shard {shard_id} does not exist: the plan has shards 0..{len(shards) - 1} "
                         f"(render.n_train/n_val/n_test and render.shard_size set them)")
    shard = shards[shard_id]
    out = Path(cfg.paths.out_dir)
    with contextlib.ExitStack() as held:
        try:
            held.enter_context(file_lock(lock_path(out, shard_id), blocking=False))
        except LockBusy as exc:
            raise ShardBusy(f"shard {shard_id} is already being rendered ({exc.holder or 'by another process'}; "
                            f"lock {exc.path}); this run renders nothing. Wait for that run to end (a killed "
                            f"one releases the lock at once), then run again to finish what it left") from None
        return _render_locked(cfg, plan, shard, out, progress, in_process, on_sample, renderer)


def _render_locked(cfg: Config, plan: dict, shard: Shard, out: Path, progress: bool, in_process: bool,
                   on_sample: Callable[[int, bool], None] | None, renderer) -> ShardSummary:
    from tqdm import tqdm

    shard_id = shard.shard
    try:
        settings = prepare_dataset_dir(cfg, out, plan)
    except OSError as exc:  # a full disk at the start, say: nothing is rendered; a rerun completes them
        raise ShardError(f"{out}: the dataset-level files (hand model, card, resolved config) could not be "
                         f"written ({exc}); free space and run again") from exc
    todo = [i for i in shard.indices() if not sample_done(out, shard.split, i)]
    resumed = shard.stop - shard.start - len(todo)
    t0 = time.perf_counter()
    infos: dict[int, dict] = {}
    failed: dict[int, str] = {}
    starts: list[tuple[float, float]] = []  # (wall, CPU) seconds of each worker's start
    unreported: list[int] = []  # rendered by this run, their timings lost with their worker
    bar = tqdm(total=len(todo), desc=f"shard {shard_id} ({shard.split})", unit="sample", disable=not progress or None)
    if in_process or renderer is not None:
        from render.sample import SampleRenderer

        own = renderer is None
        renderer = SampleRenderer(cfg, shard.split) if own else renderer
        def report(i: int, info: dict | None, exc: BaseException | None) -> None:
            if exc is None:
                infos[i] = info
            else:
                failed[i] = f"{type(exc).__name__}: {exc}"
            bar.update(1)
            if on_sample:
                on_sample(i, i in infos)

        render_in_order(renderer, todo, report)
        if own:
            renderer.close()
    else:
        # One worker at a time, a fresh one every render.recycle_every samples (Blender leaks across
        # scenes); a worker that dies costs its batch one more attempt, which resumes.
        chunk = cfg.render.recycle_every or len(todo) or 1
        batches = {k: todo[k:k + chunk] for k in range(0, len(todo), chunk)}
        ex = Executor(_render_batch, setup=_worker_renderer, setup_args=(cfg.to_dict(), shard.split), jobs=1,
                      recycle_after=1, retries=1, permanent=(Exception,))

        def on_event(ev: Event) -> None:
            if ev.kind == "ready":  # the worker's start: spawn, imports, SampleRenderer
                starts.append((ev.payload["wall_s"], ev.payload["cpu_s"]))
            elif ev.kind == "progress":
                i, info, error = ev.payload
                if info is not None:
                    infos[i] = info
                    failed.pop(i, None)
                else:
                    failed[i] = error
                if i not in seen:  # a retry's report of a sample already counted
                    seen.add(i)
                    bar.update(1)
                    if on_sample:
                        on_sample(i, info is not None)

        seen: set[int] = set()
        results = ex.run([Task(k, (str(out), batch)) for k, batch in batches.items()], on_event)
        for k, res in results.items():
            if isinstance(res.exception, SetupFailed):
                cause = res.exception.__cause__
                raise ShardError(f"shard {shard_id}: the render worker could not start: "
                                 f"{type(cause).__name__}: {cause}\n{res.traceback}")
            for i in batches[k]:
                if i in infos or i in failed:
                    continue
                if sample_done(out, shard.split, i):  # written by a worker killed before it could say so
                    unreported.append(i)
                    bar.update(1)
                    if on_sample:
                        on_sample(i, True)
                else:  # lost with its batch's last attempt
                    failed[i] = (f"worker exited with code {res.exception.exitcode}"
                                 if isinstance(res.exception, WorkerDied) else res.error or "never reported")
    bar.close()
    seconds = time.perf_counter() - t0
    render_s = sum(v.get("render_seconds", 0.0) for v in infos.values())
    warm = [v for v in infos.values() if not v.get("first_in_run")]
    summary = ShardSummary(shard=shard_id, split=shard.split, samples=shard.stop - shard.start,
                           rendered=len(infos) + len(unreported),
                           resumed=resumed, rejected_attempts=sum(len(v.get("rejected", [])) for v in infos.values()),
                           failed=sorted(failed), seconds=seconds, render_seconds=render_s,
                           rejected_by=dict(Counter(x.get("by", "cycles") for v in infos.values()
                                                    for x in v.get("rejected", []))),
                           prepass_seconds=sum(v.get("prepass_seconds", 0.0) for v in infos.values()),
                           cpu_seconds=sum(v.get("cpu_seconds", 0.0) for v in infos.values()),
                           sample_seconds=sum(v.get("sample_seconds", 0.0) for v in infos.values()),
                           warm_samples=len(warm),
                           warm_sample_seconds=sum(v.get("sample_seconds", 0.0) for v in warm),
                           warm_render_seconds=sum(v.get("render_seconds", 0.0) for v in warm),
                           warm_cpu_seconds=sum(v.get("cpu_seconds", 0.0) for v in warm),
                           worker_starts=starts)
    failed_path = out / "shards" / f"shard_{shard_id:04d}.failed.json"
    if failed:
        first = min(failed)
        try:
            write_json(failed_path, {str(k): v for k, v in sorted(failed.items())})
            where = f"all in {failed_path.relative_to(out)}"
        except OSError as exc:  # a full disk fails the samples and then their record too
            where = f"the failure record {failed_path.relative_to(out)} could not be written: {exc}"
            summary.record_errors.append(f"failure record not written ({exc})")
        log.warning(f"shard {shard_id}: {len(failed)} samples failed; first, sample {first}: "
                    f"{failed[first].splitlines()[0]} ({where})")
    elif failed_path.is_file():
        failed_path.unlink()  # an earlier run's failures are resolved
    if all(sample_done(out, shard.split, i) for i in shard.indices()):
        try:
            write_completion_record(out, shard, plan, summary, settings)
        except OSError as exc:
            summary.record_errors.append(f"completion record {record_path(out, shard_id).relative_to(out)} not "
                                         f"written ({exc}); run the shard again to write it")
    for msg in summary.record_errors:
        log.error("shard %d: %s", shard_id, msg)
    log.info("%s", summary)
    return summary


def write_completion_record(out: Path, shard: Shard, plan: dict, summary: ShardSummary,
                            settings: dict | None = None) -> Path:
    """Counts and checksums of every file of the shard's samples, and the settings they were
    rendered with (``verify`` checks both against the files and the dataset card)."""
    from obman_gen.checksums import seal, sha256_file
    from obman_gen.dataset.writer import read_meta

    checksums, file_sums, reasons, by = {}, {}, Counter(), Counter()
    attempts = 0
    for i in shard.indices():
        paths = sample_paths(out, shard.split, i)
        p = paths["meta"]
        checksums[str(i)] = sha256_file(p)
        file_sums[str(i)] = {k: sha256_file(v) for k, v in paths.items() if k != "meta" and v.is_file()}
        meta = read_meta(p)
        for r in meta.get("rejected_attempts", []):
            reasons[r["reason"]] += 1
            by[r.get("by", "unrecorded")] += 1  # datasets from before the pre-pass did not say
        attempts += 1 + len(meta.get("rejected_attempts", []))
    rec = {
        "shard": shard.shard, "split": shard.split, "start": shard.start, "stop": shard.stop,
        "n_samples": shard.stop - shard.start, "n_attempts": attempts, "rejections": dict(reasons),
        "rejections_by": dict(by),
        "plan_hash": plan_hash(plan), "base_seed": plan["base_seed"],
        "last_run": {"rendered": summary.rendered, "seconds": round(summary.seconds, 2),
                     "render_seconds": round(summary.render_seconds, 2),
                     "prepass_seconds": round(summary.prepass_seconds, 2)},
        "settings": settings,
        "meta_sha256": checksums,
        "file_sha256": file_sums,
    }
    path = record_path(out, shard.shard)
    write_json(path, seal(rec))
    return path


def prepare_dataset_dir(cfg: Config, out: Path, plan: dict) -> dict:
    """Dataset-level files every shard agrees on: hand model, card, resolved config (see
    :mod:`obman_gen.dataset.card`); a shard whose settings disagree with the dataset stops here.
    Returns this run's dataset settings."""
    return prepare_dataset(cfg, out, plan)
