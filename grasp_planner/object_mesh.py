"""The object mesh the planner works on: cleaned of degenerate faces, checked for size.

Real meshes (scans, hole-filled exports) carry zero-area faces and vertices whose face
normals cancel. The distance field drops their undefined normals; here the faces go
too when that keeps the surface closed (a zero-area face inside a closed surface adds
nothing to it). Objects wider than the hand opens are refused with the limit stated.
"""
from __future__ import annotations

import numpy as np
import trimesh

from obman_gen.hand.model import HandModel


class ObjectNotPlannable(ValueError):
    """An object the planner refuses; the message is the reason recorded in failed.jsonl."""


def clean_for_planning(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, list[str]]:
    """A copy of ``mesh`` (V,3 metres, F,3) without zero-area faces and duplicate vertices.

    Faces are removed only if the result is still watertight; otherwise the mesh is
    kept as it is (its degenerate faces are harmless to the field, which ignores them).
    Returns (mesh, notes of what changed).
    """
    notes: list[str] = []
    out = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), process=False)
    out.metadata = dict(mesh.metadata or {})
    keep = out.nondegenerate_faces(height=1e-9)
    if not keep.all():
        trial = out.copy()
        trial.update_faces(keep)
        trial.merge_vertices()
        trial.remove_unreferenced_vertices()
        if trial.is_watertight and trial.is_winding_consistent:
            notes.append(f"removed {int((~keep).sum())} zero-area faces")
            trial.metadata = out.metadata
            out = trial
        else:
            notes.append(f"kept {int((~keep).sum())} zero-area faces (removing them opens the surface)")
    return out, notes


def hand_span(model: HandModel) -> float:
    """The widest the hand opens (m): thumb-tip to farthest fingertip distance, flat pose."""
    v = model.forward(pose=np.zeros((1, 48))).verts[0]
    tips = model.tip_vertex_ids
    thumb = v[tips["thumb"]]
    return float(max(np.linalg.norm(v[i] - thumb) for name, i in tips.items() if name != "thumb"))


def check_size(mesh: trimesh.Trimesh, max_width: float) -> None:
    """Refuse an object whose smallest extent (m) exceeds ``max_width`` (m): no grasp can span it."""
    width = float(np.min(mesh.extents))
    if max_width > 0 and width > max_width:
        raise ObjectNotPlannable(
            f"too large: smallest extent {1e3 * width:.1f} mm exceeds the hand's span {1e3 * max_width:.1f} mm "
            f"(thumb tip to farthest fingertip, flat hand); scale the object down (per-object scale) or raise "
            f"grasps.max_object_width_mm")
