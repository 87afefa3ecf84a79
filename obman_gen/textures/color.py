"""Colour-space conversions used by the texture painters (numpy, any leading shape).

sRGB values are floats in [0,1] (or uint8, converted on entry where noted);
CIELAB uses the D65 white point (L* in [0,100]); HSV here is hue in [0,1) (a
full turn is 1), saturation and value in [0,1] — the same as
:func:`colorsys.rgb_to_hsv`, vectorised.
"""
from __future__ import annotations

import numpy as np

_M_RGB2XYZ = np.array([[0.4124564, 0.3575761, 0.1804375],
                       [0.2126729, 0.7151522, 0.0721750],
                       [0.0193339, 0.1191920, 0.9503041]])
_M_XYZ2RGB = np.linalg.inv(_M_RGB2XYZ)
_WHITE = np.array([0.95047, 1.0, 1.08883])


def as_float_rgb(rgb) -> np.ndarray:
    """uint8 (0..255) or float (0..1) RGB -> float64 in [0,1]."""
    a = np.asarray(rgb)
    if a.dtype == np.uint8:
        return a.astype(np.float64) / 255.0
    return a.astype(np.float64)


def to_uint8(rgb: np.ndarray) -> np.ndarray:
    """Float sRGB in [0,1] -> uint8, rounded and clipped."""
    return np.clip(np.rint(np.asarray(rgb) * 255.0), 0, 255).astype(np.uint8)


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB floats in [0,1] -> linear (Blender's Base Color and Cycles' output are linear)."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, None)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def _f(t):
    d = 6 / 29
    return np.where(t > d ** 3, np.cbrt(t), t / (3 * d * d) + 4 / 29)


def _finv(t):
    d = 6 / 29
    return np.where(t > d, t ** 3, 3 * d * d * (t - 4 / 29))


def srgb_to_lab(rgb) -> np.ndarray:
    """(...,3) sRGB (float [0,1] or uint8) -> (...,3) CIELAB (D65)."""
    xyz = srgb_to_linear(as_float_rgb(rgb)) @ _M_RGB2XYZ.T / _WHITE
    fx, fy, fz = _f(xyz[..., 0]), _f(xyz[..., 1]), _f(xyz[..., 2])
    return np.stack([116 * fy - 16, 500 * (fx - fy), 200 * (fy - fz)], axis=-1)


def lab_to_srgb(lab) -> np.ndarray:
    """(...,3) CIELAB (D65) -> (...,3) sRGB floats, clipped to [0,1]."""
    lab = np.asarray(lab, dtype=np.float64)
    fy = (lab[..., 0] + 16) / 116
    fx, fz = fy + lab[..., 1] / 500, fy - lab[..., 2] / 200
    xyz = np.stack([_finv(fx), _finv(fy), _finv(fz)], axis=-1) * _WHITE
    return np.clip(linear_to_srgb(xyz @ _M_XYZ2RGB.T), 0.0, 1.0)


def rgb_to_hsv(rgb) -> np.ndarray:
    """(...,3) sRGB (float [0,1] or uint8) -> (...,3) HSV with hue in [0,1)."""
    c = as_float_rgb(rgb)
    r, g, b = c[..., 0], c[..., 1], c[..., 2]
    mx, mn = c.max(-1), c.min(-1)
    d = mx - mn
    safe = np.where(d > 0, d, 1.0)
    h = np.where(mx == r, ((g - b) / safe) % 6.0, np.where(mx == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0))
    h = np.where(d > 0, h / 6.0, 0.0) % 1.0
    s = np.where(mx > 0, d / np.where(mx > 0, mx, 1.0), 0.0)
    return np.stack([h, s, mx], axis=-1)


def hsv_to_rgb(hsv) -> np.ndarray:
    """(...,3) HSV (hue in [0,1), wrapped) -> (...,3) sRGB floats."""
    hsv = np.asarray(hsv, dtype=np.float64)
    h, s, v = hsv[..., 0] % 1.0, np.clip(hsv[..., 1], 0, 1), np.clip(hsv[..., 2], 0, 1)
    h6 = h * 6.0
    i = np.floor(h6).astype(np.int64) % 6
    f = h6 - np.floor(h6)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    table = np.stack([np.stack(x, -1) for x in ((v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q))])
    return np.take_along_axis(np.moveaxis(table, 0, -2), i[..., None, None], axis=-2)[..., 0, :]


def hue_difference(h_to, h_from) -> np.ndarray:
    """Signed circular hue difference ``h_to - h_from`` in [-0.5, 0.5) (hue in turns)."""
    return (np.asarray(h_to, dtype=np.float64) - np.asarray(h_from, dtype=np.float64) + 0.5) % 1.0 - 0.5


def mix(a, b, t) -> np.ndarray:
    """Linear blend ``a + (b - a) t`` of colours (..., 3); ``t`` is a scalar or a per-pixel
    weight without the channel axis (e.g. (N,) for (N,3) or (3,) colours)."""
    a, b, t = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64), np.asarray(t, dtype=np.float64)
    if t.ndim:
        t = t[..., None]
    return a + (b - a) * t
