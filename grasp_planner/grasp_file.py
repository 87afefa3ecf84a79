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

from grasp_planner.grasp_type import THUMB_POSITIONS, UNKNOWN
from obman_gen.atomic import write_json
from obman_gen.checksums import seal, seal_problem
from obman_gen.confined import Confined, UnsafePathError
from obman_gen.config import GRASP_TYPES
from obman_gen.errors import UserError
from obman_gen.hand.model import HandModel

FORMAT = "obman-gen grasps v1"
SIGNATURE_TOLERANCE_M = 1e-6  # same hand if every signature point agrees this closely


class GraspFileError(UserError, ValueError):
    """A grasp file is missing, unreadable, or was planned for another hand or mesh."""


class GraspFileDamaged(GraspFileError):
    """A grasp file exists but is truncated or malformed: never skipped in silence, since its
    object would drop out of the dataset unnoticed; the message names the file and the fix."""


def grasp_path(grasps_dir: str | os.PathLike, object_id: str) -> Path:
    """``<grasps_dir>/<object_id>.json``; ids contain '/', which become sub-folders."""
    return Path(grasps_dir) / f"{object_id}.json"


#: the largest |beta| a grasp file may carry (hand.shape_std <= 3 draws stay far inside; NaN fails too)
MAX_ABS_BETA = 20.0
#: the largest |angle| (rad) of a grasp's MANO pose and |translation| (m) of its hand
MAX_ABS_POSE, MAX_ABS_TRANS_M = 4 * np.pi, 10.0
#: a grasp file's size budget (bytes), checked before it is read
MAX_GRASP_FILE_BYTES = 64 << 20


def _number(x: Any, bound: float) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and abs(x) <= bound  # NaN fails too


def side_grasps_dir(manifests_dir: str | os.PathLike, side: str, sides: tuple[str, ...]) -> Path:
    """The grasp folder of ``side`` in a run planning ``sides`` (``HandConfig.sides``):
    ``<manifests>/grasps`` for one side (as ever), ``<manifests>/grasps/<side>`` for both."""
    base = Path(manifests_dir) / "grasps"
    return base / side if len(sides) > 1 else base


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
    rec = {"source": model.source, "side": model.side, "sha256": model.sha256,
           "file": Path(model.path).name, "tip_convention": model.tip_convention, "signature": sig.tolist()}
    if model.source == "embedded":
        from obman_gen.assets import asset_version

        rec["asset_version"] = asset_version()
    return rec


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
    """Write a grasp file atomically, sealed with its own checksum (:func:`obman_gen.checksums.seal`)."""
    write_json(path, seal({"format": FORMAT, **doc}))


def _object_id_of(path: Path) -> str | None:
    """``.../grasps/procedural/bottle/000001.json`` -> ``procedural/bottle/000001`` (see :func:`grasp_path`)."""
    parts = path.with_suffix("").parts
    if "grasps" not in parts:
        return None
    k = len(parts) - 1 - parts[::-1].index("grasps")
    return "/".join(parts[k + 1:]) or None


def replan_hint(path: Path, object_id: str | None = None) -> str:
    oid = object_id or _object_id_of(path)
    cmd = f"obman-gen grasps --object {oid}" if oid else "obman-gen grasps"
    return f"re-plan that object: `{cmd}` (with the same --config/--set)"


def _malformed(doc: Any) -> str | None:
    """What is wrong with a parsed grasp file's structure, or None. Checks what readers index."""
    if not isinstance(doc, dict):
        return f"holds a JSON {type(doc).__name__}, not an object"
    if doc.get("format") != FORMAT:
        return f"format is {doc.get('format')!r}, not {FORMAT!r}"
    for key in ("hand", "object_mesh"):
        if not isinstance(doc.get(key), dict):
            return f"{key!r} is missing or not an object"
    grasps = doc.get("grasps")
    if not isinstance(grasps, list):
        return "'grasps' is missing or not a list"
    for k, g in enumerate(grasps):
        if not isinstance(g, dict):
            return f"grasp {k} is not an object"
        for key, n, bound in (("mano_pose", 48, MAX_ABS_POSE), ("mano_trans", 3, MAX_ABS_TRANS_M)):
            v = g.get(key)
            if not (isinstance(v, list) and len(v) == n and all(_number(x, bound) for x in v)):
                return f"grasp {k}: {key!r} is not a list of {n} finite numbers within +-{bound:g}"
        if not _number(g.get("epsilon"), 1e6):
            return f"grasp {k}: 'epsilon' is not a finite number"
        b = g.get("betas")  # absent: the mean hand (a file from before hand shapes)
        if b is not None and not (isinstance(b, list) and len(b) == 10
                                  and all(isinstance(x, (int, float)) and abs(x) <= MAX_ABS_BETA for x in b)):
            return f"grasp {k}: 'betas' is not a list of 10 numbers within +-{MAX_ABS_BETA:g}"
        for key, valid in (("grasp_type", GRASP_TYPES), ("thumb", THUMB_POSITIONS)):
            if key in g and g[key] not in valid:  # absent: a file from before the labels
                return f"grasp {k}: {key!r} is {g[key]!r}, not one of {list(valid)}"
    return None


def grasp_labels(grasp: dict[str, Any]) -> tuple[str, str]:
    """A grasp's ``(grasp_type, thumb)`` (grasp_planner.grasp_type); ``"unknown"`` for each in a file
    written before the labels (the format is unchanged otherwise, so such files stay compatible)."""
    return str(grasp.get("grasp_type", UNKNOWN)), str(grasp.get("thumb", UNKNOWN))


def read_grasp_file(path: str | os.PathLike, object_id: str | None = None) -> dict[str, Any]:
    """The parsed grasp file. :class:`GraspFileError` if missing; :class:`GraspFileDamaged`
    (naming the file and the command that re-plans ``object_id``) if truncated, malformed, not what
    its own checksum says, or (``object_id`` given) another object's."""
    path = Path(path)
    try:
        data = Confined(path.parent).read(path, MAX_GRASP_FILE_BYTES)
    except FileNotFoundError:
        raise GraspFileError(f"{path}: grasp file not found; run `obman-gen grasps` (or `make grasps`) first") from None
    except UnsafePathError as exc:
        raise GraspFileDamaged(f"{exc}; {replan_hint(path, object_id)}") from None
    except OSError as exc:
        raise GraspFileDamaged(f"{path}: unreadable grasp file ({exc}); {replan_hint(path, object_id)}") from None
    try:
        doc = json.loads(data)
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise GraspFileDamaged(f"{path}: damaged grasp file (truncated or not JSON: {type(exc).__name__}: {exc}); "
                               f"{replan_hint(path, object_id)}") from None
    problem = seal_problem(doc) or _malformed(doc)
    held = doc.get("object_id") if isinstance(doc, dict) else None
    if not problem and object_id is not None and held is not None and held != object_id:
        problem = f"it holds the grasps of {held!r}, not of {object_id!r} (files moved or swapped)"
    if problem:
        raise GraspFileDamaged(f"{path}: not a valid {FORMAT!r} file ({problem}); {replan_hint(path, object_id)}")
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
