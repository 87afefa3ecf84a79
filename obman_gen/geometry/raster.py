"""A z-buffer rasteriser of triangle meshes: label and depth images at pixel centres (pure numpy).

Conventions (those of :mod:`render.blender_scene` and Cycles): Blender camera frame (metres, x right,
y up, looking down -z), a pinhole camera given by its ``width``, ``height``, ``focal``, ``cx``, ``cy``
(pixels; :class:`obman_gen.scene.Camera` is one); pixel (i, j) covers image coordinates
[j, j+1) x [i, i+1) and is sampled at its centre (j + 0.5, i + 0.5). Both faces of a triangle are
drawn (Cycles renders back faces too). The renderer's pre-pass predicts Cycles' label pass with it;
``verify`` checks a dataset's depth images against its posed meshes with it.
"""
from __future__ import annotations

from typing import Protocol, Sequence

import numpy as np


class PinholeCamera(Protocol):
    """What the rasteriser reads of a camera (pixels)."""

    width: int
    height: int
    focal: float
    cx: float
    cy: float


NEAR = 0.01  # m, the engine camera's clip_start
_CHUNK = 1 << 18  # candidate pixels per vectorised batch (bounds the temporary arrays)


def rasterize(vertices: Sequence[np.ndarray], faces: Sequence[np.ndarray], face_labels: Sequence[np.ndarray],
              camera: PinholeCamera, layers: Sequence[Sequence[bool]] | None = None,
              window: tuple[int, int, int, int] | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Label and depth images of triangle meshes seen by ``camera``.

    Args:
        vertices: per mesh (V,3) camera-frame vertices (m).
        faces: per mesh (F,3) vertex indices.
        face_labels: per mesh (F,) label of each face (uint8 range).
        camera: the intrinsics and image size.
        layers: images to make from the same fragments, each a per-mesh "shown" flag (default: one
            image of every mesh).
        window: (row0, row1, col0, col1), inclusive: only these pixels are drawn (the rest stay
            empty), and triangles outside them cost nothing. Default: the whole image.
    Returns:
        per layer, labels (H,W) uint8 (0 where nothing is hit) and depth (H,W) float32 planar
        camera-z distance (m, positive; np.inf where nothing is hit).
    """
    layers = [[True] * len(vertices)] if layers is None else [list(x) for x in layers]
    w, h = int(camera.width), int(camera.height)
    r0, r1, c0, c1 = (0, h - 1, 0, w - 1) if window is None else (max(0, int(window[0])), min(h - 1, int(window[1])),
                                                                max(0, int(window[2])), min(w - 1, int(window[3])))
    us, vs, zs, labs, mids = [], [], [], [], []
    for mi, (vert, f, lab) in enumerate(zip(vertices, faces, face_labels)):
        vert, f = np.asarray(vert, np.float64), np.asarray(f, np.int64)
        if not len(f):
            continue
        z = -vert[:, 2]  # positive distance in front of the camera
        with np.errstate(divide="ignore", invalid="ignore"):
            u = camera.focal * vert[:, 0] / z + camera.cx  # pixel coordinates of the vertices
            v = -camera.focal * vert[:, 1] / z + camera.cy
        # Cull before any per-triangle work: behind the near plane (a body that reaches it is
        # rejected before, see covers_camera) or with every corner beyond one edge of the window
        # (Cohen-Sutherland outcodes: a bit per side, per vertex).
        code = ((z <= NEAR) * 16 | (u < c0 + 0.5) * 1 | (u > c1 + 0.5) * 2 | (v < r0 + 0.5) * 4
                | (v > r1 + 0.5) * 8).astype(np.uint8)
        cf = code[f]
        keep = ((cf[:, 0] & cf[:, 1] & cf[:, 2]) == 0) & ((cf[:, 0] | cf[:, 1] | cf[:, 2]) & 16 == 0)
        labs.append(np.broadcast_to(np.asarray(lab, np.int64), (len(f),))[keep])
        f = f[keep]
        uf, vf, zf = u[f], v[f], z[f]
        us.append(uf)
        vs.append(vf)
        zs.append(zf)
        mids.append(np.full(len(f), mi))
    if not us or not sum(len(x) for x in us):
        return [(np.zeros((h, w), np.uint8), np.full((h, w), np.inf, np.float32)) for _ in layers]
    u, v, z, lab, mid = (np.concatenate(x) for x in (us, vs, zs, labs, mids))  # (T,3) corners; (T,) labels, meshes
    # Pixels whose centres lie in the triangle's bounding box.
    j0 = np.clip(np.ceil(u.min(1) - 0.5), c0, c1 + 1).astype(np.int64)
    j1 = np.clip(np.floor(u.max(1) - 0.5), c0 - 1, c1).astype(np.int64)
    i0 = np.clip(np.ceil(v.min(1) - 0.5), r0, r1 + 1).astype(np.int64)
    i1 = np.clip(np.floor(v.max(1) - 0.5), r0 - 1, r1).astype(np.int64)
    area2 = (u[:, 1] - u[:, 0]) * (v[:, 2] - v[:, 0]) - (u[:, 2] - u[:, 0]) * (v[:, 1] - v[:, 0])
    ok = (j1 >= j0) & (i1 >= i0) & (np.abs(area2) > 1e-12)
    u, v, z, lab, mid, j0, j1, i0, i1, area2 = (x[ok] for x in (u, v, z, lab, mid, j0, j1, i0, i1, area2))
    shown = np.array(layers, bool)[:, mid]  # (L,T) is triangle t drawn in layer l
    # Edge functions and 1/z as affine functions of the pixel centre (x, y) relative to the box corner:
    # b_k = A_k x + B_k y + C_k (barycentric weight of corner k), 1/z = sum_k b_k / z_k.
    x0, y0 = j0 + 0.5, i0 + 0.5
    coef = np.empty((len(u), 3, 3))
    for k in range(3):
        m, n = (k + 1) % 3, (k + 2) % 3
        coef[:, k, 0] = (v[:, m] - v[:, n])
        coef[:, k, 1] = (u[:, n] - u[:, m])
        coef[:, k, 2] = (u[:, m] - x0) * (v[:, n] - y0) - (u[:, n] - x0) * (v[:, m] - y0)
    coef /= area2[:, None, None]
    inv_z = np.einsum("tkc,tk->tc", coef, 1.0 / z)  # (T,3) the same form for 1/z
    # The z-buffer holds, per pixel, min over fragments of (depth bits << 8 | label): the nearest
    # fragment's depth and label in one np.minimum.at (positive float32s order as their bits).
    empty = np.iinfo(np.int64).max
    zbufs = [np.full(h * w, empty, np.int64) for _ in layers]
    # Triangles grouped by their box's width and height, each rounded up to a step of about 1.4x:
    # each group is one dense (T, BH, BW) broadcast, no per-pixel gathers.
    bw, bh = _step(j1 - j0 + 1), _step(i1 - i0 + 1)
    gkey = bh * (4 * max(w, h)) + bw
    cf32 = coef.astype(np.float32)
    order = np.argsort(gkey, kind="stable")
    starts = np.flatnonzero(np.r_[True, gkey[order][1:] != gkey[order][:-1]])
    for s0, s1 in zip(starts, np.r_[starts[1:], len(order)]):
        BH, BW = divmod(int(gkey[order[s0]]), 4 * max(w, h))
        sel = order[s0:s1]
        X = np.arange(BW, dtype=np.float32)[None, None, :]
        Y = np.arange(BH, dtype=np.float32)[None, :, None]
        per = max(1, _CHUNK // (BW * BH))
        for c in range(0, len(sel), per):
            tt = sel[c:c + per]
            cf = cf32[tt][:, :, :, None, None]  # (T,3,3,1,1)
            b0 = cf[:, 0, 0] * X + cf[:, 0, 1] * Y + cf[:, 0, 2]
            b1 = cf[:, 1, 0] * X + cf[:, 1, 1] * Y + cf[:, 1, 2]
            inside = (b0 >= 0) & (b1 >= 0) & (b0 + b1 <= 1)  # b2 = 1 - b0 - b1 >= 0
            q, dy, dx = np.nonzero(inside)
            tq = tt[q]
            ii, jj = i0[tq] + dy, j0[tq] + dx
            on = (ii <= r1) & (jj <= c1)  # boxes clipped at the window's far edges
            tq, ii, jj, dx, dy = tq[on], ii[on], jj[on], dx[on], dy[on]
            iz = inv_z[tq, 0] * dx + inv_z[tq, 1] * dy + inv_z[tq, 2]
            d = (1.0 / iz).astype(np.float32)
            key = (d.view(np.int32).astype(np.int64) << 8) | lab[tq]
            pix = ii * w + jj
            for zbuf, sh in zip(zbufs, shown):
                if sh.all():
                    np.minimum.at(zbuf, pix, key)
                else:
                    m = sh[tq]
                    np.minimum.at(zbuf, pix[m], key[m])
    out = []
    for zbuf in zbufs:
        hit = zbuf != empty
        labels = np.where(hit, zbuf & 0xFF, 0).astype(np.uint8)
        depth = np.where(hit, (zbuf >> 8).astype(np.int32).view(np.float32), np.float32(np.inf))
        out.append((labels.reshape(h, w), depth.reshape(h, w)))
    return out


_STEPS = np.unique(np.rint(1.41 ** np.arange(40)).astype(np.int64))


def _step(n: np.ndarray) -> np.ndarray:
    """Each size rounded up to the next of 1, 2, 3, 4, 6, 8, 11, 16, ... (steps of ~1.4x)."""
    return _STEPS[np.searchsorted(_STEPS, n)]
