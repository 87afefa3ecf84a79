"""Evaluation: the paper's metrics for a checkpoint beside a trivial baseline.

``evaluate(checkpoint, dataset_root, split)`` runs the model on a split and writes
``metrics.json`` and ``metrics.md`` (default folder: ``<run>/eval_<split>/`` beside the
``checkpoints/`` folder). Rows:

* ``model`` -- the checkpoint's predictions;
* ``baseline`` -- the training-set mean: mean root-relative joints and hand vertices, and as
  "mean object" a sphere (the template icosphere) of the mean object radius at the mean
  hand-relative object centroid (statistics stored in the checkpoint by :func:`.train.train`);
* the paper's ObMan numbers (lambda_R = 0.5) for context only -- different hand model,
  objects and renders.

Metric definitions: :mod:`.metrics` (hand error mm; object Chamfer mm^2 = the paper's
"object error", plus an unsquared mm variant; penetration mm; intersection cm^3;
simulation displacement mm).
"""
from __future__ import annotations

import json
import logging
import math
import os
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import torch
from torch.utils.data import DataLoader, Dataset

from obman_gen.reference.cli_args import add_eval_arguments  # defined apart: the CLI builds its parser without torch
from obman_gen.reference.losses import hand_relative_targets
from obman_gen.reference.metrics import (GRAVITY, METRICS, PAPER_OBMAN, MetricAccumulator, hand_error_mm,
                                         object_chamfer, physics_metrics)
from obman_gen.reference.train import collate, load_checkpoint_model, open_dataset, prepare_batch

log = logging.getLogger(__name__)

Predictor = Callable[[Mapping[str, Any], Mapping[str, torch.Tensor]], Mapping[str, Any]]


def model_predictor(model) -> Predictor:
    @torch.no_grad()
    def predict(batch, target):
        p = model(batch["image"])
        return {"joints": p["joints"], "verts": p["verts"], "obj_verts": p["obj_verts"], "obj_faces": p["obj_faces"],
                "hand_faces": p["hand_faces"]}
    return predict


def baseline_predictor(stats: Mapping[str, Any], template: torch.Tensor, obj_faces: torch.Tensor,
                       hand_faces: torch.Tensor) -> Predictor:
    """Mean training hand and a mean-radius sphere at the mean object position, for every image."""
    joints = torch.as_tensor(stats["joints"], dtype=torch.float32)
    verts = torch.as_tensor(stats["verts"], dtype=torch.float32)
    obj = template.float().cpu() * float(stats["obj_scale"]) + torch.as_tensor(stats["obj_trans"], dtype=torch.float32)

    def predict(batch, target):
        b = target["joints"].shape[0]
        dev = target["joints"].device
        return {"joints": joints.to(dev).expand(b, -1, -1), "verts": verts.to(dev).expand(b, -1, -1),
                "obj_verts": obj.to(dev).expand(b, -1, -1), "obj_faces": obj_faces, "hand_faces": hand_faces}
    return predict


def run_evaluation(predictors: Mapping[str, Predictor], loader: Iterable, side: str = "right",
                   image_size: int | None = None, device="cpu", physics: bool = True, simulate: bool = True,
                   max_samples: int | None = None, max_physics_samples: int | None = None,
                   gravity=GRAVITY, vhacd_cache_dir=None) -> dict[str, dict[str, dict[str, float]]]:
    """Metrics of each predictor over the loader: ``{name: {metric: {'mean','median','n','n_failed'}}}``.

    A predictor maps (prepared batch, hand-relative targets) to ``joints`` (B,21,3), ``verts``,
    ``obj_verts`` (B,M,3) in metres (hand-relative) and optionally ``hand_faces`` / ``obj_faces``
    (physics metrics are skipped without faces).
    """
    accs = {name: MetricAccumulator() for name in predictors}
    n_done = 0
    n_phys = 0
    for raw in loader:
        if max_samples is not None and n_done >= max_samples:
            break
        b = prepare_batch(raw, side, image_size, device)
        tgt = hand_relative_targets(b["joints3d"], b["verts3d"], b["obj_points"])
        bs = b["joints3d"].shape[0]
        keep = bs if max_samples is None else min(bs, max_samples - n_done)
        n_phys_batch = keep if max_physics_samples is None else max(0, min(keep, max_physics_samples - n_phys))
        for name, predict in predictors.items():
            p = predict(b, tgt)
            acc = accs[name]
            acc.add("hand_error_mm", hand_error_mm(p["joints"][:keep], tgt["joints"][:keep]))
            for k, v in object_chamfer(p["obj_verts"][:keep], tgt["obj_points"][:keep]).items():
                acc.add(k, v)
            if physics and p.get("obj_faces") is not None and p.get("hand_faces") is not None:
                hf = p["hand_faces"].cpu().numpy()
                of = p["obj_faces"].cpu().numpy()
                for i in range(n_phys_batch):
                    acc.add_all(physics_metrics(p["verts"][i].cpu().numpy(), hf, p["obj_verts"][i].cpu().numpy(), of,
                                                simulate=simulate, gravity=gravity, vhacd_cache_dir=vhacd_cache_dir))
        n_done += keep
        n_phys += n_phys_batch
    out = {name: acc.summary() for name, acc in accs.items()}
    for name in out:
        out[name]["n_samples"] = n_done
    return out


