"""Band-limited random noise: 2-D images (optionally periodic in u) and 3-D solid noise.

Solid (3-D) noise evaluated at each texel's surface point is what keeps
procedural textures seamless across UV seams: both sides of a seam map to the
same 3-D points, so they get the same value. 2-D image noise is used only for
detail finer than a seam would show, or on layouts without seams.

All generators draw only from the given ``numpy.random.Generator`` and return
values with mean ~0 and standard deviation ~1 (per octave sum, normalised).
"""
from __future__ import annotations

import cv2
import numpy as np
from scipy.ndimage import map_coordinates, spline_filter


def _normalise(x: np.ndarray) -> np.ndarray:
    s = float(x.std())
    return (x - float(x.mean())) / (s if s > 1e-12 else 1.0)


def noise2d(rng: np.random.Generator, shape: tuple[int, int], cells: float | tuple[float, float],
            periodic_u: bool = False, periodic_v: bool = False) -> np.ndarray:
    """(H,W) smooth value noise with ``cells`` lattice cells across (cols, rows), bicubic.

    ``periodic_u`` / ``periodic_v``: opposite edges match (textures that wrap or tile).
    """
    h, w = shape
    cu, cv = (cells, cells) if np.isscalar(cells) else cells
    nx, ny = max(1, int(round(cu))), max(1, int(round(cv)))
    pad = 2
    g = rng.standard_normal((ny + (0 if periodic_v else 2 * pad), nx + (0 if periodic_u else 2 * pad)))
    g = g.astype(np.float32)
    if periodic_u:
        g = np.concatenate([g[:, -pad:], g, g[:, :pad]], axis=1)
    if periodic_v:
        g = np.concatenate([g[-pad:], g, g[:pad]], axis=0)
    # Resize the padded lattice so that the central nx x ny cells span exactly (w, h).
    big_w, big_h = int(round(w * (nx + 2 * pad) / nx)), int(round(h * (ny + 2 * pad) / ny))
    up = cv2.resize(g, (big_w, big_h), interpolation=cv2.INTER_CUBIC)
    x0, y0 = int(round(w * pad / nx)), int(round(h * pad / ny))
    return up[y0:y0 + h, x0:x0 + w].astype(np.float64)


def fbm2d(rng: np.random.Generator, shape: tuple[int, int], cells: float, octaves: int = 4, gain: float = 0.5,
          aspect: float = 1.0, periodic_u: bool = False, periodic_v: bool = False) -> np.ndarray:
    """Fractal sum of :func:`noise2d` octaves, normalised to mean 0, std 1.

    ``aspect``: lattice cells along v per cell along u (>1: features stretched along u).
    """
    out = np.zeros(shape)
    amp = 1.0
    for o in range(octaves):
        c = cells * 2 ** o
        out += amp * noise2d(rng, shape, (c, max(1.0, c * aspect)), periodic_u, periodic_v)
        amp *= gain
    return _normalise(out)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


#: std of the interpolated unit-variance lattice (averaged over positions), for unit output std
_STD = {1: (2.0 / 3.0) ** 1.5, 3: 0.81}
_MAX_LATTICE = 2_000_000
_WRAP = 64  # side of the wrapped lattice used for fine noise over large extents


def noise3d(rng: np.random.Generator, points: np.ndarray, cell: float,
            stretch: tuple[float, float, float] = (1.0, 1.0, 1.0), octaves: int = 1, gain: float = 0.5,
            rotate: bool = True, order: int = 3) -> np.ndarray:
    """(N,) solid value noise at ``points`` (N,3), lattice spacing ``cell`` (same units as points).

    ``stretch`` scales the lattice spacing per axis of the points' frame (e.g.
    ``(8,1,1)`` gives streaks along x: brushed metal, wood grain). Each octave
    uses a randomly rotated lattice (unless the noise is stretched, which fixes
    the frame) so lattice axes do not show. ``order`` 3: cubic B-spline
    interpolation of a random lattice (smoothest); 1: trilinear, on a lattice
    that wraps every 64 cells when the extent is large (fine detail over big
    objects; also used when a cubic lattice would exceed 2M cells).
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) == 0:
        return np.zeros(0)
    out = np.zeros(len(p))
    amp, total = 1.0, 0.0
    st = np.asarray(stretch, dtype=np.float64)
    anisotropic = not np.allclose(st, st[0])
    for o in range(octaves):
        c = cell / 2 ** o
        q = p / st
        if rotate and not anisotropic:
            q = q @ _random_rotation(rng).T
        q = q / c
        lo = np.floor(q.min(0)) - 2
        dims = np.ceil(q.max(0) - lo).astype(np.int64) + 3
        if order == 3 and int(np.prod(dims)) <= _MAX_LATTICE:
            lattice = spline_filter(rng.standard_normal(tuple(int(d) for d in dims)), order=3)
            val = map_coordinates(lattice, (q - lo).T, order=3, prefilter=False, mode="nearest") / _STD[3]
        else:  # trilinear on a (wrapped, if large) lattice
            shape = tuple(int(min(d, _WRAP)) for d in dims)
            lattice = rng.standard_normal(shape)
            if any(d > _WRAP for d in dims):
                val = map_coordinates(lattice, ((q - lo) % _WRAP).T, order=1, mode="grid-wrap")
            else:
                val = map_coordinates(lattice, (q - lo).T, order=1, mode="nearest")
            val = val / _STD[1]
        out += amp * val
        total += amp * amp
        amp *= gain
    return out / np.sqrt(total)


def fbm3d(rng: np.random.Generator, points: np.ndarray, cell: float, octaves: int = 4, gain: float = 0.5,
          stretch: tuple[float, float, float] = (1.0, 1.0, 1.0), order: int = 3) -> np.ndarray:
    """Fractal solid noise, normalised over ``points`` to mean 0, std 1 (``order`` as :func:`noise3d`)."""
    if len(points) == 0:
        return np.zeros(0)
    return _normalise(noise3d(rng, points, cell, stretch, octaves, gain, order=order))


def smoothstep(e0: float, e1: float, x) -> np.ndarray:
    t = np.clip((np.asarray(x, dtype=np.float64) - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)
