"""Triangle mesh of the body's implicit skin: sparse grid sampling, marching cubes, decimation, remeshing.

The field is sampled on a coarse grid first; only the coarse cells the surface
can pass through are refined to the fine grid (the rest of the fine grid takes
the trilinearly upsampled coarse values, whose sign is all marching cubes needs
there). The marching-cubes mesh is decimated by quadric error and then remeshed
adaptively (:func:`obman_gen.geometry.meshing.remesh`, as the embedded hand) with every vertex on the
zero set: short edges on the face, the hands and the right wrist seam, longer on
the trunk and legs.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import trimesh

from obman_gen.geometry.meshing import closed_genus0, decimate_closed, iso_surface, project_onto, remesh, unit_rows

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


def extract_mesh(field: BodySDF, h: Callable[[np.ndarray], np.ndarray], spacing: float = 0.006,
                 decimate_faces: int = 20000, remesh_iters: int = 3) -> trimesh.Trimesh:
    """Closed, outward-oriented, genus-0 skin mesh with edge lengths about ``h(x)`` (m)."""
    mesh = decimate_closed(iso_surface(*sample_grid(field, spacing), spacing), decimate_faces)
    normal = lambda p: unit_rows(field.gradient(p))  # noqa: E731
    # one relaxation per sweep, flips every other sweep: at this face count the flips' Python loop dominates
    v, f = remesh(mesh.vertices, mesh.faces, h, lambda p: project_onto(field, p, iters=2), normal, remesh_iters,
                  relax_steps=1, flip_every=2)
    v = project_onto(field, v, iters=2)
    out = closed_genus0(v, f)
    if out is None:
        raise RuntimeError("remeshing broke the body mesh's manifoldness")
    if out.volume < 0:
        out.invert()
    return out
