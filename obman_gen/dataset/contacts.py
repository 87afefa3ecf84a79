"""Hand–object contact maps: exact point-to-mesh distances between the posed hand and object.

Every function is pure numpy (plus scipy's KD-tree for pruning), array in, array out. Points
and vertices are metres in one frame (the samples use the Blender camera frame). Distances are
exact Euclidean distances to the closest point of the triangle surface (not to the vertices);
the sign is the generalised winding number's (Jacobson et al. 2013): negative inside, which is
exact for closed meshes and degrades gracefully for open ones (MANO is open at the wrist).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: A hand vertex is in contact when its signed distance to the object is below this (m).
CONTACT_THRESHOLD_M = 0.002
_PAIR_CHUNK = 1 << 20  # point–triangle pairs per vectorised block (memory bound: ~100 MB)


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", x, y)


def closest_point_weights(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weights (v, w), each (N,), of the closest point ``a + v (b − a) + w (c − a)`` of triangle
    (a_i, b_i, c_i) to point p_i (all (N,3)); Ericson, Real-Time Collision Detection 5.1.5: the
    Voronoi region of the point decides vertex, edge or face."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        s = va + vb + vc
        s = np.where(s != 0, s, 1.0)
        v, w = vb / s, vc / s  # inside the face
        e_bc, e_ac, e_ab = (d4 - d3) + (d5 - d6), d2 - d6, d1 - d3
        t_bc = (d4 - d3) / np.where(e_bc != 0, e_bc, 1.0)
        t_ac = d2 / np.where(e_ac != 0, e_ac, 1.0)
        t_ab = d1 / np.where(e_ab != 0, e_ab, 1.0)
    # Later regions win: edges over the face, vertices over the edges (Ericson's tests, reversed).
    zero, one = np.zeros_like(v), np.ones_like(v)
    for on, vv, ww in (((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), 1 - t_bc, t_bc),
                       ((vb <= 0) & (d2 >= 0) & (d6 <= 0), zero, t_ac),
                       ((vc <= 0) & (d1 >= 0) & (d3 <= 0), t_ab, zero),
                       ((d6 >= 0) & (d5 <= d6), zero, one),
                       ((d3 >= 0) & (d4 <= d3), one, zero),
                       ((d1 <= 0) & (d2 <= 0), zero, zero)):
        v, w = np.where(on, vv, v), np.where(on, ww, w)
    return v, w


def point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(N,) exact distance of point p_i to triangle (a_i, b_i, c_i), all (N,3)."""
    v, w = closest_point_weights(p, a, b, c)
    return np.linalg.norm(p - a - (b - a) * v[:, None] - (c - a) * w[:, None], axis=1)


def unsigned_distance(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(P,) exact distance (m) of each point to the triangle mesh (verts (V,3), faces (F,3)).

    Pruning is conservative: a triangle whose bounding ball (about its centroid) lies farther
    than the point's nearest mesh vertex is skipped; every other one is measured exactly.
    """
    points = np.asarray(points, np.float64)
    v = np.asarray(verts, np.float64)
    tri = v[np.asarray(faces, np.int64)]  # (F,3,3)
    cen = tri.mean(axis=1)
    rad = np.linalg.norm(tri - cen[:, None], axis=2).max(axis=1)
    best = cKDTree(v).query(points)[0]  # the nearest vertex bounds the distance from above
    step = max(1, _PAIR_CHUNK // max(len(tri), 1))
    for s in range(0, len(points), step):
        p = points[s:s + step]
        lower = np.sqrt(((p[:, None, :] - cen[None]) ** 2).sum(-1)) - rad[None]  # (p,F)
        pi, ti = np.nonzero(lower <= best[s:s + step, None] + 1e-12)
        d = point_triangle_distance(p[pi], tri[ti, 0], tri[ti, 1], tri[ti, 2])
        np.minimum.at(best, s + pi, d)
    return best


def winding_number(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(P,) generalised winding number of the mesh at each point: 1 inside, 0 outside a closed
    mesh whose faces wind counter-clockwise seen from outside (Van Oosterom–Strackee solid angles)."""
    points = np.asarray(points, np.float64)
    tri = np.asarray(verts, np.float64)[np.asarray(faces, np.int64)]
    T = [[tri[None, :, k, i] for i in range(3)] for k in range(3)]  # corner k, axis i: (1,F)
    out = np.empty(len(points))
    step = max(1, _PAIR_CHUNK // max(len(tri), 1))
    for s in range(0, len(points), step):
        p = points[s:s + step]
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = ([T[k][i] - p[:, i:i + 1] for i in range(3)] for k in range(3))
        la, lb, lc = np.sqrt(ax * ax + ay * ay + az * az), np.sqrt(bx * bx + by * by + bz * bz), \
            np.sqrt(cx * cx + cy * cy + cz * cz)
        det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
        den = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (ax * cx + ay * cy + az * cz) * lb
               + (bx * cx + by * cy + bz * cz) * la)
        out[s:s + step] = np.arctan2(det, den).sum(axis=1) / (2 * np.pi)
    return out


def signed_distance(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(P,) exact distance (m) to the mesh surface, negative inside (winding number > 1/2)."""
    d = unsigned_distance(points, verts, faces)
    return np.where(winding_number(points, verts, faces) > 0.5, -d, d)


def contact_maps(hand_verts: np.ndarray, hand_faces: np.ndarray, obj_verts: np.ndarray, obj_faces: np.ndarray,
                 obj_points: np.ndarray) -> dict[str, np.ndarray]:
    """The sample's contact annotations (all in the frame of the inputs, metres):

    ``hand_obj_dist`` float32 (V,): each hand vertex's signed distance to the object surface;
    ``hand_contact`` bool (V,): ``hand_obj_dist < CONTACT_THRESHOLD_M``;
    ``obj_points_hand_dist`` float32 (P,): each object surface point's signed distance to the
    hand surface (``obj_points`` in ``surface_points.pkl`` order, posed like the object).
    """
    hd = signed_distance(hand_verts, obj_verts, obj_faces)
    od = signed_distance(obj_points, hand_verts, hand_faces)
    return {"hand_obj_dist": hd.astype(np.float32), "hand_contact": hd < CONTACT_THRESHOLD_M,
            "obj_points_hand_dist": od.astype(np.float32)}
