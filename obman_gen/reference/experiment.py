"""The validation experiment of a generated dataset: the paper's two-stage schedule, measured.

``obman-gen experiment DATASET RUN`` (``make experiment``):

1. ``RUN/stage1``: train ``epochs`` epochs without the contact loss;
2. ``RUN/contact``: from stage 1's checkpoint, ``contact_epochs`` more epochs with the contact
   loss (mu_C = ``contact_weight``);
3. ``RUN/control`` (``control=True``): the same extra epochs without the contact loss, so the
   effect of the contact loss is not confused with that of training longer;
4. every checkpoint is evaluated on the held-out split (objects never seen in training) beside
   the mean-pose / mean-object baseline, and ``RUN/results.{json,md}`` tabulates them with the
   two checks of the dataset's acceptance: hand error at least 30% below the baseline, and
   contact fine-tuning lowering penetration depth without raising hand error by more than 5%.

Every step resumes: a killed experiment run again continues where it stopped.
"""
from __future__ import annotations

import argparse
import json
import logging
import shutil
import time
from pathlib import Path
from typing import Any

from obman_gen.atomic import write_json, write_text
from obman_gen.reference.cli_args import add_experiment_arguments  # noqa: F401  (re-exported)

log = logging.getLogger(__name__)

# Metric keys of .evaluate (see .metrics.METRICS), in the table's column order.
ROWS = ("hand_error_mm", "object_chamfer_mm", "object_chamfer_mm2", "penetration_mm", "intersection_cm3",
        "displacement_mm")


def _copy_checkpoint(src_run: Path, dst_run: Path) -> None:
    """Start ``dst_run`` from ``src_run``'s last checkpoint (once; later calls resume ``dst_run``)."""
    dst = dst_run / "checkpoints" / "last.pt"
    if not dst.is_file():
        dst.parent.mkdir(parents=True, exist_ok=True)
        tmp = dst.with_suffix(".pt.tmp")
        shutil.copyfile(src_run / "checkpoints" / "last.pt", tmp)
        tmp.replace(dst)


def _metric(doc: dict, method: str, name: str) -> float | None:
    m = doc["methods"].get(method, {}).get(name)
    return None if not m else float(m["mean"])


def run_experiment(dataset_root, run_dir, *, epochs: int = 20, contact_epochs: int = 5, contact_weight: float = 10.0,
                   control: bool = True, image_size: int = 128, batch_size: int = 16, lr: float = 1e-4,
                   split: str = "test", num_workers: int = 0, max_physics_samples: int | None = 100,
                   simulate: bool = True, augment: bool = True, seed: int = 0, contact_reduction: str = "sum",
                   verbose: bool = True) -> dict[str, Any]:
    """Run (or resume) the experiment; returns the results document (also written as JSON + Markdown)."""
    from obman_gen.reference.evaluate import evaluate
    from obman_gen.reference.train import train

    t0 = time.perf_counter()
    run_dir = Path(run_dir)
    common = dict(image_size=image_size, batch_size=batch_size, lr=lr, num_workers=num_workers, seed=seed,
                  augment=augment, verbose=verbose, contact_reduction=contact_reduction)
    stages = {"stage1": (run_dir / "stage1", epochs, 0.0)}
    stages["contact"] = (run_dir / "contact", epochs + contact_epochs, contact_weight)
    if control:
        stages["control"] = (run_dir / "control", epochs + contact_epochs, 0.0)
    times = {}
    for name, (out, n_epochs, mu) in stages.items():
        if name != "stage1":
            _copy_checkpoint(run_dir / "stage1", out)
        ts = time.perf_counter()
        res = train(dataset_root, out, epochs=n_epochs, contact_weight=mu, resume=True, **common)
        times[name] = time.perf_counter() - ts
        if verbose:
            log.info(f"experiment: {name} at epoch {res['epoch']} ({times[name]:.0f} s this call)")
    evals = {}
    for name, (out, _, _) in stages.items():
        mfile = out / f"eval_{split}" / "metrics.json"
        ckpt = out / "checkpoints" / "last.pt"
        done = mfile.is_file() and json.loads(mfile.read_text()).get("checkpoint") == str(ckpt) \
            and mfile.stat().st_mtime >= ckpt.stat().st_mtime
        evals[name] = json.loads(mfile.read_text()) if done else evaluate(
            ckpt, dataset_root, split=split, batch_size=batch_size, num_workers=num_workers,
            max_physics_samples=max_physics_samples, simulate=simulate, verbose=False)
    doc = _results(evals, dataset_root, split, stages, times, time.perf_counter() - t0)
    write_json(run_dir / "results.json", doc)
    write_text(run_dir / "results.md", results_markdown(doc))
    if verbose:
        log.info(results_markdown(doc))
    return doc


