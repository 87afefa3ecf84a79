"""Signed-distance primitives and blends (negative inside), vectorised over points.

All functions take points ``p`` of shape (N,3) in metres and return (N,)
distances. Primitives with a squashed cross-section are evaluated in a scaled
local frame, so their values are distance-like (exact zero set, approximately
unit gradient), which is all the smooth blends and the surface projection need.
"""
from __future__ import annotations

import numpy as np


def smin(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum (union with a fillet of size ~k); exact min where |a-b| >= k."""
    if k <= 0:
        return np.minimum(a, b)
    h = np.maximum(k - np.abs(a - b), 0.0) / k
    return np.minimum(a, b) - h * h * k * 0.25


def smax(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth maximum (intersection with a rounded edge)."""
    return -smin(-a, -b, k)


def round_cone(p: np.ndarray, a: np.ndarray, b: np.ndarray, ra: float, rb: float) -> np.ndarray:
    """Exact SDF of the convex hull of two spheres (centres a, b; radii ra, rb).

    After Inigo Quilez's ``sdRoundCone``.
    """
    ba = np.asarray(b, float) - np.asarray(a, float)
    l2 = float(ba @ ba)
    rr = ra - rb
    a2 = l2 - rr * rr
    il2 = 1.0 / l2
    pa = p - a
    y = pa @ ba
    z = y - l2
    x2 = np.sum((pa * l2 - y[:, None] * ba) ** 2, axis=1)
    y2 = y * y * l2
    z2 = z * z * l2
    k = np.sign(rr) * rr * rr * x2
    out = (np.sqrt(np.maximum(x2 * a2 * il2, 0.0)) + y * rr) * il2 - ra
    near_b = np.sign(z) * a2 * z2 > k
    near_a = (np.sign(y) * a2 * y2 < k) & ~near_b
    out = np.where(near_b, np.sqrt(x2 + z2) * il2 - rb, out)
    out = np.where(near_a, np.sqrt(x2 + y2) * il2 - ra, out)
    return out


def squashed_round_cone(p: np.ndarray, a: np.ndarray, b: np.ndarray, ra: float, rb: float,
                        up: np.ndarray, squash: float) -> np.ndarray:
    """A round cone whose cross-section is an ellipse: ``squash`` times thinner along ``up``.

    ``up`` must be a unit vector orthogonal to ``b - a``; the ends stay rounded.
    """
    up = np.asarray(up, float)
    a = np.asarray(a, float)
    q = p - a
    h = q @ up
    q = q + ((1.0 / squash) - 1.0) * h[:, None] * up[None, :]
    return round_cone(q, np.zeros(3), np.asarray(b, float) - a, ra, rb) * np.sqrt(squash)


def ellipsoid(p: np.ndarray, centre: np.ndarray, axes: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Approximate (bound-corrected) SDF of an ellipsoid.

    Args:
        centre: (3,). axes: (3,3) rows are unit semi-axis directions. radii: (3,) semi-axes.
    """
    q = (p - centre) @ np.asarray(axes, float).T
    r = np.asarray(radii, float)
    k0 = np.linalg.norm(q / r, axis=1)
    k1 = np.linalg.norm(q / (r * r), axis=1)
    return np.where(k1 > 0, k0 * (k0 - 1.0) / np.maximum(k1, 1e-12), -r.min())


