"""The body's per-sample colour atlas: skin and garments painted in the body's UV layout.

Garments are painted per *texel* from smooth per-vertex coverage fields (signed metres, > 0
where a garment covers the surface; :func:`obman_gen.body.regions.garment_fields`)
interpolated over each triangle, so a sleeve, collar or trouser hem is an iso-line that
crosses triangles instead of following their edges (the saw-tooth a per-face material
gives). Each edge is anti-aliased over ``soft`` texels of the atlas (measured with the field's
gradient in UV, so stretched charts alias no more than others). The part labels are untouched: they stay per face, on the materials.

:class:`BodyAtlas` does the per-layout work once (UV rasterisation, interpolation, edge
padding); :meth:`BodyAtlas.paint` is a few vectorised blends per sample.
"""
from __future__ import annotations

import numpy as np
from scipy.ndimage import distance_transform_edt

from .color import linear_to_srgb
from .uvraster import rasterize_uv


def _field_gradient_texels(vt: np.ndarray, ft: np.ndarray, face_values: np.ndarray, size: int) -> np.ndarray:
    """(F,G) magnitude of the gradient of each per-corner field across a face, per texel of UV.

    A field interpolated over a triangle is linear in its UVs; its change per texel is what an
    edge's anti-aliasing must be measured in (whatever the chart's stretch or anisotropy)."""
    t = vt[ft] * size  # (F,3,2)
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    d1, d2 = face_values[:, 1] - face_values[:, 0], face_values[:, 2] - face_values[:, 0]  # (F,G)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(np.abs(det) > 1e-12, 1.0 / det, np.inf)[:, None]
        gx = (d1 * e2[:, 1:2] - d2 * e1[:, 1:2]) * inv
        gy = (e1[:, 0:1] * d2 - e2[:, 0:1] * d1) * inv
        g = np.hypot(gx, gy)
    return np.where(np.isfinite(g), g, np.inf)


class BodyAtlas:
    """Garment coverage of a UV-mapped body, rasterised once; paints one texture per sample.

    Args:
        vt, ft: the body's UVs ((T,2), (F,3)).
        faces: the mesh's (F,3) vertex indices (``fields`` rows), face by face with ``ft``.
        fields: (V,G) signed coverage (m) of each garment, in painting order (later on top).
        size: atlas side in texels.
        soft: anti-aliasing width of a garment edge, in texels.

    Attributes:
        alpha: (G,H,W) float32 coverage of each garment per texel (edge-padded outside the charts).
        face_coverage: (F,G) largest coverage of each garment over a face's texels.
    """

    def __init__(self, vt: np.ndarray, ft: np.ndarray, faces: np.ndarray, fields: np.ndarray,
                 size: int = 512, soft: float = 0.6):
        fields = np.asarray(fields, dtype=np.float64)
        vt, ft = np.asarray(vt, dtype=np.float64), np.asarray(ft, dtype=np.int64)
        faces = np.asarray(faces, dtype=np.int64)
        self.size = int(size)
        r = self.raster = rasterize_uv(vt, ft, self.size)
        corner = fields[faces]  # (F,3,G)
        width = soft * _field_gradient_texels(vt, ft, corner, self.size)  # (F,G) field units per AA band
        f = r.interpolate(fields, faces)  # (N,G)
        with np.errstate(divide="ignore", invalid="ignore"):
            a = np.clip(0.5 + f / np.maximum(width[r.face], 1e-12), 0.0, 1.0).astype(np.float32)
        g = fields.shape[1]
        self.face_coverage = np.zeros((len(ft), g), dtype=np.float32)
        np.maximum.at(self.face_coverage, r.face, a)
        # The corners of faces too small to own a texel still sample the atlas: give them theirs.
        small = np.setdiff1d(np.arange(len(ft)), r.face)
        if len(small):
            self.face_coverage[small] = (corner[small] > 0).max(axis=1)
        alpha = np.zeros((g,) + r.shape, dtype=np.float32)
        alpha[:, r.rows, r.cols] = a.T
        _, (ri, ci) = distance_transform_edt(~r.mask, return_indices=True)
        self.alpha = np.ascontiguousarray(alpha[:, ri, ci])  # edge padding: bilinear lookups at chart borders

    def paint(self, skin_linear, fabrics: list[np.ndarray | None]) -> np.ndarray:
        """(H,W,3) uint8 sRGB atlas: ``skin_linear`` (linear RGB, Blender's Base Color space) where no
        garment covers, each fabric (uint8 sRGB, any size: resized to the atlas) where its garment does."""
        import cv2

        h = w = self.size
        skin = linear_to_srgb(np.clip(np.asarray(skin_linear, float).ravel()[:3], 0.0, 1.0)).astype(np.float32)
        img = np.empty((h, w, 3), dtype=np.float32)
        img[:] = skin * 255.0
        for a, fab in zip(self.alpha, fabrics):
            if fab is None or not a.any():
                continue
            fab = np.asarray(fab)[..., :3]
            if fab.shape[:2] != (h, w):
                interp = cv2.INTER_AREA if fab.shape[0] > h else cv2.INTER_LINEAR
                fab = cv2.resize(np.ascontiguousarray(fab), (w, h), interpolation=interp)
            img += a[..., None] * (fab.astype(np.float32) - img)
        return np.clip(img + 0.5, 0, 255).astype(np.uint8)
