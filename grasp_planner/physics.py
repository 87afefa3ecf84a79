"""Physics checks for grasps, also the ObMan evaluation metrics (Hasson et al., CVPR 2019).

All lengths in metres (meshes as ``(V,3)`` float vertices and ``(F,3)`` int faces):

* :func:`penetration_depth` (m) -- max distance to the object surface over the
  hand vertices inside the object; 0 if none (``grasp_planner.penetration``).
* :func:`intersection_volume` (m^3) -- object voxel centres at ``pitch``
  (0.005 m) inside the closed hand, times ``pitch**3`` (``grasp_planner.intersection``).
* :func:`simulation_displacement` (m) -- pybullet: static concave hand, 1 kg
  V-HACD object, 35 steps of 1/240 s under the given gravity; distance moved
  by the object's centre of mass (``grasp_planner.simulation``).

Helpers the grasp planner may reuse: :func:`mesh_contains` (ray-parity vote),
:func:`surface_distance` (exact, unsigned), :func:`close_holes` (cap MANO's wrist opening),
:func:`object_voxel_grid`. The signed distance is :func:`obman_gen.geometry.distance.signed_distance`
(negative inside).
The paper reports mm, cm^3 and mm: multiply by 1e3, 1e6, 1e3.
"""
from __future__ import annotations

from grasp_planner.intersection import intersection_volume, object_voxel_grid
from grasp_planner.penetration import (
    close_holes,
    mesh_contains,
    penetration_depth,
    surface_distance,
)
from grasp_planner.simulation import DEFAULT_VHACD_PARAMS, simulation_displacement, vhacd_decomposition

__all__ = [
    "penetration_depth",
    "intersection_volume",
    "simulation_displacement",
    "mesh_contains",
    "surface_distance",
    "close_holes",
    "object_voxel_grid",
    "vhacd_decomposition",
    "DEFAULT_VHACD_PARAMS",
]
