"""Per-object grasp files (``manifests/grasps/<object_id>.json``) and their compatibility checks.

A file records the hand model (source, side, checksum, geometric signature) and the
object mesh (checksum, scale) it was planned for; later stages refuse a grasp planned for
a different hand or mesh, since the MANO pose would no longer touch the object. A hand
file whose bytes differ but whose geometry agrees to a micrometre (the embedded hand
rebuilt on another machine: BLAS rounding moves its arrays by ~1e-13) is accepted.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from obman_gen.atomic import write_json
from obman_gen.hand.model import HandModel

FORMAT = "obman-gen grasps v1"
SIGNATURE_TOLERANCE_M = 1e-6  # same hand if every signature point agrees this closely


class GraspFileError(ValueError):
    """A grasp file is missing, unreadable, or was planned for another hand or mesh."""


def grasp_path(grasps_dir: str | os.PathLike, object_id: str) -> Path:
    """``<grasps_dir>/<object_id>.json``; ids contain '/', which become sub-folders."""
    return Path(grasps_dir) / f"{object_id}.json"


def hand_signature(model: HandModel) -> np.ndarray:
    """(K,3) metres: what a grasp depends on, sampled -- rest joints, every 16th template vertex,
    and the 21 keypoints and every 16th vertex of the hand in a fixed curled pose (which
    exercises pose blend shapes and skinning weights)."""
    pose = np.zeros((1, 48))
    pose[0, 3:] = 0.3 * np.sin(np.arange(45.0))  # deterministic, within every joint's range
    out = model.forward(pose=pose)
    return np.concatenate([model.rest_joints, model.v_template[::16], out.keypoints[0], out.verts[0, ::16]])


_SIGNATURES: dict[str, np.ndarray] = {}  # by model sha256: one forward pass per hand, not per file


def hand_record(model: HandModel) -> dict[str, Any]:
    sig = np.round(hand_signature(model), 9)
    return {"source": model.source, "side": model.side, "sha256": model.sha256,
            "file": Path(model.path).name, "tip_convention": model.tip_convention, "signature": sig.tolist()}


def same_hand(record: dict[str, Any], model: HandModel) -> bool:
    """The recorded hand is ``model``: same file bytes, or same side and geometry to a micrometre."""
    if record.get("side") != model.side:
        return False
    if record.get("sha256") == model.sha256:
        return True
    sig = record.get("signature")
    if sig is None:
        return False
    mine = _SIGNATURES.get(model.sha256)
    if mine is None:
        mine = _SIGNATURES[model.sha256] = hand_signature(model)
    sig = np.asarray(sig, dtype=np.float64)
    return sig.shape == mine.shape and float(np.abs(sig - mine).max()) < SIGNATURE_TOLERANCE_M


def write_grasp_file(path: str | os.PathLike, doc: dict[str, Any]) -> None:
    doc = {"format": FORMAT, **doc}
    write_json(path, doc)


def read_grasp_file(path: str | os.PathLike) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise GraspFileError(f"{path}: grasp file not found; run `obman-gen grasps` (or `make grasps`) first")
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise GraspFileError(f"{path}: not a valid grasp file ({exc}); delete it and re-plan with `obman-gen grasps`") from exc
    if doc.get("format") != FORMAT or "grasps" not in doc:
        raise GraspFileError(f"{path}: not an {FORMAT!r} file; re-plan with `obman-gen grasps`")
    return doc


def check_compatible(doc: dict[str, Any], model: HandModel, mesh_sha256: str, path: str | os.PathLike = "") -> None:
    """Raise :class:`GraspFileError` unless ``doc`` was planned for this hand and this mesh."""
    h = doc.get("hand", {})
    if not same_hand(h, model):
        raise GraspFileError(
            f"{path}: grasps were planned for the {h.get('source')} {h.get('side')} hand {h.get('file')} "
            f"(sha256 {str(h.get('sha256'))[:12]}), not the {model.source} {model.side} hand in use "
            f"({Path(model.path).name}, sha256 {model.sha256[:12]}); re-plan with `obman-gen grasps --force`"
        )
    m = doc.get("object_mesh", {})
    if m.get("sha256") != mesh_sha256:
        raise GraspFileError(
            f"{path}: grasps were planned for another mesh of {doc.get('object_id')} "
            f"(sha256 {str(m.get('sha256'))[:12]} vs {mesh_sha256[:12]}); re-plan with `obman-gen grasps --force`"
        )
