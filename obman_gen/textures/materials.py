"""Procedural surface materials evaluated at texel surface points (solid texturing).

Each painter takes a :class:`Surface` (the 3-D point, normal and UV of each
texel of one part, in the object frame, metres) and returns (n,3) sRGB floats.
Noise is evaluated in 3-D (:mod:`.noise`), so patterns run continuously
across UV seams and keep their physical scale whatever the atlas.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .color import hsv_to_rgb, mix, rgb_to_hsv
from .noise import fbm3d, noise3d, smoothstep


@dataclass
class Surface:
    """Texel samples of one surface region (n texels)."""

    P: np.ndarray       # (n,3) points, metres
    normal: np.ndarray  # (n,3) unit normals
    uv: np.ndarray      # (n,2)
    mm_per_texel: float = 0.5

    def __len__(self) -> int:
        return len(self.P)


def _shade(base, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(base, dtype=np.float64), (n, 3)).copy()


def value_jitter(rgb: np.ndarray, amount: np.ndarray) -> np.ndarray:
    """Multiply brightness by (1 + amount) per texel (amount (n,))."""
    return np.clip(rgb * (1.0 + amount)[:, None], 0.0, 1.0)


def fine_cell(s: Surface, mm: float) -> float:
    """A noise lattice spacing (m) no finer than ~1.5 texels."""
    return max(mm, 1.5 * s.mm_per_texel) * 1e-3


def plastic(s: Surface, rng: np.random.Generator, color, roughness_noise: float = 0.025) -> np.ndarray:
    """Solid moulded plastic: a flat colour with faint low-frequency and grain noise."""
    n = len(s)
    c = _shade(color, n)
    if n == 0:
        return c
    amt = roughness_noise * fbm3d(rng, s.P, 0.03, octaves=2, order=1) + 0.4 * roughness_noise * noise3d(
        rng, s.P, fine_cell(s, 0.6), order=1)
    return value_jitter(c, amt)


def rubber(s: Surface, rng: np.random.Generator, color) -> np.ndarray:
    """Matte rubber: plastic with a fine stipple."""
    c = plastic(s, rng, color, 0.02)
    if len(s) == 0:
        return c
    st = noise3d(rng, s.P, fine_cell(s, 0.5), order=1)
    return value_jitter(c, 0.06 * st)


def leatherette(s: Surface, rng: np.random.Generator, color) -> np.ndarray:
    """Pebbled grip covering (cameras): rounded bumps separated by darker creases."""
    c = _shade(color, len(s))
    if len(s) == 0:
        return c
    cell = fine_cell(s, 1.2)
    a = np.abs(noise3d(rng, s.P, cell, order=3))
    b = np.abs(noise3d(rng, s.P, 0.6 * cell, order=3))
    crease = np.clip(1 - np.minimum(a, b) / 0.35, 0, 1)
    return value_jitter(c, -0.35 * crease + 0.05 * fbm3d(rng, s.P, 0.02, octaves=2, order=1))


def brushed_metal(s: Surface, rng: np.random.Generator, color, axis: int | None = 0,
                  circular_about: int | None = None) -> np.ndarray:
    """Brushed metal: fine streaks along ``axis`` (0/1/2 of the object frame), or concentric
    streaks around the axis ``circular_about`` (can ends, lids)."""
    n = len(s)
    c = _shade(color, n)
    if n == 0:
        return c
    cell = fine_cell(s, 0.35)
    if circular_about is not None:
        k = circular_about
        o = [i for i in range(3) if i != k]
        r = np.hypot(s.P[:, o[0]], s.P[:, o[1]])
        th = np.arctan2(s.P[:, o[1]], s.P[:, o[0]])
        q = np.stack([r, th * 0.02, s.P[:, k]], axis=1)  # streaks along theta
        streak = noise3d(rng, q, cell, stretch=(1.0, 30.0, 1.0), order=1, rotate=False)
    else:
        st = [1.0, 1.0, 1.0]
        st[axis] = 40.0
        streak = noise3d(rng, s.P, cell, stretch=tuple(st), order=1, rotate=False)
    low = fbm3d(rng, s.P, 0.04, octaves=2, order=1)
    return value_jitter(c, 0.05 * streak + 0.03 * low)


def polished_metal(s: Surface, rng: np.random.Generator, color) -> np.ndarray:
    return plastic(s, rng, color, 0.015)


def painted_metal(s: Surface, rng: np.random.Generator, color) -> np.ndarray:
    c = plastic(s, rng, color, 0.02)
    if len(s) == 0:
        return c
    return value_jitter(c, 0.03 * noise3d(rng, s.P, fine_cell(s, 0.4), order=1))


def glass(s: Surface, rng: np.random.Generator, tint) -> np.ndarray:
    """Glass: its tint colour with faint thickness variation (the renderer adds transmission)."""
    return plastic(s, rng, tint, 0.03)


def ceramic(s: Surface, rng: np.random.Generator, color, speckle: float = 0.0) -> np.ndarray:
    """Glazed ceramic: glaze colour pooling slightly (low-frequency), optional stoneware speckle."""
    n = len(s)
    c = _shade(color, n)
    if n == 0:
        return c
    pool = fbm3d(rng, s.P, 0.025, octaves=3, order=1)
    c = value_jitter(c, 0.02 * pool)
    if speckle > 0:
        sp = noise3d(rng, s.P, fine_cell(s, 0.5), order=1)
        dots = smoothstep(2.0 - speckle, 2.6 - speckle, sp)
        c = mix(c, c * 0.35, 0.8 * dots)
    return c


def unglazed_clay(s: Surface, rng: np.random.Generator, color=(0.78, 0.68, 0.55)) -> np.ndarray:
    c = plastic(s, rng, color, 0.05)
    if len(s) == 0:
        return c
    return value_jitter(c, 0.08 * noise3d(rng, s.P, fine_cell(s, 0.4), order=1))


def wood(s: Surface, rng: np.random.Generator, base=None, grain_axis: int = 0) -> np.ndarray:
    """Wood: growth rings around an axis parallel to ``grain_axis``, warped, with fine grain streaks."""
    n = len(s)
    if base is None:
        base = hsv_to_rgb([rng.uniform(0.05, 0.09), rng.uniform(0.45, 0.7), rng.uniform(0.35, 0.75)])
    base = np.asarray(base, dtype=np.float64)
    if n == 0:
        return _shade(base, 0)
    late = base * rng.uniform(0.55, 0.72)
    o = [i for i in range(3) if i != grain_axis]
    centre = s.P.mean(0) + rng.normal(0, 0.02, 3)
    r = np.hypot(s.P[:, o[0]] - centre[o[0]], s.P[:, o[1]] - centre[o[1]])
    st = [1.0, 1.0, 1.0]
    st[grain_axis] = 12.0
    warp = fbm3d(rng, s.P, 0.01, octaves=2, stretch=tuple(st))
    spacing = rng.uniform(1.2, 3.0) * 1e-3
    ring = ((r / spacing) + 0.6 * warp) % 1.0
    t = smoothstep(0.55, 0.95, ring) * (1 - smoothstep(0.95, 1.0, ring))
    c = mix(base, late, t)
    grain = noise3d(rng, s.P, fine_cell(s, 0.4), stretch=tuple(st), order=1, rotate=False)
    return value_jitter(c, 0.06 * grain)


def knurled(s: Surface, rng: np.random.Generator, color, axis: int = 1, pitch_mm: float = 1.0) -> np.ndarray:
    """Fine ridges running along ``axis`` around a revolved part (bottle caps, lens rings)."""
    n = len(s)
    c = plastic(s, rng, color, 0.02)
    if n == 0:
        return c
    o = [i for i in range(3) if i != axis]
    th = np.arctan2(s.P[:, o[1]], s.P[:, o[0]])
    r = np.hypot(s.P[:, o[0]], s.P[:, o[1]])
    pitch = max(pitch_mm, 2.2 * s.mm_per_texel) * 1e-3
    count = max(12, int(round(2 * np.pi * np.median(r) / pitch)))
    ridge = 0.5 + 0.5 * np.cos(th * count)
    return value_jitter(c, -0.18 * ridge)


def ribbed(s: Surface, rng: np.random.Generator, color, axis: int = 2, pitch_mm: float = 1.2) -> np.ndarray:
    """Rings around ``axis`` (ridges across it): lens focus/zoom grips."""
    c = plastic(s, rng, color, 0.02)
    if len(s) == 0:
        return c
    pitch = max(pitch_mm, 2.2 * s.mm_per_texel) * 1e-3
    ridge = 0.5 + 0.5 * np.cos(2 * np.pi * s.P[:, axis] / pitch)
    return value_jitter(c, -0.3 * ridge)


def lens_glass(s: Surface, rng: np.random.Generator, axis: int = 2) -> np.ndarray:
    """Camera lens front: near-black glass with coloured coating reflections in rings."""
    n = len(s)
    if n == 0:
        return _shade((0, 0, 0), 0)
    o = [i for i in range(3) if i != axis]
    c0 = s.P[:, o].mean(0)
    r = np.linalg.norm(s.P[:, o] - c0, axis=1)
    rn = r / max(r.max(), 1e-6)
    hue = rng.choice([0.62, 0.75, 0.35, 0.08])
    coat = hsv_to_rgb([hue, 0.7, 0.35])
    base = np.array([0.015, 0.017, 0.025])
    rings = np.exp(-0.5 * ((rn - rng.uniform(0.3, 0.6)) / 0.06) ** 2) + 0.6 * np.exp(-0.5 * ((rn - 0.85) / 0.04) ** 2)
    c = mix(_shade(base, n), _shade(coat, n), 0.6 * np.clip(rings, 0, 1))
    return mix(c, _shade((0.005, 0.005, 0.008), n), smoothstep(0.15, 0.0, rn))


def screen(s: Surface, rng: np.random.Generator, normal_axis: int = 2, up_axis: int = 1, on: bool | None = None,
           ui: str = "phone") -> np.ndarray:
    """Phone/camera screen: dark glossy glass, off (a faint reflection) or on.

    ``ui`` 'phone': a dim wallpaper gradient with an icon grid, dock and status
    bar; 'camera': a dim, blurred live view (sky over ground) with focus
    brackets and a status strip. The screen's own frame comes from its texels'
    bounding box in the plane normal to ``normal_axis`` (``up_axis`` up).
    """
    n = len(s)
    if n == 0:
        return _shade((0, 0, 0), 0)
    if on is None:
        on = rng.random() < 0.65
    side = [i for i in range(3) if i not in (normal_axis, up_axis)][0]
    x, y = s.P[:, side], s.P[:, up_axis]
    if np.median(s.normal[:, normal_axis]) < 0:  # seen from the other side: mirror x
        x = -x
    x = (x - x.min()) / max(np.ptp(x), 1e-6)
    y = (y - y.min()) / max(np.ptp(y), 1e-6)
    black = np.array([0.012, 0.013, 0.016])
    if not on:
        refl = 0.025 * smoothstep(0.2, 1.0, 1 - np.abs((x + y) - 1.0))
        return np.clip(_shade(black, n) + refl[:, None], 0, 1)
    if ui == "camera":
        return _camera_live_view(s, rng, x, y)
    h0 = rng.random()
    c_top = hsv_to_rgb([h0, rng.uniform(0.4, 0.8), rng.uniform(0.12, 0.25)])
    c_bot = hsv_to_rgb([(h0 + rng.uniform(0.1, 0.3)) % 1, rng.uniform(0.4, 0.8), rng.uniform(0.05, 0.15)])
    t = np.clip(0.6 * y + 0.4 * x + 0.1 * np.sin(6 * x + 3 * y), 0, 1)
    c = mix(_shade(c_bot, n), _shade(c_top, n), t)
    # Icon grid: rounded squares, 4 columns, 5-6 rows, above a dock row.
    cols, rows = 4, int(rng.integers(5, 7))
    gx = (x * cols) % 1.0
    ix = np.minimum((x * cols).astype(int), cols - 1)
    y_grid = (y - 0.2) / 0.72  # grid occupies y in [0.2, 0.92]
    gy = (y_grid * rows) % 1.0
    iy = np.floor(y_grid * rows).astype(int)
    d = np.maximum(np.abs(gx - 0.5), np.abs(gy - 0.5))
    icon = (d < 0.28) & (y_grid >= 0) & (y_grid < 1) & (rng.random(size=(rows, cols)) < 0.85)[
        np.clip(iy, 0, rows - 1), ix]
    dock = (y > 0.04) & (y < 0.14) & (np.abs(gx - 0.5) < 0.28)
    icon_h = rng.random((rows + 1, cols))
    hue = np.where(dock, icon_h[rows][ix], icon_h[np.clip(iy, 0, rows - 1), ix])
    icon_col = hsv_to_rgb(np.stack([hue, np.full(n, 0.6), np.full(n, 0.55)], 1))
    c = np.where((icon | dock)[:, None], mix(c, icon_col, 0.55), c)
    bar = y > 0.965  # status bar
    c = np.where(bar[:, None], mix(c, _shade((0.5, 0.5, 0.5), n), 0.3), c)
    return np.clip(c, 0, 1)


def _camera_live_view(s: Surface, rng: np.random.Generator, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    n = len(x)
    sky = hsv_to_rgb([rng.uniform(0.55, 0.62), rng.uniform(0.2, 0.6), rng.uniform(0.25, 0.45)])
    ground = hsv_to_rgb([rng.uniform(0.05, 0.3), rng.uniform(0.3, 0.7), rng.uniform(0.1, 0.3)])
    horizon = rng.uniform(0.35, 0.65) + 0.08 * np.sin(2 * np.pi * (x * rng.uniform(0.5, 2) + rng.random()))
    c = mix(_shade(ground, n), _shade(sky, n), smoothstep(horizon - 0.08, horizon + 0.08, y))
    q = np.stack([x, y, np.zeros(n)], axis=1)
    blobs = noise3d(rng, q, 0.25, octaves=2, rotate=False, order=1)
    c = value_jitter(c, 0.25 * blobs)
    # Focus brackets in the centre and a status strip at the bottom.
    bx, by = np.abs(x - 0.5), np.abs(y - 0.5)
    bracket = ((np.abs(bx - 0.12) < 0.008) & (by < 0.12) & (by > 0.07)) | \
        ((np.abs(by - 0.12) < 0.012) & (bx < 0.12) & (bx > 0.07))
    c = np.where(bracket[:, None], _shade((0.8, 0.8, 0.8), n), c)
    strip = y < 0.1
    c = np.where(strip[:, None], mix(c, _shade((0.0, 0.0, 0.0), n), 0.6), c)
    return np.clip(c, 0, 1)


def tinted(rgb, hue_shift: float = 0.0, sat: float = 1.0, val: float = 1.0) -> np.ndarray:
    """A colour with its HSV adjusted (helper for related part colours)."""
    hsv = rgb_to_hsv(np.asarray(rgb, dtype=np.float64))
    hsv[..., 0] = (hsv[..., 0] + hue_shift) % 1
    hsv[..., 1] = np.clip(hsv[..., 1] * sat, 0, 1)
    hsv[..., 2] = np.clip(hsv[..., 2] * val, 0, 1)
    return hsv_to_rgb(hsv)
