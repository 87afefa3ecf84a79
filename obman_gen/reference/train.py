"""Training loop of the reference model (paper Sec. 3 and Appendix: Adam, frozen batch norm).

``train(dataset_root, out_dir, ...)`` trains on ``<dataset_root>/train`` (``obman_gen.loader.ObManDataset``,
HO images cropped around the hand), writes ``out_dir/checkpoints/epoch_XXXX.pt`` (weights,
config, statistics, history; ~95 MB) and ``last.pt`` (the same plus the Adam state, ~280 MB)
after every epoch (atomically), and ``loss_curves.json`` / ``loss_curves.png``.
With ``resume=True`` it continues from ``last.pt`` (model, optimiser, RNG, history and the
training-set statistics); the loss options of the new call apply, so the paper's two-stage
schedule is ``train(..., epochs=E1, contact_weight=0)`` then
``train(..., epochs=E1+E2, contact_weight=10, resume=True)``.

Left hands are mirrored to the model's side (x -> -x in the camera frame, image flipped
horizontally; exact for the embedded hand, whose left model is the mirrored right one), as
obman_train does. Training-set statistics gathered during the first epoch (mean
root-relative joints and vertices, mean object translation and scale) are stored in the
checkpoint for the evaluation's trivial baseline.
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import os
import pickle
import re
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader, Dataset

from obman_gen.dataset.layout import HAND_MODEL_DIR, hand_model_file, hand_model_source
from obman_gen.hand.model import HandModel, load_hand_file, load_hand_model
from obman_gen.reference.cli_args import add_train_arguments  # defined apart: the CLI builds its parser without torch
from obman_gen.reference.contact_loss import ContactLoss
from obman_gen.reference.losses import HandObjectLoss, hand_relative_targets
from obman_gen.reference.model import HandObjectNet

logger = logging.getLogger(__name__)

BATCH_KEYS = ("image", "joints3d", "verts3d", "obj_points")
CHECKPOINT_VERSION = 1


# ---------------------------------------------------------------------------
# Data plumbing

def collate(samples: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Stack the keys the reference model uses; ``side`` / ``sample_id`` / ``class_id`` as lists."""
    out: dict[str, Any] = {}
    for k in BATCH_KEYS:
        out[k] = torch.stack([torch.as_tensor(np.asarray(s[k]) if not isinstance(s[k], torch.Tensor) else s[k]).float()
                              for s in samples])
    for k in ("side", "sample_id", "class_id"):
        out[k] = [s.get(k, "") for s in samples]
    return out


def prepare_batch(batch: Mapping[str, Any], side: str, image_size: int | None = None,
                  device: str | torch.device = "cpu") -> dict[str, Any]:
    """Move to ``device``, mirror samples of the other side, resize images to ``image_size``."""
    out = {k: batch[k].to(device) for k in BATCH_KEYS}
    flip = torch.tensor([s not in (side, "") for s in batch["side"]], device=device)
    if flip.any():
        out["image"] = torch.where(flip[:, None, None, None], out["image"].flip(-1), out["image"])
        m = torch.tensor([-1.0, 1.0, 1.0], device=device)
        for k in ("joints3d", "verts3d", "obj_points"):
            out[k] = torch.where(flip[:, None, None], out[k] * m, out[k])
    if image_size is not None and tuple(out["image"].shape[-2:]) != (image_size, image_size):
        out["image"] = F.interpolate(out["image"], size=(image_size, image_size), mode="bilinear",
                                     align_corners=False, antialias=True)
    for k in ("side", "sample_id", "class_id"):
        out[k] = list(batch[k])
    return out


def open_dataset(dataset_root, split: str, image_size: int | None, crop: str = "hand", augment: bool = False,
                 seed: int = 0) -> Dataset:
    from obman_gen.loader import ObManDataset

    return ObManDataset(dataset_root, split=split, mode="all", image_size=image_size, crop=crop, augment=augment,
                        seed=seed, with_depth=False, with_segm=False)


