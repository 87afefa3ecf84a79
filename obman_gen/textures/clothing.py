"""Clothing fabrics for the body: solid, stripes, checks (plaid / gingham), denim, knit.

``body_texture(rng, size)`` returns a tileable (size, size, 3) uint8 fabric
image; the body model maps it onto its garments (its UV layout is the body's
business — the fabric is uniform so any layout works). Skin regions of the body
are textured from the skin library; this is cloth only.
"""
from __future__ import annotations

import numpy as np

from .color import hsv_to_rgb, mix, to_uint8
from .noise import fbm2d, noise2d
from .palettes import choice, neutral, pastel, saturated

FABRICS = ("solid", "stripes", "checks", "denim", "knit", "heather")


def _palette(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    mood = choice(rng, ["neutral", "bold", "pastel", "earth", "navy"], [3, 2, 2, 2, 2])
    cols = []
    for _ in range(n):
        if mood == "neutral":
            cols.append(neutral(rng, ["black", "charcoal", "grey", "light_grey", "white", "cream", "beige"]))
        elif mood == "bold":
            cols.append(saturated(rng))
        elif mood == "pastel":
            cols.append(pastel(rng))
        elif mood == "earth":
            cols.append(hsv_to_rgb([rng.uniform(0.03, 0.17), rng.uniform(0.3, 0.7), rng.uniform(0.2, 0.7)]))
        else:
            cols.append(hsv_to_rgb([rng.uniform(0.58, 0.66), rng.uniform(0.4, 0.8), rng.uniform(0.15, 0.5)])
                        if rng.random() < 0.6 else neutral(rng, ["white", "cream", "light_grey"]))
    return cols


def _weave(rng: np.random.Generator, size: int, threads: int) -> np.ndarray:
    """(H,W) fine cross-hatch of a woven fabric, mean 0 (tileable)."""
    y, x = np.mgrid[0:size, 0:size] / size
    return 0.5 * np.sin(2 * np.pi * threads * x) * np.sin(2 * np.pi * threads * y)


def body_texture(rng: np.random.Generator, size: int = 512, kind: str | None = None) -> np.ndarray:
    """A random clothing fabric, (size, size, 3) uint8, tileable in u and v.

    Args:
        rng: the only source of randomness.
        size: side in texels.
        kind: one of :data:`FABRICS` (default: drawn at random).
    """
    kind = kind or choice(rng, FABRICS, [3, 2, 2, 2, 1, 1])
    if kind not in FABRICS:
        raise ValueError(f"unknown fabric {kind!r}; valid: {', '.join(FABRICS)}")
    y, x = np.mgrid[0:size, 0:size] / size
    cols = _palette(rng, 3)
    img = np.broadcast_to(cols[0], (size, size, 3)).astype(np.float64)
    if kind == "stripes":
        n = int(rng.integers(4, 24))
        widths = rng.uniform(0.1, 0.5, 2)
        t = (y * n) % 1.0 if rng.random() < 0.7 else (x * n) % 1.0
        img = np.where((t < widths[0])[..., None], cols[1], img)
        if rng.random() < 0.5:
            img = np.where(((t > 0.6) & (t < 0.6 + 0.3 * widths[1]))[..., None], cols[2], img)
    elif kind == "checks":
        n = int(rng.integers(4, 20))
        w = rng.uniform(0.25, 0.55)
        a = ((x * n) % 1.0 < w).astype(float)
        b = ((y * n) % 1.0 < w).astype(float)
        img = mix(mix(img, cols[1], 0.5 * a), cols[1], 0.5 * b)
        if rng.random() < 0.5:  # plaid overstripe
            k = ((x * n + 0.7) % 1.0 < 0.05) | ((y * n + 0.7) % 1.0 < 0.05)
            img = np.where(k[..., None], cols[2], img)
    elif kind == "denim":
        blue = hsv_to_rgb([rng.uniform(0.58, 0.63), rng.uniform(0.45, 0.75), rng.uniform(0.25, 0.6)])
        img = np.broadcast_to(blue, (size, size, 3)).astype(np.float64)
        twill = ((x * 96 + y * 96) % 1.0 < 0.5).astype(float) - 0.5
        slub = fbm2d(rng, (size, size), 6, octaves=3, aspect=8.0, periodic_u=True, periodic_v=True)
        fade = fbm2d(rng, (size, size), 3, octaves=2, periodic_u=True, periodic_v=True)
        img = img * (1 + 0.12 * twill + 0.06 * slub + 0.08 * fade)[..., None]
        img = mix(img, (0.85, 0.88, 0.92), np.clip(0.08 * twill + 0.05, 0, 1))
    elif kind == "knit":
        n = int(rng.integers(40, 90))
        v = np.abs(np.sin(np.pi * (x * n + 0.5 * np.abs(np.sin(np.pi * y * n * 2)))))
        img = img * (0.85 + 0.2 * v)[..., None]
    elif kind == "heather":
        g = noise2d(rng, (size, size), (size / 3, size / 24), periodic_u=True, periodic_v=True)
        fleck = np.clip(np.asarray(cols[0]) * rng.choice([0.7, 1.25]), 0, 1)  # same hue, lighter or darker
        img = mix(img, fleck, np.clip(0.35 + 0.3 * g, 0, 1))
    # Every fabric: a fine weave and slight low-frequency unevenness.
    img = img * (1 + 0.04 * _weave(rng, size, int(rng.integers(100, 160))) +
                 0.03 * fbm2d(rng, (size, size), 4, octaves=3, periodic_u=True, periodic_v=True))[..., None]
    return to_uint8(np.clip(img, 0, 1))
