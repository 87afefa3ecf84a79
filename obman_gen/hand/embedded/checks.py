"""Mesh sanity checks used when building and testing the embedded hand."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def _segments_hit_triangles(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray,
                            eps: float = 1e-12) -> np.ndarray:
    """(N,) whether segment [p,q] crosses triangle (a,b,c) (Möller-Trumbore, t in [0,1])."""
    d = q - p
    e1, e2 = b - a, c - a
    h = np.cross(d, e2)
    det = np.sum(e1 * h, axis=1)
    ok = np.abs(det) > eps
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = p - a
    u = inv * np.sum(s * h, axis=1)
    qv = np.cross(s, e1)
    v = inv * np.sum(d * qv, axis=1)
    t = inv * np.sum(e2 * qv, axis=1)
    return ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)


def self_intersections(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(K,2) pairs of faces that share no vertex and intersect (coplanar overlaps are not detected)."""
    tri = verts[faces]
    cen = tri.mean(axis=1)
    rad = np.linalg.norm(tri - cen[:, None], axis=2).max(axis=1)
    pairs = cKDTree(cen).query_pairs(2.0 * rad.max(), output_type="ndarray")
    if not len(pairs):
        return pairs.reshape(0, 2)
    i, j = pairs[:, 0], pairs[:, 1]
    close = np.linalg.norm(cen[i] - cen[j], axis=1) <= rad[i] + rad[j]
    shared = (faces[i][:, :, None] == faces[j][:, None, :]).any(axis=(1, 2))
    i, j = i[close & ~shared], j[close & ~shared]
    hit = np.zeros(len(i), bool)
    for k in range(3):
        p, q = tri[i, k], tri[i, (k + 1) % 3]
        hit |= _segments_hit_triangles(p, q, tri[j, 0], tri[j, 1], tri[j, 2])
        p, q = tri[j, k], tri[j, (k + 1) % 3]
        hit |= _segments_hit_triangles(p, q, tri[i, 0], tri[i, 1], tri[i, 2])
    return np.stack([i[hit], j[hit]], axis=1)


def uv_overlap_fraction(vt: np.ndarray, ft: np.ndarray, res: int = 512) -> float:
    """Fraction of covered texels that more than one UV triangle covers (0 for a clean atlas)."""
    count = np.zeros((res, res), np.int32)
    tri = vt[ft] * res - 0.5  # pixel centres at integer coordinates
    for t in tri:
        lo = np.maximum(np.floor(t.min(0)).astype(int), 0)
        hi = np.minimum(np.ceil(t.max(0)).astype(int), res - 1)
        xs, ys = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij")
        pts = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(float)
        a, b, c = t
        den = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1])
        if abs(den) < 1e-14:
            continue
        l1 = ((b[1] - c[1]) * (pts[:, 0] - c[0]) + (c[0] - b[0]) * (pts[:, 1] - c[1])) / den
        l2 = ((c[1] - a[1]) * (pts[:, 0] - c[0]) + (a[0] - c[0]) * (pts[:, 1] - c[1])) / den
        inside = (l1 > 1e-9) & (l2 > 1e-9) & (1 - l1 - l2 > 1e-9)
        count[pts[inside, 0].astype(int), pts[inside, 1].astype(int)] += 1
    covered = np.count_nonzero(count)
    return float(np.count_nonzero(count > 1) / max(covered, 1))
