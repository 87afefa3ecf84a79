"""The planner's mesh queries (validated, mesh first) and the penetration depth.

Units: everything in metres (the meshes' own units; the project uses metres). The queries are
those of :mod:`obman_gen.geometry.distance` behind the planner's argument checks:

* :func:`mesh_contains` -- the deterministic ray-parity vote
  (:func:`obman_gen.geometry.distance.inside`), for a closed (watertight) mesh.
* :func:`surface_distance` -- exact unsigned distance to the triangles
  (:func:`obman_gen.geometry.distance.unsigned_distance`).
* :func:`penetration_depth` -- the ObMan metric (Hasson et al., CVPR 2019,
  "Penetration depth"): the maximum distance to the object's surface over the
  hand vertices inside the object, 0 when no vertex is inside (positive: a depth).
* :func:`close_holes` -- caps the boundary loops of an open mesh (MANO's wrist
  opening) with a fan around each loop's centroid, so that parity tests on the
  hand are meaningful (used by the intersection volume).
"""
from __future__ import annotations

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from obman_gen.geometry.distance import inside, max_unsigned_distance, unsigned_distance

__all__ = [
    "as_mesh_arrays",
    "make_trimesh",
    "mesh_contains",
    "surface_distance",
    "penetration_depth",
    "close_holes",
]


def as_mesh_arrays(verts, faces, name: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Validate and convert a triangle mesh to ``(V,3) float64``, ``(F,3) int64``."""
    v = np.asarray(verts, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise ValueError(f"{name} vertices must be a non-empty (V,3) array, got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise ValueError(f"{name} faces must be a non-empty (F,3) array, got shape {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.equal(np.mod(f, 1), 0)):
            raise ValueError(f"{name} faces must hold integer vertex indices")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise ValueError(f"{name} faces index vertices outside [0, {len(v)})")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} vertices contain NaN or inf")
    return v, f


def _as_points(points) -> np.ndarray:
    q = np.asarray(points, dtype=np.float64)
    if q.ndim == 1 and q.shape == (3,):
        q = q[None]
    if q.ndim != 2 or q.shape[1] != 3:
        raise ValueError(f"points must be (N,3), got shape {q.shape}")
    return q


def make_trimesh(verts, faces) -> trimesh.Trimesh:
    """A ``trimesh.Trimesh`` kept exactly as given (``process=False``: no merging or reordering)."""
    return trimesh.Trimesh(vertices=verts, faces=faces, process=False, validate=False)


def mesh_contains(verts, faces, points, n_rays: int = 3) -> np.ndarray:
    """Which ``points`` lie inside the closed triangle mesh ``(verts, faces)``.

    Ray parity along ``n_rays`` (odd, default 3, at most 5) fixed directions,
    majority vote (:func:`obman_gen.geometry.distance.inside_trimesh`). Points outside
    the mesh's bounding box are outside without a ray test. The mesh must be closed
    (watertight) for the answer to mean anything; orientation of the faces does not
    matter. Returns a ``(N,)`` bool array.
    """
    v, f = as_mesh_arrays(verts, faces)
    return inside(_as_points(points), v, f, n_rays=n_rays)


def surface_distance(verts, faces, points) -> np.ndarray:
    """Exact unsigned distance (metres, ``(N,)``) from each point ``(N,3)`` to the triangle surface."""
    v, f = as_mesh_arrays(verts, faces)
    q = _as_points(points)
    if len(q) == 0:
        return np.zeros(0)
    return unsigned_distance(q, v, f)


def penetration_depth(hand_verts, hand_faces, obj_verts, obj_faces) -> float:
    """Penetration depth (metres, >= 0) of the hand into the object.

    Protocol (ObMan, Hasson et al. 2019, "Penetration depth"): the hand vertices
    inside the object -- ray-parity vote on the object mesh, which must be
    watertight -- and the maximum over them of the exact distance to the object
    surface; 0.0 when no hand vertex is inside. Only vertices are tested, so an
    object edge poking between hand vertices is not seen (the metric's definition).

    ``hand_faces`` is not used by the metric; it is only validated (shape, index
    range) so that a mismatched hand mesh fails loudly.
    """
    hv, _hf = as_mesh_arrays(hand_verts, hand_faces, "hand")
    ov, of = as_mesh_arrays(obj_verts, obj_faces, "object")
    hit = inside(hv, ov, of)
    if not hit.any():
        return 0.0
    return max_unsigned_distance(hv[hit], ov, of)


# ---------------------------------------------------------------------------
# Hole capping


def boundary_edges(faces) -> np.ndarray:
    """Directed edges ``(a, b)`` (as they appear in their face) used by exactly one face."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    und = np.sort(e, axis=1)
    _u, inv, cnt = np.unique(und, axis=0, return_inverse=True, return_counts=True)
    return e[cnt[inv.ravel()] == 1]


def close_holes(verts, faces) -> tuple[np.ndarray, np.ndarray]:
    """Cap every boundary loop with a triangle fan around the loop's centroid.

    Returns ``(verts', faces')`` with one new vertex per loop appended (the
    input is returned unchanged when the mesh has no boundary). Each boundary
    edge ``a->b`` gets the cap face ``(b, a, centroid)``, so caps follow the
    mesh's orientation. Meant for nearly planar openings such as MANO's wrist;
    a fan over a strongly non-planar loop may self-intersect.
    """
    v, f = as_mesh_arrays(verts, faces)
    be = boundary_edges(f)
    if len(be) == 0:
        return v, f
    nv = len(v)
    g = coo_matrix((np.ones(len(be)), (be[:, 0], be[:, 1])), shape=(nv, nv))
    _n, label = connected_components(g, directed=False)
    comp = label[be[:, 0]]
    loops = np.unique(comp)
    new_v = []
    new_f = []
    for k, c in enumerate(loops):
        edges = be[comp == c]
        ids = np.unique(edges)
        new_v.append(v[ids].mean(axis=0))
        ci = nv + k
        new_f.append(np.column_stack([edges[:, 1], edges[:, 0], np.full(len(edges), ci)]))
    return np.vstack([v, np.asarray(new_v)]), np.vstack([f] + new_f)
