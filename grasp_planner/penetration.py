"""Mesh queries (inside test, distance to the surface) and the penetration depth.

Units: everything in metres (the meshes' own units; the project uses metres).

* :func:`mesh_contains` -- ray-parity inside test with several fixed ray
  directions voting (majority). Each ray counts its crossings of the surface
  (trimesh's ray intersector: Embree through ``embreex`` when installed, else
  trimesh's pure-numpy one); an odd count means inside. A single ray can be
  fooled when it grazes an edge or a vertex; the vote across non-parallel
  directions makes that negligible and, unlike ``trimesh.Trimesh.contains``
  (which falls back to a *random* direction), the answer is deterministic.
  Valid for a closed (watertight) mesh; points on the surface are undefined.
* :func:`surface_distance` -- exact unsigned distance to the triangles
  (closest point on each candidate triangle, candidates pruned with k-d trees).
* :func:`signed_distance` -- ``surface_distance`` with the sign of trimesh's
  convention: positive inside, negative outside.
* :func:`penetration_depth` -- the ObMan metric (Hasson et al., CVPR 2019,
  "Penetration depth"): the maximum distance to the object's surface over the
  hand vertices inside the object, 0 when no vertex is inside.
* :func:`close_holes` -- caps the boundary loops of an open mesh (MANO's wrist
  opening) with a fan around each loop's centroid, so that parity tests on the
  hand are meaningful (used by the intersection volume).
"""
from __future__ import annotations

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from obman_gen.dataset.contacts import point_triangle_distance
from obman_gen.spatial import ball_pairs

__all__ = [
    "RAY_DIRECTIONS",
    "as_mesh_arrays",
    "make_trimesh",
    "mesh_contains",
    "surface_distance",
    "max_surface_distance",
    "signed_distance",
    "penetration_depth",
    "close_holes",
]

#: Fixed, mutually non-parallel ray directions for the parity vote (unit length,
#: deliberately not aligned with axes or with each other's simple combinations so
#: that axis-aligned meshes and voxel grids do not put rays through edges).
RAY_DIRECTIONS = np.array(
    [
        [0.4395064455, 0.617598629942, 0.652231566745],
        [-0.7269531718, 0.1853930211, -0.6610472153],
        [0.2291805426, -0.8712352939, 0.4341232154],
        [-0.5511651420, -0.5039017560, 0.6650040750],
        [0.8307561750, -0.2349152400, -0.5046823150],
    ]
)
RAY_DIRECTIONS = RAY_DIRECTIONS / np.linalg.norm(RAY_DIRECTIONS, axis=1, keepdims=True)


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


def _mesh_contains_trimesh(mesh: trimesh.Trimesh, points: np.ndarray, n_rays: int = 3) -> np.ndarray:
    if n_rays < 1 or n_rays > len(RAY_DIRECTIONS) or n_rays % 2 == 0:
        raise ValueError(f"n_rays must be odd and in [1, {len(RAY_DIRECTIONS)}], got {n_rays}")
    out = np.zeros(len(points), dtype=bool)
    if len(points) == 0:
        return out
    lo, hi = mesh.bounds
    in_box = np.all((points >= lo) & (points <= hi), axis=1)
    idx = np.flatnonzero(in_box)
    if len(idx) == 0:
        return out
    q = points[idx]
    m = len(q)
    origins = np.tile(q, (n_rays, 1))
    dirs = np.repeat(RAY_DIRECTIONS[:n_rays], m, axis=0)
    _tri, ray = mesh.ray.intersects_id(origins, dirs, multiple_hits=True, max_hits=1000)
    hits = np.bincount(np.asarray(ray, dtype=np.int64), minlength=n_rays * m).reshape(n_rays, m)
    votes = (hits % 2 == 1).sum(axis=0)
    out[idx] = votes * 2 > n_rays
    return out


def mesh_contains(verts, faces, points, n_rays: int = 3) -> np.ndarray:
    """Which ``points`` lie inside the closed triangle mesh ``(verts, faces)``.

    Ray parity along ``n_rays`` (odd, default 3, at most 5) fixed directions,
    majority vote. Points outside the mesh's bounding box are outside without a
    ray test. The mesh must be closed (watertight) for the answer to mean
    anything; orientation of the faces does not matter. Returns a ``(N,)`` bool array.
    """
    v, f = as_mesh_arrays(verts, faces)
    q = _as_points(points)
    return _mesh_contains_trimesh(make_trimesh(v, f), q, n_rays=n_rays)


# ---------------------------------------------------------------------------
# Distance to the surface


def _pair_distances(q, tris, pi, ti, best):
    """Lower ``best[pi]`` with the distances from ``q[pi]`` to triangles ``tris[ti]``."""
    if len(pi) == 0:
        return
    chunk = 200_000
    for s in range(0, len(pi), chunk):
        pp = pi[s : s + chunk]
        tt = ti[s : s + chunk]
        d = point_triangle_distance(q[pp], tris[tt, 0], tris[tt, 1], tris[tt, 2])
        np.minimum.at(best, pp, d)


