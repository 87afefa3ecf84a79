"""Per-object grasp files (``manifests/grasps/<object_id>.json``) and their compatibility checks.

A file records the hand model (source, side, checksum) and the object mesh
(checksum, scale) it was planned for; later stages refuse a grasp planned for a
different hand or mesh, since the MANO pose would no longer touch the object.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from obman_gen.atomic import write_json
from obman_gen.hand.model import HandModel

FORMAT = "obman-gen grasps v1"


class GraspFileError(ValueError):
    """A grasp file is missing, unreadable, or was planned for another hand or mesh."""


def grasp_path(grasps_dir: str | os.PathLike, object_id: str) -> Path:
    """``<grasps_dir>/<object_id>.json``; ids contain '/', which become sub-folders."""
    return Path(grasps_dir) / f"{object_id}.json"


def hand_record(model: HandModel) -> dict[str, Any]:
    return {"source": model.source, "side": model.side, "sha256": model.sha256,
            "file": Path(model.path).name, "tip_convention": model.tip_convention}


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
    if h.get("sha256") != model.sha256 or h.get("side") != model.side:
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
