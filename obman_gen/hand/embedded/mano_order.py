"""Put the embedded hand's vertices in an order MANO tools accept.

manopth, smplx and the ObMan ground truth hard-code MANO's vertex count (778) and read
the five fingertip keypoints from fixed vertex ids. The embedded hand has 778 vertices
(:func:`.surface.extract_mesh`), and this permutation moves each fingertip vertex to
manopth's id and the tip's nearest neighbours to the ids the other conventions use for
the same fingertip, so every tool's fingertips land on ours (within a few mm).
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
import scipy.sparse

from obman_gen.geometry.meshing import edge_faces, split_edges

from ..schema import (FINGERS, MANO_TIP_IDS_MANOPTH, MANO_TIP_IDS_MANOPTH_LEFT, MANO_TIP_IDS_OBMAN,
                      MANO_TIP_IDS_SMPLX)

N_MANO_VERTS = 778
#: How far (m) from the fingertip vertex the other conventions' tip vertices lie: any two
#: conventions' tips are then within 3 mm of each other.
TIP_NEIGHBOUR_DIST = 0.0015
#: The conventions whose ids get a vertex on the fingertip; the first is the keypoint of the right hand.
CONVENTIONS = (MANO_TIP_IDS_MANOPTH, MANO_TIP_IDS_MANOPTH_LEFT, MANO_TIP_IDS_SMPLX, MANO_TIP_IDS_OBMAN)


def tip_slots() -> dict[str, list[int]]:
    """Per finger, the vertex ids the known conventions read for that fingertip; manopth's first."""
    out = {}
    for finger in FINGERS:
        ids: list[int] = []
        for conv in CONVENTIONS:
            if conv[finger] not in ids:
                ids.append(conv[finger])
        out[finger] = ids
    return out


def n_tip_neighbours() -> int:
    """Vertices :func:`refine_tips` adds: one per extra convention id per finger."""
    return sum(len(ids) - 1 for ids in tip_slots().values())


def refine_tips(v: np.ndarray, f: np.ndarray, tip_points: dict[str, np.ndarray],
                project: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """Add, next to each fingertip vertex, the vertices other conventions read as that tip.

    The fingertip vertex is the one nearest ``tip_points[finger]`` (m). Its shortest incident
    edges (as many as the finger has extra ids in :func:`tip_slots`) are split
    ``TIP_NEIGHBOUR_DIST`` from it and the new vertices projected onto the skin, so the other
    conventions' tip ids end up ~1.5 mm from manopth's (the mesh's edges there are 5-7 mm).

    Returns (v', f') with ``n_tip_neighbours()`` more vertices, still closed, and the fingertip
    vertex ids (a new vertex can lie nearer the tip point than the original tip vertex, so the
    tips are fixed here, not searched again).
    """
    n_original = len(v)
    tips = {}
    for finger, slots in tip_slots().items():
        tip = tips[finger] = int(np.argmin(np.linalg.norm(v - tip_points[finger], axis=1)))
        for _ in range(len(slots) - 1):
            edges, ef = edge_faces(f)
            # edges to original vertices only, so the second new vertex is not crammed in the first's edge
            inc = np.flatnonzero((edges == tip).any(axis=1) & (edges.max(axis=1) < n_original))
            length = np.linalg.norm(v[edges[inc, 0]] - v[edges[inc, 1]], axis=1)
            e = int(inc[np.argmin(length)])
            frac = min(0.5, TIP_NEIGHBOUR_DIST / float(length.min()))
            at = np.array([frac if edges[e, 0] == tip else 1.0 - frac])
            n = len(v)
            v, f = split_edges(v, f, edges, ef, [e], at=at)
            v[n:] = project(v[n:])
    return v, f, tips


def mano_permutation(verts: np.ndarray, tips: dict[str, int], part: np.ndarray) -> np.ndarray:
    """(V,) new -> old vertex index: tips (and their nearest same-part neighbours) at MANO's ids.

    Args:
        verts: (778,3) rest vertices, m.
        tips: finger -> current fingertip vertex id.
        part: (V,) dominant joint per vertex; a tip's neighbours are taken from its own part.
    """
    if len(verts) != N_MANO_VERTS:
        raise ValueError(f"the hand has {len(verts)} vertices, MANO tools need {N_MANO_VERTS}")
    perm = np.full(len(verts), -1, dtype=np.int64)
    taken = np.zeros(len(verts), bool)
    for finger, slots in tip_slots().items():
        tip = tips[finger]
        same = np.flatnonzero((part == part[tip]) & ~taken)
        near = same[np.argsort(np.linalg.norm(verts[same] - verts[tip], axis=1), kind="stable")]
        near = [tip] + [int(i) for i in near if i != tip]
        for slot, old in zip(slots, near):
            perm[slot] = old
            taken[old] = True
    perm[perm < 0] = np.flatnonzero(~taken)  # everything else keeps its relative order
    return perm


def reorder_vertices(model: dict[str, Any], perm: np.ndarray) -> dict[str, Any]:
    """Apply a new -> old vertex permutation to every vertex-indexed array of a model dict."""
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    out = dict(model)
    for key in ("v_template", "weights", "shapedirs", "posedirs"):
        out[key] = np.ascontiguousarray(np.asarray(model[key])[perm])
    jreg = model["J_regressor"]
    jreg = jreg.toarray() if scipy.sparse.issparse(jreg) else np.asarray(jreg)
    out["J_regressor"] = np.ascontiguousarray(jreg[:, perm])
    out["f"] = inv[np.asarray(model["f"])]  # faces keep their order, so ft (UVs) stays valid
    out["tip_vertex_ids"] = {k: int(inv[v]) for k, v in model["tip_vertex_ids"].items()}
    return out