def _fmt(x: float, digits: int = 2) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def markdown_table(results: Mapping[str, Mapping[str, Any]], paper: Mapping[str, float] | None = PAPER_OBMAN) -> str:
    cols = list(METRICS)
    head = ["method", "n"] + cols
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, res in results.items():
        row = [name, str(res.get("n_samples", ""))]
        for c in cols:
            m = res.get(c)
            cell = _fmt(m["mean"]) if m else "–"
            if m and (m["n"] != res.get("n_samples") or m["n_failed"]):
                cell += f" (n={m['n']}" + (f", {m['n_failed']} failed" if m["n_failed"] else "") + ")"
            row.append(cell)
        lines.append("| " + " | ".join(row) + " |")
    if paper:
        lines.append("| paper (ObMan test, λ_R=0.5; context only) | – | " +
                     " | ".join(_fmt(paper.get(c)) if c in paper else "–" for c in cols) + " |")
    lines.append("")
    lines.append("Metric definitions:")
    lines.append("")
    for c, d in METRICS.items():
        lines.append(f"- `{c}`: {d}")
    return "\n".join(lines) + "\n"


def evaluate(checkpoint, dataset_root, split: str = "test", out_dir=None, batch_size: int = 8, device: str = "cpu", *,
             physics: bool = True, simulate: bool = True, max_samples: int | None = None,
             max_physics_samples: int | None = None, num_workers: int = 0, image_size: int | None = None,
             crop: str | None = None, dataset: Dataset | None = None, hand_model=None, baseline: bool = True,
             verbose: bool = True) -> dict[str, Any]:
    """Evaluate a checkpoint on ``split``; writes metrics.json / metrics.md and returns the JSON dict.

    ``image_size`` / ``crop`` default to the training run's. Physics metrics (penetration,
    intersection, simulation) run per sample on CPU; ``max_physics_samples`` caps them and
    ``simulate=False`` skips the pybullet displacement.
    """
    t0 = time.perf_counter()
    checkpoint = Path(checkpoint)
    model, ckpt = load_checkpoint_model(checkpoint, dataset_root, hand_model, device)
    run = ckpt.get("run_config", {})
    image_size = image_size or run.get("image_size")
    crop = crop or run.get("crop", "hand")
    if dataset is None:
        dataset = open_dataset(dataset_root, split, image_size, crop=crop)
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=num_workers, collate_fn=collate)
    if out_dir is None:
        run_dir = checkpoint.parent.parent if checkpoint.parent.name == "checkpoints" else checkpoint.parent
        out_dir = run_dir / f"eval_{split}"
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    predictors: dict[str, Predictor] = {"model": model_predictor(model)}
    stats = ckpt.get("train_stats") or {}
    if baseline and stats:
        dec = model.object_branch.decoder
        predictors["baseline"] = baseline_predictor(stats, dec.template, dec.faces, model.hand_faces)
    side = ckpt["hand_model"]["side"]
    results = run_evaluation(predictors, loader, side=side, image_size=image_size, device=device, physics=physics,
                             simulate=simulate, max_samples=max_samples, max_physics_samples=max_physics_samples,
                             vhacd_cache_dir=out_dir / "vhacd_cache")
    doc = {"checkpoint": str(checkpoint), "epoch": ckpt.get("epoch"), "dataset_root": str(dataset_root),
           "split": split, "n_samples": results["model"]["n_samples"], "image_size": image_size, "crop": crop,
           "methods": results, "paper_obman": PAPER_OBMAN, "definitions": METRICS,
           "frame": "hand-relative: Blender camera axes, ground-truth wrist at the origin; predictions root-relative",
           "time_s": time.perf_counter() - t0}
    tmp = out_dir / ".metrics.json.tmp"
    tmp.write_text(json.dumps(doc, indent=1, default=float))
    os.replace(tmp, out_dir / "metrics.json")
    md = (f"# Reference model on `{dataset_root}` / {split}\n\nCheckpoint `{checkpoint}` (epoch {ckpt.get('epoch')}), "
          f"{doc['n_samples']} samples.\n\n" + markdown_table(results))
    (out_dir / "metrics.md").write_text(md)
    doc["out_dir"] = str(out_dir)
    if verbose:
        log.info(md)
    return doc


EVAL_ARGS = ("checkpoint", "dataset_root", "split", "out_dir", "batch_size", "device", "physics", "simulate",
             "max_samples", "max_physics_samples", "num_workers", "image_size", "crop")


def eval_main(args=None, **kwargs) -> int:
    """Entry point: ``args`` an argparse Namespace, a dict, a list of CLI strings, or None (sys.argv)."""
    from obman_gen.reference.train import entry_kwargs

    doc = evaluate(**entry_kwargs(args, kwargs, add_eval_arguments, "obman-gen eval-reference", EVAL_ARGS))
    log.info(f"wrote {Path(doc['out_dir']) / 'metrics.json'} and metrics.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(eval_main())
