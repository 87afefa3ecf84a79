"""Render one shard of the plan: resumable, deterministic, recycled worker processes.

A sample index always gets the same content: its attempts draw from
``derive_rng(seed, "render/<split>", index, attempt)`` and the first attempt that
passes the visibility filter is written. Finished samples (meta present) are never
redone; a worker process renders at most ``render.recycle_every`` samples before a
fresh one replaces it (Blender leaks across thousands of scenes). When every sample
exists, the shard writes its completion record ``<out>/shards/shard_NNNN.json``.
"""
from __future__ import annotations

import hashlib
import json
import logging
import multiprocessing as mp
import time
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from obman_gen.atomic import write_json
from obman_gen.config import Config
from obman_gen.dataset.layout import sample_paths
from render.plan import Shard, load_or_create_plan, plan_hash, shards_of

log = logging.getLogger(__name__)


class ShardError(RuntimeError):
    pass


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

    def __str__(self) -> str:
        per = self.seconds / max(self.rendered, 1)
        share = self.seconds / self.render_seconds if self.render_seconds else float("nan")
        return (f"shard {self.shard} ({self.split}): {self.samples} samples ({self.rendered} rendered, "
                f"{self.resumed} already done, {len(self.failed)} failed), {self.rejected_attempts} rejected attempts; "
                f"{per:.2f} s/sample, pipeline/render time {share:.2f}")


def _done(out: Path, split: str, i: int) -> bool:
    return sample_paths(out, split, i)["meta"].is_file()


def record_path(out: Path, shard: int) -> Path:
    return out / "shards" / f"shard_{shard:04d}.json"


def _worker(cfg_dict: dict, shard: dict, indices: list[int], queue) -> None:
    """Child process: render ``indices`` of one shard, reporting each sample to the parent."""
    import sys

    # A parent that imported bpy passes bpy's script folders on sys.path; they shadow the real module.
    sys.path[:] = [p for p in sys.path if "bpy" not in Path(p).parts]
    try:
        from render.sample import SampleRenderer

        cfg = Config()
        from obman_gen.config import _apply

        _apply(cfg, cfg_dict, "worker")
        renderer = SampleRenderer(cfg, shard["split"])
        for i in indices:
            try:
                info = renderer.render_index(i)
                queue.put(("ok", i, info))
            except Exception as exc:  # one bad sample is reported, the worker goes on
                queue.put(("fail", i, f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=4)}"))
        renderer.close()
    except Exception as exc:
        queue.put(("fatal", -1, f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=6)}"))
    queue.put(("exit", -1, None))


def render_shard(cfg: Config, shard_id: int, progress: bool = True, in_process: bool = False,
                 on_sample: Callable[[int, bool], None] | None = None, renderer=None) -> ShardSummary:
    """Render every missing sample of shard ``shard_id``; write the completion record when complete.

    ``on_sample(index, ok)`` is called after each sample (a cluster-wide progress bar listens there).
    ``renderer``: a :class:`render.sample.SampleRenderer` of this config and the shard's split to
    render with in this process (kept open: a worker reuses it across shards).
    """
    from tqdm import tqdm

    plan = load_or_create_plan(cfg)
    shards = shards_of(plan)
    if not 0 <= shard_id < len(shards):
        raise ShardError(f"shard {shard_id} does not exist: the plan has shards 0..{len(shards) - 1} "
                         f"(render.n_train/n_val/n_test and render.shard_size set them)")
    shard = shards[shard_id]
    out = Path(cfg.paths.out_dir)
    _prepare_dataset_dir(cfg, out, plan)
    todo = [i for i in shard.indices() if not _done(out, shard.split, i)]
    resumed = shard.stop - shard.start - len(todo)
    t0 = time.perf_counter()
    infos: dict[int, dict] = {}
    failed: dict[int, str] = {}
    bar = tqdm(total=len(todo), desc=f"shard {shard_id} ({shard.split})", unit="sample", disable=not progress or None)
    if in_process or renderer is not None:
        from render.sample import SampleRenderer

        own = renderer is None
        renderer = SampleRenderer(cfg, shard.split) if own else renderer
        for i in todo:
            try:
                infos[i] = renderer.render_index(i)
            except Exception as exc:
                failed[i] = f"{type(exc).__name__}: {exc}"
            bar.update(1)
            if on_sample:
                on_sample(i, i in infos)
        if own:
            renderer.close()
    else:
        chunk = cfg.render.recycle_every or len(todo) or 1
        ctx = mp.get_context("spawn")
        remaining = list(todo)
        retried = False
        while remaining:
            batch, remaining = remaining[:chunk], remaining[chunk:]
            queue = ctx.Queue()
            proc = ctx.Process(target=_worker, args=(cfg.to_dict(), shard.__dict__, batch, queue), daemon=True)
            proc.start()
            seen: set[int] = set()
            while True:
                try:  # poll, so a worker that dies without a word (killed, segfault) is noticed quickly
                    kind, i, payload = queue.get(timeout=5)
                except Exception:
                    if not proc.is_alive() and queue.empty():
                        break
                    continue
                if kind == "exit":
                    break
                if kind == "fatal":
                    proc.join()
                    raise ShardError(f"shard {shard_id}: the render worker could not start: {payload}")
                seen.add(i)
                if kind == "ok":
                    infos[i] = payload
                else:
                    failed[i] = payload
                bar.update(1)
                if on_sample:
                    on_sample(i, kind == "ok")
            proc.join()
            lost = [i for i in batch if i not in seen]
            if lost:  # the worker died mid-batch: its unfinished samples go round again, once
                if not retried:
                    retried = True
                    remaining = lost + remaining
                else:
                    for i in lost:
                        failed[i] = f"worker exited with code {proc.exitcode}"
    bar.close()
    seconds = time.perf_counter() - t0
    render_s = sum(v.get("render_seconds", 0.0) for v in infos.values())
    summary = ShardSummary(shard=shard_id, split=shard.split, samples=shard.stop - shard.start, rendered=len(infos),
                           resumed=resumed, rejected_attempts=sum(len(v.get("rejected", [])) for v in infos.values()),
                           failed=sorted(failed), seconds=seconds, render_seconds=render_s)
    if failed:
        write_json(out / "shards" / f"shard_{shard_id:04d}.failed.json", {str(k): v for k, v in sorted(failed.items())})
        first = min(failed)
        log.warning(f"shard {shard_id}: {len(failed)} samples failed; first, sample {first}: "
                    f"{failed[first].splitlines()[0]} (all in shards/shard_{shard_id:04d}.failed.json)")
    if all(_done(out, shard.split, i) for i in shard.indices()):
        write_completion_record(out, shard, plan, summary)
    log.info("%s", summary)
    return summary


