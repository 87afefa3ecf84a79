"""Contact zones: hand regions that touch objects across many grasps (the paper's Fig. 4).

For each hand vertex, the share of grasps in which it lies within ``radius`` of
the object; vertices above ``threshold`` are split into connected regions over
the mesh. ObMan finds 6 (the five fingertips and part of the palm); the
reference model's attraction loss pulls these regions onto the object.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import connected_components

from grasp_planner.grasp_file import hand_record
from grasp_planner.object_field import ObjectField
from obman_gen.atomic import write_json
from obman_gen.hand.model import HandModel

#: metres: a hand vertex this close to the object (either side of its surface) touches it (the paper's 3 mm)
ZONE_RADIUS_M = 0.003
#: a vertex in contact in more than this share of the grasps belongs to a zone (the paper's 8%)
ZONE_SHARE = 0.08


def vertex_contact_share(model: HandModel, grasps: Iterable[tuple[np.ndarray, np.ndarray, ObjectField]],
                         radius: float = ZONE_RADIUS_M) -> tuple[np.ndarray, int]:
    """(V,) share of grasps where each vertex is within ``radius`` of the object, and the grasp count.

    ``grasps`` yields (mano_pose (48,), mano_trans (3,), object field) in the object frame.
    """
    hits = np.zeros(model.n_verts)
    n = 0
    for pose, trans, fld in grasps:
        verts = model.forward(pose=np.asarray(pose)[None], trans=np.asarray(trans)[None]).verts[0]
        hits += np.abs(fld.signed_distance(verts)) < radius
        n += 1
    return hits / max(n, 1), n


def zones_from_share(model: HandModel, share: np.ndarray, threshold: float = ZONE_SHARE,
                     min_size: int = 3) -> list[np.ndarray]:
    """Connected regions (vertex id arrays, largest first) of vertices with share > threshold."""
    sel = share > threshold
    f = model.faces
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    edges = edges[sel[edges[:, 0]] & sel[edges[:, 1]]]
    V = model.n_verts
    adj = scipy.sparse.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(V, V))
    _, labels = connected_components(adj, directed=False)
    zones = [np.flatnonzero(sel & (labels == lab)) for lab in np.unique(labels[sel])]
    zones = [z for z in zones if len(z) >= min_size]
    return sorted(zones, key=len, reverse=True)


def zone_name(model: HandModel, zone: np.ndarray) -> str:
    """The hand part most of the zone lies on, e.g. 'index3' (fingertip) or 'wrist' (palm)."""
    parts = model.part_labels[zone]
    name = model.joint_names[int(np.bincount(parts, minlength=16).argmax())]
    return "palm" if name == "wrist" else name


def write_contact_zones(path: str | os.PathLike, model: HandModel, share: np.ndarray, n_grasps: int,
                        zones: list[np.ndarray], radius: float, threshold: float) -> dict[str, Any]:
    doc = {
        "hand": hand_record(model), "n_grasps": n_grasps, "radius_m": radius, "threshold": threshold,
        "n_zones": len(zones),
        "zones": [{"name": zone_name(model, z), "vertex_ids": [int(i) for i in z]} for z in zones],
        "vertex_share": [round(float(s), 5) for s in share],
    }
    write_json(path, doc, indent=1)
    return doc


def read_contact_zones(path: str | os.PathLike) -> dict[str, Any]:
    import json

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no contact zones; run `obman-gen contact-zones` after `obman-gen grasps`")
    return json.loads(p.read_text())
