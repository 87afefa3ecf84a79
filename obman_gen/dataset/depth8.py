"""The 8-bit depth encoding ObMan consumers decode.

Consumers (obman_train, the official obman reader) decode foreground pixels (value > 0) as

    depth = (img − 1)/254 · (meta['depth_min'] − meta['depth_max']) + meta['depth_max']

and assert each channel's maximum is 255. The original generator encoded
img = 1 + 254·(d − near)/(far − near) (1 = nearest, 255 = farthest) but stored the
*far* value under ``depth_min`` and the *near* one under ``depth_max`` (a swapped
unpacking). We write exactly that, so every existing consumer decodes identical
metres, and add the unambiguous ``depth_near``/``depth_far`` keys beside them.
Each channel (HO, H, O) has its own pair: ``depth_*``, ``hand_depth_*``, ``obj_depth_*``.
"""
from __future__ import annotations

import numpy as np


def encode_depth8(depth: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(H,W) metres (inf or 0 = background) -> (uint8 image, near, far).

    Store ``far`` under the meta's ``*depth_min`` key and ``near`` under ``*depth_max``
    (see the module docstring). An empty view encodes as zeros with near = far = 0.
    """
    fg = np.isfinite(depth) & (depth > 0)
    img = np.zeros(depth.shape, dtype=np.uint8)
    if not fg.any():
        return img, 0.0, 0.0
    near, far = float(depth[fg].min()), float(depth[fg].max())
    if far - near < 1e-12:
        img[fg] = 255
        return img, near, far
    v = 1.0 + 254.0 * (depth[fg] - near) / (far - near)
    img[fg] = np.clip(np.rint(v), 1, 255).astype(np.uint8)
    return img, near, far


def decode_depth8(img: np.ndarray, depth_min: float, depth_max: float) -> np.ndarray:
    """uint8 image -> metres with 0 on background: the consumers' formula, exactly
    (pass the meta's ``*depth_min`` and ``*depth_max`` values as stored)."""
    img = img.astype(np.float64)
    depth = (img - 1.0) / 254.0 * (depth_min - depth_max) + depth_max
    return np.where(img > 0, depth, 0.0)