def write_completion_record(out: Path, shard: Shard, plan: dict, summary: ShardSummary) -> Path:
    from obman_gen.dataset.writer import read_meta

    checksums, reasons = {}, Counter()
    attempts = 0
    for i in shard.indices():
        p = sample_paths(out, shard.split, i)["meta"]
        checksums[str(i)] = hashlib.sha256(p.read_bytes()).hexdigest()
        meta = read_meta(p)
        for r in meta.get("rejected_attempts", []):
            reasons[r["reason"]] += 1
        attempts += 1 + len(meta.get("rejected_attempts", []))
    rec = {
        "shard": shard.shard, "split": shard.split, "start": shard.start, "stop": shard.stop,
        "n_samples": shard.stop - shard.start, "n_attempts": attempts, "rejections": dict(reasons),
        "plan_hash": plan_hash(plan), "base_seed": plan["base_seed"],
        "last_run": {"rendered": summary.rendered, "seconds": round(summary.seconds, 2),
                     "render_seconds": round(summary.render_seconds, 2)},
        "meta_sha256": checksums,
    }
    path = record_path(out, shard.shard)
    write_json(path, rec)
    return path


def _prepare_dataset_dir(cfg: Config, out: Path, plan: dict) -> None:
    """Dataset-level files every shard agrees on: hand model, card, resolved config (idempotent)."""
    from obman_gen import __version__
    from obman_gen.cli import export_hand
    from obman_gen.config import write_resolved_config

    out.mkdir(parents=True, exist_ok=True)
    if not (out / "hand_model").is_dir():
        export_hand(cfg, out / "hand_model")
    card = out / "dataset_card.json"
    if card.is_file():
        from render.plan import check_dataset_plan

        check_dataset_plan(json.loads(card.read_text()), plan, card)
    else:
        import platform
        from importlib.metadata import version

        # bpy's version from its metadata: importing bpy here would put its script folders on
        # sys.path, which spawned workers inherit (and then cannot import bpy).
        write_json(card, {
            "format": "ObMan layout (obman-gen)", "obman_gen_version": __version__, "bpy": version("bpy"),
            "python": platform.python_version(), "base_seed": cfg.seed, "plan": {k: plan[k] for k in ("counts", "shard_size")},
            "plan_hash": plan_hash(plan), "hand": cfg.hand.side,
            "camera": {"width": cfg.render.width, "height": cfg.render.height, "focal_px": 480.0 * cfg.render.width / 256},
            "documentation": "docs/dataset_format.md in the obman-gen repository",
        })
        write_resolved_config(cfg, out)
