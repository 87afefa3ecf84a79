"""Camera-safety test for a posed body (camera frame: x right, y up, looking down -z)."""
from __future__ import annotations

import numpy as np


def covers_camera(verts: np.ndarray, near: float = 0.1) -> bool | np.ndarray:
    """True if the body reaches the camera: any vertex with camera-frame z > -near (at, behind
    or within ``near`` of the camera plane).

    A closed body mesh that encloses the camera centre necessarily has vertices with z > 0
    (the ray from the centre along +z crosses it), so that case is covered too.

    Args:
        verts: (V,3) or (B,V,3) camera-frame vertices (m).
    Returns:
        bool, or (B,) bool array for batched input.
    """
    v = np.asarray(verts, dtype=np.float64)
    out = np.any(v[..., 2] > -near, axis=-1)
    return bool(out) if v.ndim == 2 else out
