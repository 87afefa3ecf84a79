"""Colour palettes for procedural materials: brand colours, neutrals, metals, glazes, fabrics."""
from __future__ import annotations

import numpy as np

from .color import hsv_to_rgb

METALS = {
    "silver": (0.78, 0.79, 0.80), "steel": (0.62, 0.63, 0.64), "dark_steel": (0.36, 0.37, 0.38),
    "space_grey": (0.30, 0.31, 0.33), "gold": (0.83, 0.69, 0.42), "rose_gold": (0.86, 0.66, 0.60),
    "brass": (0.76, 0.62, 0.33), "copper": (0.72, 0.45, 0.30), "aluminium": (0.83, 0.84, 0.85),
}
NEUTRALS = {
    "black": (0.03, 0.03, 0.035), "charcoal": (0.12, 0.12, 0.13), "grey": (0.45, 0.46, 0.47),
    "light_grey": (0.75, 0.76, 0.77), "white": (0.93, 0.93, 0.92), "cream": (0.93, 0.89, 0.80),
    "beige": (0.80, 0.72, 0.60),
}


def choice(rng: np.random.Generator, options, p=None):
    """One element of ``options`` (a list or dict keys) drawn with optional weights."""
    opts = list(options)
    if p is not None:
        p = np.asarray(p, dtype=np.float64)
        p = p / p.sum()
    return opts[int(rng.choice(len(opts), p=p))]


def metal(rng: np.random.Generator, names=None) -> np.ndarray:
    name = choice(rng, names or list(METALS))
    return np.asarray(METALS[name]) * rng.uniform(0.96, 1.03)


def neutral(rng: np.random.Generator, names=None) -> np.ndarray:
    name = choice(rng, names or list(NEUTRALS))
    return np.clip(np.asarray(NEUTRALS[name]) * rng.uniform(0.95, 1.05), 0, 1)


def saturated(rng: np.random.Generator, hue: float | None = None) -> np.ndarray:
    """A bold brand colour."""
    h = rng.random() if hue is None else hue
    return hsv_to_rgb([h, rng.uniform(0.55, 0.95), rng.uniform(0.45, 0.95)])


def pastel(rng: np.random.Generator) -> np.ndarray:
    return hsv_to_rgb([rng.random(), rng.uniform(0.15, 0.4), rng.uniform(0.8, 0.97)])


def brand_palette(rng: np.random.Generator, n: int = 4) -> list[np.ndarray]:
    """``n`` coordinated colours: a dominant hue, an accent (complementary or analogous), neutrals."""
    h = rng.random()
    accent_h = (h + choice(rng, [0.5, 0.08, -0.08, 0.33, 0.0])) % 1.0
    cols = [saturated(rng, h), saturated(rng, accent_h),
            neutral(rng, ["white", "cream", "black", "charcoal"]),
            hsv_to_rgb([h, rng.uniform(0.1, 0.35), rng.uniform(0.85, 0.98)])]
    while len(cols) < n:
        cols.append(saturated(rng))
    order = rng.permutation(len(cols[:2]))  # which of the two bold colours dominates
    return [cols[:2][i] for i in order] + cols[2:n]


def glaze(rng: np.random.Generator) -> np.ndarray:
    """Ceramic glaze colours: whites and creams often, then muted and bold colours."""
    kind = choice(rng, ["white", "muted", "bold", "dark"], [4, 3, 2, 1])
    if kind == "white":
        return neutral(rng, ["white", "cream", "light_grey"])
    if kind == "muted":
        return hsv_to_rgb([rng.random(), rng.uniform(0.15, 0.45), rng.uniform(0.5, 0.85)])
    if kind == "bold":
        return saturated(rng)
    return hsv_to_rgb([rng.random(), rng.uniform(0.2, 0.6), rng.uniform(0.08, 0.3)])


def plastic_colour(rng: np.random.Generator) -> np.ndarray:
    kind = choice(rng, ["neutral", "bold", "pastel"], [5, 3, 2])
    if kind == "neutral":
        return neutral(rng, ["black", "charcoal", "grey", "light_grey", "white"])
    return saturated(rng) if kind == "bold" else pastel(rng)
