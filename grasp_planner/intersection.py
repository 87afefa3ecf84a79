"""Hand-object intersection volume (ObMan's "Intersection volume" metric).

Protocol (Hasson et al., CVPR 2019; DESIGN.md section 5): voxelise the object at
``pitch`` (0.5 cm in the paper), keep the voxel centres inside the object, and
count those that also lie inside the closed hand mesh; volume = count * pitch^3.

Grid used here: centred on the object's axis-aligned bounding box, with
``n_k = ceil(extent_k / pitch)`` cells along axis ``k`` (at least one), so the
centres are ``centre_k + (i - (n_k - 1) / 2) * pitch``. The grid therefore
moves with the object (a rigid translation of both meshes gives the same
answer); a rotation changes the sampling, as in any voxel metric. Only the
centres inside the overlap of the two bounding boxes are ray-tested -- the
others cannot be in both meshes -- so the result equals the full-grid count.

The inside tests are the ray-parity vote of :func:`obman_gen.geometry.distance.inside`.
The hand mesh must be closed: MANO's is open at the wrist, so its boundary
loops are capped first with :func:`grasp_planner.penetration.close_holes`
(a no-op on a closed mesh). Units: metres in, cubic metres out
(multiply by 1e6 for the paper's cm^3).
"""
from __future__ import annotations

import numpy as np

from grasp_planner.penetration import as_mesh_arrays, close_holes
from obman_gen.geometry.distance import inside

__all__ = ["object_voxel_grid", "intersection_volume"]


def _grid_axes(lo: np.ndarray, hi: np.ndarray, pitch: float) -> list[np.ndarray]:
    ext = hi - lo
    n = np.maximum(1, np.ceil(ext / pitch - 1e-9).astype(np.int64))
    cen = 0.5 * (lo + hi)
    return [cen[k] + (np.arange(n[k]) - (n[k] - 1) / 2.0) * pitch for k in range(3)]


def object_voxel_grid(obj_verts, obj_faces, pitch: float = 0.005) -> np.ndarray:
    """The ``(N,3)`` voxel centres (metres) inside the object, on the bbox-centred grid."""
    ov, of = as_mesh_arrays(obj_verts, obj_faces, "object")
    if not pitch > 0:
        raise ValueError(f"pitch must be positive, got {pitch}")
    axes = _grid_axes(ov.min(0), ov.max(0), float(pitch))
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return pts[inside(pts, ov, of)]


def intersection_volume(hand_verts, hand_faces, obj_verts, obj_faces, pitch: float = 0.005) -> float:
    """Volume (m^3) of object voxels at ``pitch`` whose centres are inside the hand.

    Both meshes in metres, the object watertight; the hand's open boundary
    loops (MANO's wrist) are capped before the inside test. Returns 0.0 when
    the bounding boxes do not overlap. See the module docstring for the grid.
    """
    hv, hf = as_mesh_arrays(hand_verts, hand_faces, "hand")
    ov, of = as_mesh_arrays(obj_verts, obj_faces, "object")
    pitch = float(pitch)
    if not pitch > 0:
        raise ValueError(f"pitch must be positive, got {pitch}")
    axes = _grid_axes(ov.min(0), ov.max(0), pitch)
    hlo, hhi = hv.min(0), hv.max(0)
    sub = [a[(a >= hlo[k]) & (a <= hhi[k])] for k, a in enumerate(axes)]
    if any(len(a) == 0 for a in sub):
        return 0.0
    pts = np.stack(np.meshgrid(*sub, indexing="ij"), axis=-1).reshape(-1, 3)
    in_obj = inside(pts, ov, of)
    pts = pts[in_obj]
    if len(pts) == 0:
        return 0.0
    cv, cf = close_holes(hv, hf)
    in_hand = inside(pts, cv, cf)
    return float(np.count_nonzero(in_hand)) * pitch**3