def resolve_hand_model(dataset_root=None, side: str = "right", mano_dir=None) -> HandModel:
    """The hand model to train with: ``mano_dir`` (a MANO release folder) when given, else the
    dataset's ``<root>/hand_model/`` (MANO_<SIDE>.pkl, EMBEDDED_<SIDE>.pkl, or the licensed file a
    ``MANO_<SIDE>.pkl.source.txt`` points at, if it exists here), else the embedded hand."""
    if mano_dir:
        return load_hand_model(side, mano_dir=mano_dir)
    if dataset_root is not None:
        try:
            path = hand_model_file(Path(dataset_root) / HAND_MODEL_DIR, side)
        except FileNotFoundError:
            return load_hand_model(side)
        if not path.is_file():
            raise FileNotFoundError(f"{Path(dataset_root) / HAND_MODEL_DIR}: the {side} hand's source file names "
                                    f"{path}, which is not here; pass mano_dir=")
        return load_hand_file(path, side=side, source=hand_model_source(path))
    return load_hand_model(side)


def resolve_contact_zones(spec, dataset_root, hand_model: HandModel) -> tuple[list[list[int]], str]:
    """Contact zones as vertex-id lists and where they came from.

    ``spec``: None (search ``<root>/manifests/contact_zones.json``, ``<root>/contact_zones.json``,
    ``<root>/../manifests/contact_zones.json``; else fall back to the 5 fingertip vertices),
    'tips', a path to a ``contact_zones.json``, or a list of vertex-id lists.
    """
    from grasp_planner.contact_zones import read_contact_zones

    tips = [[int(v)] for v in hand_model.tip_vertex_ids.values()]
    if isinstance(spec, str) and spec == "tips":
        return tips, "tips"
    if spec is not None and not isinstance(spec, (str, os.PathLike)):
        return [list(map(int, z)) for z in spec], "given"
    if spec is not None:
        paths = [Path(spec)]
    elif dataset_root is not None:
        r = Path(dataset_root)
        paths = [r / "manifests" / "contact_zones.json", r / "contact_zones.json",
                 r.parent / "manifests" / "contact_zones.json"]
    else:
        paths = []
    for p in paths:
        if p.is_file():
            doc = read_contact_zones(p)
            zones = [list(map(int, z["vertex_ids"])) for z in doc["zones"]]
            sha = doc.get("hand", {}).get("sha256")
            if sha and hand_model.sha256 and sha != hand_model.sha256:
                logger.warning(f"{p} was computed on another hand model (sha256 {sha[:12]} != {hand_model.sha256[:12]})")
            if any(max(z) >= hand_model.n_verts for z in zones if z):
                raise ValueError(f"{p}: zone vertex ids exceed the hand's {hand_model.n_verts} vertices")
            return zones, str(p)
    if spec is not None:
        read_contact_zones(spec)  # raises the informative FileNotFoundError
    return tips, "tips (no contact_zones.json found)"


# ---------------------------------------------------------------------------
# Statistics for initialisation and the baseline

class RunningStats:
    """Means of hand-relative targets: joints (21,3), verts (V,3), obj_trans (3,), obj_scale."""

    def __init__(self):
        self.n = 0
        self.sums: dict[str, torch.Tensor] = {}

    def update(self, target: Mapping[str, torch.Tensor]) -> None:
        b = target["joints"].shape[0]
        for k in ("joints", "verts", "obj_trans", "obj_scale"):
            s = target[k].detach().double().sum(0).cpu()
            self.sums[k] = self.sums[k] + s if k in self.sums else s
        self.n += b

    def as_dict(self) -> dict[str, Any]:
        if self.n == 0:
            return {}
        d = {k: (v / self.n).float().tolist() for k, v in self.sums.items()}
        d["obj_scale"] = float(np.asarray(d["obj_scale"]).reshape(-1)[0])
        d["n"] = self.n
        return d


