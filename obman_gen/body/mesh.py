"""Triangle mesh of the body's implicit skin: sparse grid sampling, marching cubes, decimation, remeshing.

The field is sampled on a coarse grid first; only the coarse cells the surface
can pass through are refined to the fine grid (the rest of the fine grid takes
the trilinearly upsampled coarse values, whose sign is all marching cubes needs
there). The marching-cubes mesh is decimated by quadric error and then remeshed
adaptively (:func:`obman_gen.hand.embedded.remesh.remesh`) with every vertex on the
zero set: short edges on the face, the hands and the right wrist seam, longer on
the trunk and legs.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import trimesh
from skimage.measure import marching_cubes

from ..hand.embedded.remesh import collapse_short_edges, flip_edges, relax, split_long_edges
from ..hand.embedded.surface import _clean, _decimate, _unit_rows, project_onto
from .shape import BodySDF


def _upsample(vc: np.ndarray, factor: int) -> np.ndarray:
    """Trilinear upsampling of a grid by an integer factor ((n-1)*factor+1 nodes per axis)."""
    out = vc
    for axis in range(3):
        n = out.shape[axis]
        t = np.arange((n - 1) * factor + 1) / factor
        i0 = np.minimum(np.floor(t).astype(int), n - 2)
        w = (t - i0).astype(np.float32)
        shape = [1, 1, 1]
        shape[axis] = -1
        w = w.reshape(shape)
        out = np.take(out, i0, axis=axis) * (1 - w) + np.take(out, i0 + 1, axis=axis) * w
    return out


def sample_grid(field: BodySDF, spacing: float, coarse: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """(values (nx,ny,nz) float32, origin (3,)) of the field on a grid of step ``spacing``."""
    lo, hi = field.bounds()
    nc = np.ceil((hi - lo) / (coarse * spacing)).astype(int) + 1
    axes = [lo[i] + coarse * spacing * np.arange(nc[i]) for i in range(3)]
    Xc = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    vc = field(Xc).reshape(nc).astype(np.float32)
    fine = _upsample(vc, coarse)
    # Coarse cells the surface can pass through: a sign change among the corners, or a
    # corner within a cell diagonal of the surface (small features between the nodes).
    diag = np.sqrt(3.0) * coarse * spacing
    lo_c = np.full(nc - 1, np.inf, np.float32)
    hi_c = np.full(nc - 1, -np.inf, np.float32)
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                corner = vc[dx:nc[0] - 1 + dx, dy:nc[1] - 1 + dy, dz:nc[2] - 1 + dz]
                lo_c = np.minimum(lo_c, corner)
                hi_c = np.maximum(hi_c, corner)
    cells = np.argwhere(((lo_c < 0) & (hi_c > 0)) | (np.minimum(np.abs(lo_c), np.abs(hi_c)) < diag))
    mark = np.zeros(fine.shape, bool)
    for ox in range(coarse + 1):
        for oy in range(coarse + 1):
            for oz in range(coarse + 1):
                mark[cells[:, 0] * coarse + ox, cells[:, 1] * coarse + oy, cells[:, 2] * coarse + oz] = True
    idx = np.argwhere(mark)  # lexicographic, so sorted by x
    chunk = 500_000
    for s in range(0, len(idx), chunk):
        i = idx[s:s + chunk]
        fine[i[:, 0], i[:, 1], i[:, 2]] = field(lo + spacing * i).astype(np.float32)
    return fine, lo


def remesh(v: np.ndarray, f: np.ndarray, h: Callable[[np.ndarray], np.ndarray],
           project: Callable[[np.ndarray], np.ndarray], normal: Callable[[np.ndarray], np.ndarray],
           iters: int) -> tuple[np.ndarray, np.ndarray]:
    """The embedded hand's adaptive remeshing loop (:mod:`obman_gen.hand.embedded.remesh`'s
    operations), with one relaxation per sweep and edge flips on every other sweep and at
    the end: at the body's face count the flips' per-edge Python loop dominates."""
    v = project(v)
    for it in range(iters):
        v, f = split_long_edges(v, f, h)
        v = project(v)
        v, f = collapse_short_edges(v, f, h)
        if it % 2 == 0 or it == iters - 1:
            f = flip_edges(v, f)
        v = project(relax(v, f, normal))
    return v, f


def extract_mesh(field: BodySDF, h: Callable[[np.ndarray], np.ndarray], spacing: float = 0.006,
                 decimate_faces: int = 20000, remesh_iters: int = 3) -> trimesh.Trimesh:
    """Closed, outward-oriented, genus-0 skin mesh with edge lengths about ``h(x)`` (m)."""
    vol, lo = sample_grid(field, spacing)
    verts, faces, _, _ = marching_cubes(vol, level=0.0, spacing=(spacing,) * 3)
    mesh = trimesh.Trimesh(verts + lo, faces, process=True)
    mesh = max(mesh.split(only_watertight=False), key=lambda m: len(m.faces))
    if mesh.volume < 0:
        mesh.invert()
    mesh = _decimate(mesh, decimate_faces)
    normal = lambda p: _unit_rows(field.gradient(p))  # noqa: E731
    v, f = remesh(mesh.vertices, mesh.faces, h, lambda p: project_onto(field, p, iters=2), normal, remesh_iters)
    v = project_onto(field, v, iters=2)
    out = _clean(v, f)
    if out is None:
        raise RuntimeError("remeshing broke the body mesh's manifoldness")
    if out.volume < 0:
        out.invert()
    return out
