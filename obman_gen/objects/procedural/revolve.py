"""Surfaces of revolution: a 2-D profile (r, y) swept around the +y axis.

A profile runs from a point on the axis (r = 0) through points with r > 0 to
another point on the axis, never crossing itself; revolving it gives a closed
genus-0 solid. A hollow bowl or mug is one such profile (outside up, over the
rim, inside down), so no booleans are needed for the container itself.

UV layout (all revolved objects): u = theta / 2pi where (x, z) = r (cos theta,
-sin theta) (the seam column u = 0 / 1 at +x is duplicated in ``vt``, not in the
vertices), v = arc length along the profile,
normalised to [0,1] from the first pole (v = 0, usually the bottom centre) to
the last (v = 1).
"""
from __future__ import annotations

import numpy as np

from .core import Piece


class Profile:
    """Builds a revolve profile as a polyline with a part label per segment.

    Points are (r, y) in metres. Each appended point closes one segment, labelled
    with the current ``part``. ``mod`` records an optional angular ripple per
    point (amplitude as a fraction of r, integer frequency) for knurled caps.
    """

    def __init__(self, r0: float = 0.0, y0: float = 0.0, part: int = 0) -> None:
        self.pts: list[tuple[float, float]] = [(r0, y0)]
        self.seg_part: list[int] = []
        self.mod: list[tuple[float, int]] = [(0.0, 0)]
        self.part = part

    @property
    def last(self) -> np.ndarray:
        return np.array(self.pts[-1])

    def to(self, r: float, y: float, n: int = 1, mod: tuple[float, int] = (0.0, 0)) -> "Profile":
        """Straight line to (r, y) in n segments."""
        p0 = self.last
        for t in np.arange(1, n + 1) / n:
            q = p0 + t * (np.array([r, y]) - p0)
            self._add(q, mod)
        return self

    def bezier(self, c1, c2, end, n: int = 6, mod: tuple[float, int] = (0.0, 0)) -> "Profile":
        """Cubic Bezier from the last point through controls c1, c2 to end, n segments."""
        p0, p1, p2, p3 = self.last, np.asarray(c1, float), np.asarray(c2, float), np.asarray(end, float)
        for t in np.arange(1, n + 1) / n:
            q = (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3
            self._add(q, mod)
        return self

    def arc(self, centre, angle_to: float, n: int = 4, mod: tuple[float, int] = (0.0, 0)) -> "Profile":
        """Circular arc about ``centre`` from the last point, to polar angle ``angle_to`` (rad)."""
        c = np.asarray(centre, float)
        d = self.last - c
        rad, a0 = float(np.hypot(*d)), float(np.arctan2(d[1], d[0]))
        for a in np.linspace(a0, angle_to, n + 1)[1:]:
            self._add(c + rad * np.array([np.cos(a), np.sin(a)]), mod)
        return self

    def fillet_corner(self, corner, nxt, radius: float, n: int = 3, mod: tuple[float, int] = (0.0, 0)) -> "Profile":
        """Line towards ``corner`` then round it with ``radius`` heading to ``nxt`` (which is not added)."""
        p0, c, p2 = self.last, np.asarray(corner, float), np.asarray(nxt, float)
        d0, d1 = (c - p0), (p2 - c)
        l0, l1 = np.linalg.norm(d0), np.linalg.norm(d1)
        d0, d1 = d0 / l0, d1 / l1
        half = 0.5 * np.arccos(np.clip(np.dot(-d0, d1), -1, 1))
        cut = min(radius / max(np.tan(half), 1e-9), 0.45 * l0, 0.45 * l1)
        a, b = c - d0 * cut, c + d1 * cut
        self._add(a, mod)
        for t in np.arange(1, n + 1) / n:  # quadratic Bezier: close to an arc, always tangent
            self._add((1 - t) ** 2 * a + 2 * (1 - t) * t * c + t**2 * b, mod)
        return self

    def _add(self, q: np.ndarray, mod: tuple[float, int]) -> None:
        if np.hypot(*(q - self.last)) < 2e-5:  # drop near-duplicates (degenerate faces)
            return
        self.pts.append((float(max(q[0], 0.0)), float(q[1])))
        self.seg_part.append(self.part)
        self.mod.append(mod)

    def close(self, y: float) -> "Profile":
        """End on the axis at height y (the last segment goes straight to r = 0)."""
        self._add(np.array([0.0, y]), (0.0, 0))
        return self


def revolve(profile: Profile, n_seg: int) -> Piece:
    """Revolve a profile around +y into a closed :class:`Piece`.

    Args:
        profile: (r, y) polyline from the axis to the axis; interior points need r > 0.
        n_seg: angular segments (>= 3).

    Returns:
        Piece with outward normals, (K-2)*n_seg + 2 vertices for K profile points,
        UVs as in the module docstring, per-face part labels from the profile
        segments. The seam sits at angle 0 (the +x axis).
    """
    pts = np.asarray(profile.pts, dtype=np.float64)
    seg_part = np.asarray(profile.seg_part, dtype=np.int64)
    mod = profile.mod
    k = len(pts)
    if k < 3 or pts[0, 0] > 1e-12 or pts[-1, 0] > 1e-12 or np.any(pts[1:-1, 0] <= 1e-6):
        raise ValueError("a revolve profile must start and end on the axis with r > 0 in between")
    theta = np.arange(n_seg) * (2 * np.pi / n_seg)
    inner = pts[1:-1]
    amp = np.array([m[0] for m in mod[1:-1]])[:, None]
    freq = np.array([m[1] for m in mod[1:-1]])[:, None]
    r = inner[:, :1] * (1.0 + amp * np.cos(freq * theta[None, :]))  # (K-2, n_seg)
    rings = np.stack([r * np.cos(theta), np.broadcast_to(inner[:, 1:2], r.shape), -r * np.sin(theta)], -1)
    verts = np.concatenate([pts[:1, [0, 1, 0]] * [0, 1, 0], rings.reshape(-1, 3), pts[-1:, [0, 1, 0]] * [0, 1, 0]])
    nr = k - 2
    ring = 1 + np.arange(nr * n_seg).reshape(nr, n_seg)
    top = 1 + nr * n_seg

    # arc-length v; UV grid (K rows x n_seg+1 columns) with the seam duplicated
    seglen = np.hypot(*np.diff(pts, axis=0).T)
    v = np.concatenate([[0.0], np.cumsum(seglen)]) / seglen.sum()
    u = np.arange(n_seg + 1) / n_seg
    vt = np.stack(np.meshgrid(u, v), -1).reshape(-1, 2)
    uvg = np.arange(k * (n_seg + 1)).reshape(k, n_seg + 1)

    j = np.arange(n_seg)
    jn = (j + 1) % n_seg
    faces, ft, part = [], [], []
    # bottom pole fan (segment 0)
    faces.append(np.stack([np.zeros(n_seg, np.int64), ring[0, jn], ring[0, j]], -1))
    ft.append(np.stack([uvg[0, j], uvg[1, j + 1], uvg[1, j]], -1))
    part.append(np.full(n_seg, seg_part[0]))
    for s in range(nr - 1):  # quad strips between rings s and s+1 (profile segment s+1)
        a, b, c, d = ring[s, j], ring[s, jn], ring[s + 1, jn], ring[s + 1, j]
        ta, tb, tc, td = uvg[s + 1, j], uvg[s + 1, j + 1], uvg[s + 2, j + 1], uvg[s + 2, j]
        faces += [np.stack([a, b, c], -1), np.stack([a, c, d], -1)]
        ft += [np.stack([ta, tb, tc], -1), np.stack([ta, tc, td], -1)]
        part += [np.full(2 * n_seg, seg_part[s + 1])]
    faces.append(np.stack([np.full(n_seg, top), ring[-1, j], ring[-1, jn]], -1))
    ft.append(np.stack([uvg[-1, j], uvg[-2, j], uvg[-2, j + 1]], -1))
    part.append(np.full(n_seg, seg_part[-1]))
    return Piece(verts, np.concatenate(faces), vt, np.concatenate(ft), np.concatenate(part)).oriented()