def _results(evals: dict, dataset_root, split: str, stages: dict, times: dict, seconds: float) -> dict[str, Any]:
    rows: dict[str, dict[str, float | None]] = {"baseline (mean pose / mean object)":
                                                {k: _metric(evals["stage1"], "baseline", k) for k in ROWS}}
    labels = {"stage1": "stage 1 (no contact loss)", "control": "stage 1 + more epochs, no contact loss",
              "contact": "stage 1 + more epochs, contact loss"}
    for name in stages:
        rows[labels[name]] = {k: _metric(evals[name], "model", k) for k in ROWS}
        rows[labels[name]]["epochs"] = evals[name].get("epoch")
    base_err = rows["baseline (mean pose / mean object)"]["hand_error_mm"]
    s1 = rows[labels["stage1"]]
    ref = rows[labels["control"]] if "control" in stages else s1
    ct = rows[labels["contact"]]
    checks = {
        "hand_error_below_baseline": {
            "stage1_vs_baseline": 1 - s1["hand_error_mm"] / base_err,
            "target": ">= 0.30", "pass": 1 - s1["hand_error_mm"] / base_err >= 0.30},
        "contact_lowers_penetration": {
            "reference": "control" if "control" in stages else "stage1",
            "penetration_mm": [ref["penetration_mm"], ct["penetration_mm"]],
            "pass": ct["penetration_mm"] is not None and ref["penetration_mm"] is not None
            and ct["penetration_mm"] < ref["penetration_mm"]},
        "contact_keeps_hand_error": {
            "hand_error_mm": [ref["hand_error_mm"], ct["hand_error_mm"]],
            "relative_change": ct["hand_error_mm"] / ref["hand_error_mm"] - 1,
            "target": "<= +0.05", "pass": ct["hand_error_mm"] <= 1.05 * ref["hand_error_mm"]},
    }
    n_phys = {k: v["methods"]["model"].get("penetration_mm", {}).get("n", 0) for k, v in evals.items()}
    return {"dataset_root": str(dataset_root), "split": split, "n_samples": evals["stage1"]["n_samples"],
            "n_physics": n_phys,
            "rows": rows, "checks": checks, "train_seconds_this_call": times, "seconds": seconds,
            "evals": {k: str(out / f"eval_{split}") for k, (out, _, _) in stages.items()}}


def results_markdown(doc: dict[str, Any]) -> str:
    def f(x):
        return "–" if x is None else f"{x:.2f}"

    lines = [f"# Reference-model experiment on `{doc['dataset_root']}` ({doc['split']}, {doc['n_samples']} samples)", "",
             "| method | epochs | hand error (mm) | object Chamfer (mm) | object Chamfer (mm², paper) | penetration (mm) "
             "| intersection (cm³) | sim. displacement (mm) |",
             "|---|---|---|---|---|---|---|---|"]
    for name, r in doc["rows"].items():
        lines.append(f"| {name} | {r.get('epochs', '–')} | " + " | ".join(f(r[k]) for k in ROWS) + " |")
    c = doc["checks"]
    phys = {k: v for k, v in doc.get("n_physics", {}).items()}
    if phys:
        lines += ["", f"Physics metrics (penetration, intersection, simulation) over the first {min(phys.values())} "
                      f"samples of each evaluation; hand error and Chamfer over all {doc['n_samples']}."]
    lines += ["", "Checks:", "",
              f"- hand error {100 * c['hand_error_below_baseline']['stage1_vs_baseline']:.1f}% below the baseline "
              f"(target ≥ 30%): {'pass' if c['hand_error_below_baseline']['pass'] else 'FAIL'}",
              f"- contact loss: penetration {f(c['contact_lowers_penetration']['penetration_mm'][0])} → "
              f"{f(c['contact_lowers_penetration']['penetration_mm'][1])} mm vs {c['contact_lowers_penetration']['reference']} "
              f"(must drop): {'pass' if c['contact_lowers_penetration']['pass'] else 'FAIL'}",
              f"- contact loss: hand error {100 * c['contact_keeps_hand_error']['relative_change']:+.1f}% "
              f"(target ≤ +5%): {'pass' if c['contact_keeps_hand_error']['pass'] else 'FAIL'}", ""]
    return "\n".join(lines) + "\n"


def experiment_main(args: argparse.Namespace | dict) -> int:
    kw = dict(vars(args) if isinstance(args, argparse.Namespace) else args)
    doc = run_experiment(kw.pop("dataset_root"), kw.pop("run_dir"), **kw)
    return 0 if all(c["pass"] for c in doc["checks"].values()) else 1
