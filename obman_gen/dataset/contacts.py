"""Hand–object contact maps: exact point-to-mesh distances between the posed hand and object.

Every function is pure numpy (plus scipy's KD-tree for pruning), array in, array out. Points
and vertices are metres in one frame (the samples use the Blender camera frame). Distances are
exact Euclidean distances to the closest point of the triangle surface (not to the vertices);
negative inside, the sign from the closest feature's angle-weighted pseudonormal (exact for the
closed meshes the objects are; MANO, open at the wrist, gets the side of its nearest surface).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from obman_gen.spatial import ball_pairs

#: A hand vertex is in contact when its signed distance to the object is below this (m).
CONTACT_THRESHOLD_M = 0.002
_PAIR_CHUNK = 1 << 20  # point–triangle pairs per vectorised block (memory bound: ~100 MB)


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", x, y)


# Closest-feature regions of a triangle (a, b, c), as closest_point_weights returns them.
FACE, EDGE_BC, EDGE_AC, EDGE_AB, VERT_C, VERT_B, VERT_A = range(7)


def closest_point_weights(p: np.ndarray, a: np.ndarray, b: np.ndarray,
                          c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weights (v, w), each (N,), of the closest point ``a + v (b − a) + w (c − a)`` of triangle
    (a_i, b_i, c_i) to point p_i (all (N,3)), and the (N,) region (FACE, EDGE_*, VERT_*) it lies in;
    Ericson, Real-Time Collision Detection 5.1.5: the Voronoi region of the point decides."""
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
    region = np.full(len(v), FACE, np.int8)
    # Later regions win: edges over the face, vertices over the edges (Ericson's tests, reversed).
    zero, one = np.zeros_like(v), np.ones_like(v)
    for code, on, vv, ww in ((EDGE_BC, (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), 1 - t_bc, t_bc),
                             (EDGE_AC, (vb <= 0) & (d2 >= 0) & (d6 <= 0), zero, t_ac),
                             (EDGE_AB, (vc <= 0) & (d1 >= 0) & (d3 <= 0), t_ab, zero),
                             (VERT_C, (d6 >= 0) & (d5 <= d6), zero, one),
                             (VERT_B, (d3 >= 0) & (d4 <= d3), one, zero),
                             (VERT_A, (d1 <= 0) & (d2 <= 0), zero, zero)):
        v, w = np.where(on, vv, v), np.where(on, ww, w)
        region[on] = code
    return v, w, region


def point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(N,) exact distance of point p_i to triangle (a_i, b_i, c_i), all (N,3)."""
    v, w, _ = closest_point_weights(p, a, b, c)
    return np.linalg.norm(p - a - (b - a) * v[:, None] - (c - a) * w[:, None], axis=1)


def _pairs_exact(points: np.ndarray, tri: np.ndarray, pi: np.ndarray, ti: np.ndarray,
                 best: tuple[np.ndarray, ...]) -> None:
    """Measure point–triangle pairs (pi, ti) exactly, in blocks, and keep each point's closest in
    ``best`` = (dist, triangle, region, closest point), updated in place. ``pi`` is non-decreasing."""
    dist, tri_of, region, closest = best
    for s in range(0, len(pi), _PAIR_CHUNK):
        p_, t_ = pi[s:s + _PAIR_CHUNK], ti[s:s + _PAIR_CHUNK]
        a, b, c = tri[t_, 0], tri[t_, 1], tri[t_, 2]
        v, w, reg = closest_point_weights(points[p_], a, b, c)
        q = a + (b - a) * v[:, None] + (c - a) * w[:, None]
        d = np.linalg.norm(points[p_] - q, axis=1)
        starts = np.flatnonzero(np.r_[True, p_[1:] != p_[:-1]])  # p_ runs are contiguous
        seg_min = np.minimum.reduceat(d, starts)
        owner = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, len(p_)]))
        hit = np.flatnonzero(d == seg_min[owner])
        first = hit[np.r_[True, owner[hit][1:] != owner[hit][:-1]]]  # the first minimum of each run
        k = p_[first]
        better = d[first] < dist[k]  # a point's pairs may straddle blocks or calls
        k, first = k[better], first[better]
        dist[k], tri_of[k], region[k], closest[k] = d[first], t_[first], reg[first], q[first]


def _closest(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per point: exact distance (P,), closest triangle (P,), its region (P,) and the closest point (P,3).

    Pruning is conservative. The triangles around each point's nearest vertex are measured first:
    their closest distance bounds the answer from above. A triangle whose bounding ball (about its
    centroid) lies farther than that bound is skipped; every other one is measured exactly. The
    ball queries go by classes of triangle radius, so one large triangle (a cap's fan) does not
    widen every point's query.
    """
    tri = verts[faces]  # (F,3,3)
    cen = tri.mean(axis=1)
    rad = np.linalg.norm(tri - cen[:, None], axis=2).max(axis=1)
    n = len(points)
    best = (np.full(n, np.inf), np.zeros(n, np.int64), np.zeros(n, np.int8), np.zeros((n, 3)))
    if n == 0 or len(faces) == 0:
        return best
    nearest = cKDTree(verts).query(points)[1]
    # the one-ring of every vertex, CSR: ring_faces[ring_start[v]:ring_start[v + 1]]
    corner_vert = faces.reshape(-1)
    order = np.argsort(corner_vert, kind="stable")
    ring_faces = order // 3
    ring_start = np.searchsorted(corner_vert[order], np.arange(len(verts) + 1))
    lo, counts = ring_start[nearest], ring_start[nearest + 1] - ring_start[nearest]
    pi = np.repeat(np.arange(n), counts)
    within = np.arange(len(pi)) - np.repeat(np.cumsum(counts) - counts, counts)  # 0, 1, ... per point
    ti = ring_faces[np.repeat(lo, counts) + within]
    _pairs_exact(points, tri, pi, ti, best)
    upper = best[0]
    # radius classes split at the 50th, 90th and 99th percentiles: the largest triangles on their own
    edges = np.unique(np.quantile(rad, [0.0, 0.5, 0.9, 0.99, 1.0]))
    cls = np.clip(np.searchsorted(edges, rad, side="left"), 1, len(edges) - 1)
    for k in np.unique(cls):
        members = np.flatnonzero(cls == k)
        pi, local = ball_pairs(cKDTree(cen[members]), points, upper + rad[members].max() + 1e-9)
        ti = members[local]
        keep = np.linalg.norm(points[pi] - cen[ti], axis=1) <= upper[pi] + rad[ti] + 1e-9
        _pairs_exact(points, tri, pi[keep], ti[keep], best)
    return best


