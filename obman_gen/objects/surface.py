"""Random points on a triangle surface, area-weighted: numpy only (the loader and the render
worker use it, neither imports trimesh)."""
from __future__ import annotations

import numpy as np


def sample_surface(verts: np.ndarray, faces: np.ndarray, n: int, seed: int) -> np.ndarray:
    """(n,3) float32 points uniformly distributed over the triangle mesh (verts (V,3), faces (F,3)),
    drawn from ``np.random.default_rng(seed)``; a mesh of zero area gives random vertices."""
    rng = np.random.default_rng(seed)
    tri = verts[faces].astype(np.float64)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if area.sum() <= 0:
        return verts[rng.integers(0, len(verts), n)].astype(np.float32)
    k = rng.choice(len(faces), n, p=area / area.sum())
    u, v = rng.random((2, n))
    flip = u + v > 1  # the far half of the parallelogram folds back onto the triangle
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[k]
    return (t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])).astype(np.float32)
