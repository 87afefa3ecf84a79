"""Rasterising a mesh's UV triangles into texture space.

Convention (OBJ / Blender / OpenGL): ``u`` goes right and ``v`` goes *up*;
image row 0 is the top of the texture (v = 1). Texel ``(row r, col c)`` has its
centre at ``u = (c + 0.5) / W``, ``v = 1 - (r + 0.5) / H``.

:func:`rasterize_uv` finds, for every texel centre, the UV triangle that
covers it and the barycentric weights there; with those, any per-vertex
attribute (rest-pose 3-D position, normal, skinning weights…) can be
interpolated per texel, so painters can decide what to draw from the 3-D
surface rather than from the shape of the atlas.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt, map_coordinates


@dataclass
class UVRaster:
    """Texels covered by UV triangles (compact arrays, one entry per covered texel).

    Attributes:
        shape: (H, W) of the texture.
        rows, cols: (N,) texel indices of the covered texels.
        face: (N,) index of the covering triangle (row of ``ft`` / ``faces``).
        bary: (N,3) barycentric weights of the texel centre in that triangle.
    """

    shape: tuple[int, int]
    rows: np.ndarray
    cols: np.ndarray
    face: np.ndarray
    bary: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        """(H,W) bool, True on covered texels."""
        m = np.zeros(self.shape, dtype=bool)
        m[self.rows, self.cols] = True
        return m

    @property
    def uv(self) -> np.ndarray:
        """(N,2) UV coordinates of the texel centres."""
        h, w = self.shape
        return np.stack([(self.cols + 0.5) / w, 1.0 - (self.rows + 0.5) / h], axis=1)

    def interpolate(self, values: np.ndarray, corners: np.ndarray) -> np.ndarray:
        """Per-texel barycentric interpolation of per-vertex ``values`` (V,...) indexed by ``corners`` (F,3)."""
        vals = np.asarray(values)
        c = corners[self.face]  # (N,3)
        b = self.bary.reshape(self.bary.shape + (1,) * (vals.ndim - 1))
        return (vals[c[:, 0]] * b[:, 0] + vals[c[:, 1]] * b[:, 1] + vals[c[:, 2]] * b[:, 2])

    def to_image(self, values: np.ndarray, fill=0) -> np.ndarray:
        """Scatter (N,...) per-texel values into an (H,W,...) image (uncovered texels = ``fill``)."""
        vals = np.asarray(values)
        img = np.full(self.shape + vals.shape[1:], fill, dtype=vals.dtype)
        img[self.rows, self.cols] = vals
        return img

    def subset(self, sel: np.ndarray) -> "UVRaster":
        return UVRaster(self.shape, self.rows[sel], self.cols[sel], self.face[sel], self.bary[sel])


def rasterize_uv(vt: np.ndarray, ft: np.ndarray, shape: int | tuple[int, int],
                 priority: np.ndarray | None = None) -> UVRaster:
    """Which UV triangle covers each texel centre, and where (vectorised scan conversion).

    Args:
        vt: (T,2) UVs; ft: (F,3) indices into vt.
        shape: texture size (square) or (H, W).
        priority: optional (F,) or (F,3) per-corner key; where triangles overlap
            in UV, the texel goes to the one with the largest interpolated key
            (e.g. the outermost surface of a box projection). Without it the
            lowest face index wins.

    Returns:
        A :class:`UVRaster` with one entry per covered texel.
    """
    h, w = (shape, shape) if np.isscalar(shape) else tuple(int(s) for s in shape)
    vt = np.asarray(vt, dtype=np.float64)
    ft = np.asarray(ft, dtype=np.int64)
    # Texel-centre coordinates: column c has its centre at x = c, row r at y = r.
    xy = np.stack([vt[:, 0] * w - 0.5, (1.0 - vt[:, 1]) * h - 0.5], axis=1)
    tri = xy[ft]  # (F,3,2)
    x0 = np.clip(np.ceil(tri[..., 0].min(1) - 1e-9), 0, w - 1).astype(np.int64)
    x1 = np.clip(np.floor(tri[..., 0].max(1) + 1e-9), 0, w - 1).astype(np.int64)
    y0 = np.clip(np.ceil(tri[..., 1].min(1) - 1e-9), 0, h - 1).astype(np.int64)
    y1 = np.clip(np.floor(tri[..., 1].max(1) + 1e-9), 0, h - 1).astype(np.int64)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    den = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    bw = np.where(den != 0, np.maximum(x1 - x0 + 1, 0), 0)
    bh = np.where(den != 0, np.maximum(y1 - y0 + 1, 0), 0)
    n = bw * bh
    total = int(n.sum())
    if total == 0:
        e = np.zeros(0, dtype=np.int64)
        return UVRaster((h, w), e, e, e, np.zeros((0, 3)))
    # Barycentrics as affine functions of the texel centre, per face: l = A x + B y + C.
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(den != 0, 1.0 / den, 0.0)
    A1, B1 = (c[:, 1] - a[:, 1]) * inv, -(c[:, 0] - a[:, 0]) * inv
    C1 = -(a[:, 0] * A1 + a[:, 1] * B1)
    A2, B2 = -(b[:, 1] - a[:, 1]) * inv, (b[:, 0] - a[:, 0]) * inv
    C2 = -(a[:, 0] * A2 + a[:, 1] * B2)
    fid = np.repeat(np.arange(len(ft)), n)
    local = np.arange(total) - np.repeat(np.cumsum(n) - n, n)
    bwf = bw[fid]
    py = local // bwf
    px = local - py * bwf + x0[fid]
    py += y0[fid]
    l1 = A1[fid] * px + B1[fid] * py + C1[fid]
    l2 = A2[fid] * px + B2[fid] * py + C2[fid]
    l0 = 1.0 - l1 - l2
    eps = -1e-9
    inside = (l0 >= eps) & (l1 >= eps) & (l2 >= eps)
    fid, px, py = fid[inside], px[inside], py[inside]
    bary = np.clip(np.stack([l0[inside], l1[inside], l2[inside]], axis=1), 0.0, 1.0)
    bary /= bary.sum(1, keepdims=True)
    pix = py * w + px
    # Texels claimed by several triangles (shared edges, overlapping charts) keep one.
    dup = np.bincount(pix, minlength=h * w)[pix] > 1
    single = np.flatnonzero(~dup)
    multi = np.flatnonzero(dup)
    if len(multi):
        if priority is None:
            key = -fid[multi].astype(np.float64)  # lowest face index wins
        else:
            pr = np.asarray(priority, dtype=np.float64)
            key = pr[fid[multi]] if pr.ndim == 1 else np.einsum("nk,nk->n", pr[fid[multi]], bary[multi])
        order = np.lexsort((key, pix[multi]))
        pix_s = pix[multi][order]
        last = np.r_[pix_s[1:] != pix_s[:-1], True]  # largest key per texel
        single = np.concatenate([single, multi[order[last]]])
    sel = single[np.argsort(pix[single], kind="stable")]
    return UVRaster((h, w), py[sel], px[sel], fid[sel], bary[sel])


def fill_background(img: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Copy of ``img`` whose texels outside ``mask`` take the colour of the nearest texel inside.

    Keeps bilinear/mipmapped sampling at chart borders from blending in a
    background colour (the usual "edge padding" of texture atlases).
    """
    if mask.all() or not mask.any():
        return img.copy()
    _, (ri, ci) = distance_transform_edt(~mask, return_indices=True)
    return img[ri, ci]


def sample_texture(tex: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear lookup of an (H,W,C) texture at (N,2) UVs (same convention as above) -> (N,C) float."""
    h, w = tex.shape[:2]
    uv = np.asarray(uv, dtype=np.float64)
    x = uv[:, 0] * w - 0.5
    y = (1.0 - uv[:, 1]) * h - 0.5
    t = tex.astype(np.float64)
    if t.ndim == 2:
        return map_coordinates(t, [y, x], order=1, mode="nearest")
    return np.stack([map_coordinates(t[..., k], [y, x], order=1, mode="nearest") for k in range(t.shape[2])], 1)