def unsigned_distance(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(P,) exact distance (m) of each point to the triangle mesh (verts (V,3), faces (F,3))."""
    return _closest(np.asarray(points, np.float64), np.asarray(verts, np.float64), np.asarray(faces, np.int64))[0]


def pseudonormals(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angle-weighted pseudonormals (Bærentzen & Aanæs 2005): unit face normals (F,3), the normals of
    each face's edges bc, ca, ab (F,3,3; the sum of the faces sharing the edge) and vertex normals (V,3)
    (incident face normals weighted by the corner angles). Not normalised: only signs are taken."""
    tri = verts[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    vn = np.zeros_like(verts)
    for k in range(3):
        e1, e2 = tri[:, (k + 1) % 3] - tri[:, k], tri[:, (k + 2) % 3] - tri[:, k]
        cosang = _dot(e1, e2) / np.maximum(np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1), 1e-300)
        np.add.at(vn, faces[:, k], fn * np.arccos(np.clip(cosang, -1, 1))[:, None])
    edges = np.sort(np.stack([faces[:, [1, 2]], faces[:, [2, 0]], faces[:, [0, 1]]], axis=1), axis=2)  # bc, ca, ab
    _, inv = np.unique(edges.reshape(-1, 2), axis=0, return_inverse=True)
    en = np.zeros((inv.max() + 1, 3))
    np.add.at(en, inv.reshape(-1), np.repeat(fn, 3, axis=0))
    return fn, en[inv.reshape(-1)].reshape(-1, 3, 3), vn


def signed_distance(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(P,) exact distance (m) to the mesh surface, negative inside.

    The sign is that of (point − closest point) · the closest feature's angle-weighted pseudonormal,
    which is exact for closed, consistently wound (outward) meshes; on an open one (MANO's wrist)
    it is the side of the nearest surface.
    """
    points, verts, faces = np.asarray(points, np.float64), np.asarray(verts, np.float64), np.asarray(faces, np.int64)
    d, t, reg, q = _closest(points, verts, faces)
    fn, en, vn = pseudonormals(verts, faces)
    normal = fn[t].copy()
    for code, edge in ((EDGE_BC, 0), (EDGE_AC, 1), (EDGE_AB, 2)):
        on = reg == code
        normal[on] = en[t[on], edge]
    for code, corner in ((VERT_A, 0), (VERT_B, 1), (VERT_C, 2)):
        on = reg == code
        normal[on] = vn[faces[t[on], corner]]
    return np.where(_dot(points - q, normal) < 0, -d, d)


def winding_number(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(P,) generalised winding number of the mesh at each point: 1 inside, 0 outside a closed
    mesh whose faces wind counter-clockwise seen from outside (Van Oosterom–Strackee solid angles).
    O(P·F): a check of :func:`signed_distance`'s sign, not used by it."""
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
