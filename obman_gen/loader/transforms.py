"""Crops, resizes and augmentation that keep 2-D annotations and intrinsics consistent.

Pixel coordinates follow the ObMan intrinsics (principal point 128 for a 256-wide
image): continuous coordinates with pixel *edges* at integers, so pixel (i, j) covers
[i, i+1) × [j, j+1) and its centre is (i+0.5, j+0.5). A crop is a 3×3 matrix ``M``
acting on those coordinates: joints2d' = M·joints2d, K' = M·K. ``M`` is a scale plus
translation (no rotation), so K' is still a pinhole matrix and the 3-D annotations
need no change; that is why the augmentation jitters scale and centre but not rotation.
"""
from __future__ import annotations

import cv2
import numpy as np

CROP_SCALE = 2.2  # obman_train's get_center_scale / handutils.get_annot_scale factor

# Centre convention (cv2: pixel centres at integers) <-> edge convention (ours).
_EDGE_FROM_CENTRE = np.array([[1.0, 0, 0.5], [0, 1.0, 0.5], [0, 0, 1.0]])
_CENTRE_FROM_EDGE = np.linalg.inv(_EDGE_FROM_CENTRE)


def center_scale_from_points(points: np.ndarray, factor: float = CROP_SCALE) -> tuple[np.ndarray, float]:
    """Square crop around 2-D points (N,2) px: bbox centre (2,) and factor × the bbox's longer side."""
    lo, hi = points.min(0), points.max(0)
    return (lo + hi) / 2.0, float(max(hi - lo) * factor)


def center_scale_from_mask(mask: np.ndarray, factor: float = CROP_SCALE) -> tuple[np.ndarray, float] | None:
    """Square crop around a (H,W) mask's pixels (edge-convention bbox), or None when the mask is empty."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    lo = np.array([xs.min(), ys.min()], np.float64)
    hi = np.array([xs.max(), ys.max()], np.float64) + 1.0  # the far pixel's far edge
    return (lo + hi) / 2.0, float(max(hi - lo) * factor)


def crop_matrix(center: np.ndarray, scale: float, out_hw: tuple[int, int]) -> np.ndarray:
    """(3,3) map from source px to output px: the square of side ``scale`` px centred at ``center``
    onto an output of ``out_hw`` = (H, W) (anisotropic if H ≠ W)."""
    h, w = out_hw
    sx, sy = w / scale, h / scale
    return np.array([[sx, 0.0, w / 2.0 - sx * center[0]], [0.0, sy, h / 2.0 - sy * center[1]], [0.0, 0.0, 1.0]])


def jitter_center_scale(center: np.ndarray, scale: float, rng: np.random.Generator,
                        center_jitter: float, scale_jitter: float) -> tuple[np.ndarray, float]:
    """Shift the centre by up to ``center_jitter``·scale per axis and multiply the scale by
    a factor in [1 − scale_jitter, 1 + scale_jitter] (uniform; obman_train uses the same magnitudes' form)."""
    shift = rng.uniform(-1.0, 1.0, 2) * center_jitter * scale
    return center + shift, float(scale * rng.uniform(1.0 - scale_jitter, 1.0 + scale_jitter))


def warp(img: np.ndarray, M: np.ndarray, out_hw: tuple[int, int], nearest: bool = False) -> np.ndarray:
    """Resample ``img`` (H,W[,C]) so that output pixel q shows source point M⁻¹q; 0 outside the source.
    Nearest for labels and depth (no blending across object edges), bilinear otherwise."""
    Mc = _CENTRE_FROM_EDGE @ M @ _EDGE_FROM_CENTRE
    flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return cv2.warpAffine(img, Mc[:2], (out_hw[1], out_hw[0]), flags=flags,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def transform_points(M: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N,2) px -> (N,2) px under the affine (3,3) ``M``."""
    return points @ M[:2, :2].T + M[:2, 2]


def color_jitter(rgb: np.ndarray, rng: np.random.Generator, brightness: float = 0.3, contrast: float = 0.3,
                 saturation: float = 0.3, hue: float = 0.03) -> np.ndarray:
    """Photometric jitter of a (H,W,3) float32 RGB image in [0,1], in a fixed order (brightness, contrast,
    saturation, hue; factors uniform in [1−x, 1+x], hue shift uniform in ±hue turns). Returns [0,1]."""
    b, c, s = rng.uniform(1 - brightness, 1 + brightness), rng.uniform(1 - contrast, 1 + contrast), \
        rng.uniform(1 - saturation, 1 + saturation)
    h = rng.uniform(-hue, hue)
    out = rgb * b
    grey = out @ np.array([0.299, 0.587, 0.114], np.float32)
    out = (out - grey.mean()) * c + grey.mean()
    grey = out @ np.array([0.299, 0.587, 0.114], np.float32)
    out = (out - grey[..., None]) * s + grey[..., None]
    np.clip(out, 0.0, 1.0, out=out)
    if h != 0.0:
        hsv = cv2.cvtColor(out.astype(np.float32), cv2.COLOR_RGB2HSV)  # float: H in degrees [0, 360)
        hsv[..., 0] = (hsv[..., 0] + 360.0 * h) % 360.0
        out = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    return np.clip(out, 0.0, 1.0).astype(np.float32, copy=False)