def surface_distance(verts, faces, points) -> np.ndarray:
    """Exact unsigned distance (metres) from each point to the triangle surface.

    The nearest vertex or centroid gives an upper bound ``u`` per point; only triangles whose
    bounding sphere (centroid, max corner distance) comes within ``u`` are
    evaluated exactly. Triangles much larger than the typical one stay out of the ball
    query (they would widen every query's radius) and are pruned by their spheres directly.
    """
    v, f = as_mesh_arrays(verts, faces)
    q = _as_points(points)
    if len(q) == 0:
        return np.zeros(0)
    geo = _TriangleSet(v, f)
    return geo.distances(q, geo.upper_bounds(q))


class _TriangleSet:
    """Per-triangle data for distance queries (corners, centroids, bounding radii, k-d trees)."""

    def __init__(self, v: np.ndarray, f: np.ndarray):
        self.tris = v[f]  # (F,3,3)
        self.cen = self.tris.mean(axis=1)
        self.rad = np.linalg.norm(self.tris - self.cen[:, None, :], axis=2).max(axis=1)
        self.vtree = cKDTree(v[np.unique(f)])
        self.ctree = cKDTree(self.cen)
        self.big_thr = 4.0 * float(np.median(self.rad)) + 1e-12
        self.big = np.flatnonzero(self.rad > self.big_thr)
        self.small = np.flatnonzero(self.rad <= self.big_thr)
        self.stree = cKDTree(self.cen[self.small]) if len(self.small) else None

    def upper_bounds(self, q: np.ndarray) -> np.ndarray:
        """Distance to the nearest vertex or centroid: an upper bound on the surface distance."""
        dv, _ = self.vtree.query(q)
        dc, _ = self.ctree.query(q)
        return np.minimum(dv, dc).astype(np.float64)

    def distances(self, q: np.ndarray, ub: np.ndarray) -> np.ndarray:
        return _exact_distances(self, q, ub)


def _exact_distances(geo: "_TriangleSet", q: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """Exact distances given upper bounds ``ub`` (a triangle farther than ``ub`` cannot win)."""
    n = len(q)
    tris, cen, rad = geo.tris, geo.cen, geo.rad
    best = ub.copy()
    big_thr = geo.big_thr
    big, small = geo.big, geo.small
    if len(big):
        # Big triangles are not in the ball query's tree; their bounding spheres still prune them.
        for s in range(0, n, 4096):
            gap = np.linalg.norm(q[s:s + 4096, None] - cen[big][None], axis=2) - rad[big][None]
            pi, bj = np.nonzero(gap <= best[s:s + 4096, None])
            _pair_distances(q, tris, pi + s, big[bj], best)
    if len(small):
        pi, local = ball_pairs(geo.stree, q, best + big_thr)
        if len(pi):
            ti = small[local]
            # exact bounding-sphere prune
            keep = np.linalg.norm(q[pi] - cen[ti], axis=1) - rad[ti] <= best[pi]
            _pair_distances(q, tris, pi[keep], ti[keep], best)
    return best


def signed_distance(verts, faces, points, n_rays: int = 3) -> np.ndarray:
    """Signed distance (metres) to a closed mesh: positive inside, negative outside (trimesh's sign)."""
    v, f = as_mesh_arrays(verts, faces)
    q = _as_points(points)
    d = surface_distance(v, f, q)
    inside = _mesh_contains_trimesh(make_trimesh(v, f), q, n_rays=n_rays)
    return np.where(inside, d, -d)


def penetration_depth(hand_verts, hand_faces, obj_verts, obj_faces) -> float:
    """Penetration depth (metres) of the hand into the object.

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
    inside = _mesh_contains_trimesh(make_trimesh(ov, of), hv)
    if not inside.any():
        return 0.0
    return max_surface_distance(ov, of, hv[inside])


def max_surface_distance(verts, faces, points, batch: int = 16) -> float:
    """``surface_distance(verts, faces, points).max()`` without evaluating every point exactly.

    Points are taken in decreasing order of their upper bound (nearest vertex or
    centroid); once the next upper bound is no larger than the best exact
    distance found so far, no remaining point can exceed it.
    """
    v, f = as_mesh_arrays(verts, faces)
    q = _as_points(points)
    if len(q) == 0:
        return 0.0
    geo = _TriangleSet(v, f)
    ub = geo.upper_bounds(q)
    order = np.argsort(-ub, kind="stable")
    best = 0.0
    for s in range(0, len(order), batch):
        idx = order[s : s + batch]
        if ub[idx[0]] <= best:
            break
        best = max(best, float(geo.distances(q[idx], ub[idx]).max()))
    return best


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