def check_hand_vertices(batch: Mapping[str, Any], hand_model: HandModel) -> None:
    v = int(batch["verts3d"].shape[1])
    if v != hand_model.n_verts:
        raise ValueError(f"the dataset's hands have {v} vertices, the hand model {hand_model.n_verts} "
                         f"({hand_model.source}, {hand_model.path}); train with the dataset's hand model "
                         f"(its hand_model/ folder, or mano_dir= for real MANO)")


def initial_statistics(dataset: Dataset, hand_model: HandModel, n: int = 64, seed: int = 0) -> dict[str, Any]:
    """Mean translation / scale over up to ``n`` random samples (to initialise the T / S heads)."""
    if len(dataset) == 0:
        raise ValueError("the training set is empty")
    g = np.random.default_rng(seed)
    idx = g.permutation(len(dataset))[:n]
    stats = RunningStats()
    for i in idx:
        b = prepare_batch(collate([dataset[int(i)]]), hand_model.side)
        check_hand_vertices(b, hand_model)
        stats.update(hand_relative_targets(b["joints3d"], b["verts3d"], b["obj_points"]))
    return stats.as_dict()


# ---------------------------------------------------------------------------
# Checkpoints and curves

def _plain(obj: Any) -> Any:
    """``obj`` as tensors, numbers, strings, None and lists/tuples/dicts of them: what
    ``torch.load(weights_only=True)`` reads (numpy values and paths would need full unpickling)."""
    if isinstance(obj, np.generic):  # before float: np.float64 is a float subclass, pickled as numpy
        return obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str, torch.Tensor)):
        return obj
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, Mapping):
        return {_plain(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_plain(v) for v in obj)
    raise TypeError(f"checkpoint value of type {type(obj).__name__} would not load with weights_only=True")


def read_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Load a checkpoint with ``torch.load(weights_only=True)``: tensors and plain values only,
    so a crafted checkpoint cannot run code.

    Raises:
        ValueError: naming the file and the refused global (torch's own message suggests
            ``weights_only=False``, which is what must not be done with a file from elsewhere).
    """
    try:
        return torch.load(os.fspath(path), map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        m = re.search(r"GLOBAL (\S+)", str(exc))
        if m is None:
            raise ValueError(f"{path}: not a readable checkpoint ({str(exc).strip().splitlines()[-1]})") from exc
        raise ValueError(f"{path}: refused to load {m.group(1)} from this checkpoint: checkpoints hold only "
                         f"tensors and plain values, so the file may have been crafted to run code (nothing "
                         f"from it ran)") from exc


def checkpoint_state(model: HandObjectNet, optimizer: torch.optim.Optimizer, epoch: int, hand_model: HandModel,
                     **plain: Any) -> dict[str, Any]:
    """A checkpoint: the state dicts as torch makes them, ``plain`` entries (history, config, ...)
    converted to plain values, so :func:`read_checkpoint` (``weights_only=True``) loads it."""
    return {"model": model.state_dict(), "optimizer": optimizer.state_dict(),
            **_plain({"version": CHECKPOINT_VERSION, "epoch": epoch, "model_config": model.config,
                      "hand_model": hand_model_record(hand_model), **plain}),
            "torch_rng": torch.get_rng_state()}


def _atomic_torch_save(obj: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=float))
    os.replace(tmp, path)


def hand_model_record(m: HandModel) -> dict[str, str]:
    return {"path": str(m.path), "side": m.side, "source": m.source, "sha256": m.sha256, "n_verts": m.n_verts}


def load_checkpoint_model(checkpoint, dataset_root=None, hand_model: HandModel | None = None,
                          device="cpu") -> tuple[HandObjectNet, dict[str, Any]]:
    """Rebuild the network of a checkpoint (path or loaded dict); returns (model in eval mode, checkpoint)."""
    ckpt = checkpoint if isinstance(checkpoint, Mapping) else read_checkpoint(checkpoint)
    rec = ckpt["hand_model"]
    if hand_model is None:
        p = Path(rec["path"])
        if p.is_file():
            hand_model = load_hand_file(p, side=rec["side"], source=rec["source"])
        else:
            hand_model = resolve_hand_model(dataset_root, side=rec["side"])
    if hand_model.n_verts != rec["n_verts"]:
        raise ValueError(f"checkpoint was trained with a {rec['n_verts']}-vertex hand, got {hand_model.n_verts}")
    cfg = dict(ckpt["model_config"])
    cfg.pop("side", None)
    model = HandObjectNet(hand_model, **cfg)
    model.load_state_dict(ckpt["model"])
    return model.to(device).eval(), ckpt


def plot_curves(history: Mapping[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = history["epochs"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    ax = axes[0]
    steps = history.get("steps", [])
    if steps:
        ax.plot([s["epoch_float"] for s in steps], [s["total"] for s in steps], lw=0.6, alpha=0.5, label="train (step)")
    if epochs:
        ax.plot([e["epoch"] for e in epochs], [e["train"]["total"] for e in epochs], "o-", label="train (epoch mean)")
        val = [(e["epoch"], e["val"]["total"]) for e in epochs if e.get("val")]
        if val:
            ax.plot(*zip(*val), "s-", label="val")
    ax.set_xlabel("epoch")
    ax.set_ylabel("total loss")
    ax.set_yscale("log")
    ax.legend()
    ax.set_title("total loss")
    ax = axes[1]
    if epochs:
        names = [k for k in epochs[-1]["train"] if k not in ("total", "n_inside")]
        for k in names:
            ys = [e["train"].get(k, math.nan) for e in epochs]
            ax.plot([e["epoch"] for e in epochs], [max(y, 1e-12) for y in ys], "o-", ms=3, label=k)
    ax.set_xlabel("epoch")
    ax.set_yscale("log")
    ax.set_title("loss terms (train, mm units)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, path)


# ---------------------------------------------------------------------------
# Training

def _mean_terms(acc: dict[str, float], n: int) -> dict[str, float]:
    return {k: v / max(n, 1) for k, v in acc.items()}


@torch.no_grad()
def validate(model: HandObjectNet, criterion: HandObjectLoss, loader: Iterable, side: str, image_size,
             device, max_batches: int | None = None) -> dict[str, float]:
    """Mean loss terms plus hand error (mm) and object Chamfer (mm^2) over the loader."""
    from obman_gen.reference.metrics import hand_error_mm, object_chamfer

    was = model.training
    model.eval()
    acc: dict[str, float] = {}
    n = 0
    for i, raw in enumerate(loader):
        if max_batches is not None and i >= max_batches:
            break
        b = prepare_batch(raw, side, image_size, device)
        tgt = hand_relative_targets(b["joints3d"], b["verts3d"], b["obj_points"])
        pred = model(b["image"])
        _, terms = criterion(pred, tgt)
        bs = b["image"].shape[0]
        terms["hand_error_mm"] = hand_error_mm(pred["joints"], tgt["joints"]).mean()
        terms["object_chamfer_mm2"] = object_chamfer(pred["obj_verts"], tgt["obj_points"])["object_chamfer_mm2"].mean()
        for k, v in terms.items():
            acc[k] = acc.get(k, 0.0) + float(v) * bs
        n += bs
    model.train(was)
    return _mean_terms(acc, n)


def train(dataset_root, out_dir, image_size: int = 256, batch_size: int = 8, epochs: int = 10, lr: float = 1e-4,
          contact_weight: float = 0.0, resume: bool = True, device: str = "cpu", *,
          lambda_r: float = 0.5, contact_r_mm: float = 20.0, contact_a_mm: float = 10.0, contact_zones=None,
          contact_reduction: str = "sum", contact_rays: int = 1,
          n_pca: int = 30, use_shape: bool = True, pretrained=None, freeze_bn: bool | None = None,
          trans_scale_from: str = "hand", object_mode: str = "joint", laplacian_mode: str = "cmr",
          loss_weights: Mapping[str, float] | None = None, crop: str = "hand", augment: bool = False,
          num_workers: int = 0, seed: int = 0, max_steps_per_epoch: int | None = None,
          val_split: str | None = "val", max_val_batches: int | None = 20, mano_dir=None,
          train_dataset: Dataset | None = None, val_dataset: Dataset | None = None,
          hand_model: HandModel | None = None, log_every: int = 20, weight_decay: float = 0.0,
          verbose: bool = True) -> dict[str, Any]:
    """Train the reference model; returns ``{'out_dir', 'last_checkpoint', 'history', 'epoch'}``.

    Args (beyond the obvious):
        contact_weight: mu_C (paper: 0 for the first stage, then 10).
        lambda_r, contact_r_mm, contact_a_mm: contact loss (paper: 0.5, 20 mm, 10 mm).
        contact_reduction: 'sum' (the paper's formulas) or 'mean' (obman_train's masked means;
            gentler at mu_C = 10); contact_rays: rays of the inside test (1 as the paper, or 3, 5).
        contact_zones: see :func:`resolve_contact_zones`.
        pretrained: path to a torchvision ResNet-18 state dict (ImageNet weights) for both encoders.
        freeze_bn: see :class:`.model.HandObjectNet` (None: frozen iff ``pretrained``).
        object_mode / laplacian_mode / loss_weights: see :class:`.losses.HandObjectLoss`.
        crop, augment: dataset options (the paper: a rough crop around the hand).
        max_steps_per_epoch: cap on optimiser steps per epoch (quick runs).
        val_split: split evaluated after every epoch (skipped if missing); ``max_val_batches`` caps it.
        train_dataset / val_dataset / hand_model: injected instead of opening ``dataset_root`` (tests).
    """
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    ckpt_dir = out_dir / "checkpoints"  # created once the datasets open: a bad path leaves nothing behind
    last = ckpt_dir / "last.pt"
    log = logger.info if verbose else (lambda *a, **k: None)
    torch.manual_seed(seed)

    ckpt = read_checkpoint(last) if resume and last.is_file() else None
    if hand_model is None:
        if ckpt is not None and Path(ckpt["hand_model"]["path"]).is_file():
            r = ckpt["hand_model"]
            hand_model = load_hand_file(r["path"], side=r["side"], source=r["source"])
        else:
            hand_model = resolve_hand_model(dataset_root, "right", mano_dir)
    side = hand_model.side
    if train_dataset is None:
        train_dataset = open_dataset(dataset_root, "train", image_size, crop=crop, augment=augment, seed=seed)
    if val_dataset is None and val_split:
        try:
            val_dataset = open_dataset(dataset_root, val_split, image_size, crop=crop, seed=seed)
        except (FileNotFoundError, ImportError) as e:
            log(f"no validation split ({e})")
            val_dataset = None
    if val_dataset is not None and len(val_dataset) == 0:
        val_dataset = None
    ckpt_dir.mkdir(parents=True, exist_ok=True)

    if ckpt is not None:
        model, _ = load_checkpoint_model(ckpt, dataset_root, hand_model)
        stats = ckpt.get("train_stats") or {}
        history = ckpt["history"]
        start_epoch = int(ckpt["epoch"])
        zones, zones_src = ckpt["contact_zones"], ckpt["contact_zones_source"]
        log(f"resuming from {last} (epoch {start_epoch})")
    else:
        init = initial_statistics(train_dataset, hand_model, seed=seed)
        model = HandObjectNet(hand_model, n_pca=n_pca, use_shape=use_shape, pretrained=pretrained, freeze_bn=freeze_bn,
                              trans_scale_from=trans_scale_from, init_trans=init.get("obj_trans", (0, 0, 0)),
                              init_scale=init.get("obj_scale", 0.08))
        stats, history, start_epoch = {}, {"epochs": [], "steps": []}, 0
        zones, zones_src = resolve_contact_zones(contact_zones, dataset_root, hand_model)
    model = model.to(device)
    contact = ContactLoss(model.obj_faces, zones, r=contact_r_mm, a=contact_a_mm, lambda_r=lambda_r,
                          n_rays=contact_rays, reduction=contact_reduction).to(device)
    weights = dict(loss_weights or {})
    weights["contact"] = float(contact_weight)
    dec = model.object_branch.decoder
    criterion = HandObjectLoss(dec.template, dec.faces, dec.edges, weights=weights, object_mode=object_mode,
                               laplacian_mode=laplacian_mode, radius=dec.radius, contact=contact).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=weight_decay, foreach=True)
    if ckpt is not None:
        optimizer.load_state_dict(ckpt["optimizer"])
        for g in optimizer.param_groups:
            g["lr"] = lr
        if "torch_rng" in ckpt:
            torch.set_rng_state(ckpt["torch_rng"])
    run_config = {"dataset_root": str(dataset_root), "image_size": image_size, "batch_size": batch_size,
                  "epochs": epochs, "lr": lr, "contact_weight": contact_weight, "lambda_r": lambda_r,
                  "contact_r_mm": contact_r_mm, "contact_a_mm": contact_a_mm, "contact_reduction": contact_reduction,
                  "contact_rays": contact_rays, "contact_zones_source": zones_src,
                  "n_contact_zones": len(zones), "object_mode": object_mode, "laplacian_mode": laplacian_mode,
                  "loss_weights": criterion.weights, "crop": crop, "augment": augment, "seed": seed,
                  "device": str(device), "pretrained": str(pretrained) if pretrained else None}
    _write_json(out_dir / "train_config.json", {**run_config, "model_config": model.config,
                                                "hand_model": hand_model_record(hand_model)})

    for epoch in range(start_epoch, epochs):
        t0 = time.perf_counter()
        if hasattr(train_dataset, "set_epoch"):
            train_dataset.set_epoch(epoch)
        g = torch.Generator().manual_seed(seed * 1000003 + epoch)
        loader = DataLoader(train_dataset, batch_size=batch_size, shuffle=True, num_workers=num_workers,
                            collate_fn=collate, generator=g, drop_last=len(train_dataset) > batch_size)
        n_batches = len(loader) if max_steps_per_epoch is None else min(len(loader), max_steps_per_epoch)
        first_epoch_stats = RunningStats() if not stats else None
        model.train()
        acc: dict[str, float] = {}
        n_seen = 0
        for step, raw in enumerate(loader):
            if step >= n_batches:
                break
            b = prepare_batch(raw, side, image_size, device)
            tgt = hand_relative_targets(b["joints3d"], b["verts3d"], b["obj_points"])
            if first_epoch_stats is not None:
                first_epoch_stats.update(tgt)
            pred = model(b["image"])
            loss, terms = criterion(pred, tgt)
            if not torch.isfinite(loss):
                raise FloatingPointError(f"non-finite loss at epoch {epoch + 1} step {step}: "
                                         f"{ {k: float(v) for k, v in terms.items()} }")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            bs = b["image"].shape[0]
            for k, v in terms.items():
                acc[k] = acc.get(k, 0.0) + float(v) * bs
            n_seen += bs
            history["steps"].append({"epoch_float": epoch + (step + 1) / n_batches, "total": float(terms["total"])})
            if log_every and (step % log_every == 0 or step == n_batches - 1):
                log(f"epoch {epoch + 1}/{epochs} step {step + 1}/{n_batches} loss {float(terms['total']):.2f} "
                    f"(joints {float(terms['joints']):.1f} mm^2, chamfer {float(terms.get('chamfer', 0)):.1f} mm^2)")
        if first_epoch_stats is not None:
            stats = first_epoch_stats.as_dict()
        entry = {"epoch": epoch + 1, "train": _mean_terms(acc, n_seen), "n_train": n_seen,
                 "time_s": time.perf_counter() - t0, "lr": lr, "contact_weight": contact_weight}
        if val_dataset is not None:
            vloader = DataLoader(val_dataset, batch_size=batch_size, shuffle=False, num_workers=num_workers,
                                 collate_fn=collate)
            entry["val"] = validate(model, criterion, vloader, side, image_size, device, max_val_batches)
        history["epochs"].append(entry)
        state = checkpoint_state(model, optimizer, epoch + 1, hand_model, contact_zones=zones,
                                 contact_zones_source=zones_src, train_stats=stats, history=history,
                                 run_config=run_config)
        _atomic_torch_save({k: v for k, v in state.items() if k != "optimizer"}, ckpt_dir / f"epoch_{epoch + 1:04d}.pt")
        _atomic_torch_save(state, last)  # the only one with the optimiser state (resume)
        _write_json(out_dir / "loss_curves.json", history)
        plot_curves(history, out_dir / "loss_curves.png")
        vmsg = f", val {entry['val']['total']:.2f}" if entry.get("val") else ""
        log(f"epoch {epoch + 1}: train {entry['train'].get('total', math.nan):.2f}{vmsg} ({entry['time_s']:.1f} s)")
    return {"out_dir": str(out_dir), "last_checkpoint": str(last) if last.is_file() else None,
            "history": history, "epoch": history["epochs"][-1]["epoch"] if history["epochs"] else 0,
            "time_s": time.perf_counter() - t_start}


# ---------------------------------------------------------------------------
# CLI entry (wired by obman_gen.cli)

TRAIN_ARGS = ("dataset_root", "out_dir", "image_size", "batch_size", "epochs", "lr", "contact_weight", "resume",
              "device", "lambda_r", "contact_zones", "contact_reduction", "contact_rays", "n_pca", "pretrained", "freeze_bn", "trans_scale_from",
              "object_mode", "laplacian_mode", "crop", "augment", "num_workers", "seed", "max_steps_per_epoch",
              "val_split", "max_val_batches", "mano_dir", "log_every")


def _kwargs(args, allowed: Sequence[str]) -> dict[str, Any]:
    d = vars(args) if isinstance(args, argparse.Namespace) else dict(args)
    aliases = {"dataset": "dataset_root", "root": "dataset_root", "out": "out_dir", "output": "out_dir"}
    d = {aliases.get(k, k): v for k, v in d.items()}
    return {k: v for k, v in d.items() if k in allowed and v is not None}


def entry_kwargs(args, kwargs: Mapping[str, Any], add_arguments, prog: str, allowed: Sequence[str]) -> dict[str, Any]:
    """Keyword arguments of an entry point from ``args`` (a Namespace, a dict, a list of CLI strings,
    or None for sys.argv) plus ``kwargs``, restricted to ``allowed``."""
    if args is None and not kwargs:
        args = sys.argv[1:]
    if isinstance(args, (list, tuple)):
        args = add_arguments(argparse.ArgumentParser(prog=prog)).parse_args(list(args))
    kw = _kwargs(args if args is not None else {}, allowed)
    kw.update(kwargs)
    return kw


def train_main(args=None, **kwargs) -> int:
    """Entry point: ``args`` an argparse Namespace, a dict, a list of CLI strings, or None (sys.argv)."""
    res = train(**entry_kwargs(args, kwargs, add_train_arguments, "obman-gen train-reference", TRAIN_ARGS))
    logger.info(f"trained to epoch {res['epoch']} in {res['time_s']:.0f} s; last checkpoint {res['last_checkpoint']}; "
                f"curves {Path(res['out_dir']) / 'loss_curves.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(train_main())
