"""Quick shaded views of meshes for contact sheets (matplotlib, painter's algorithm).

Good enough to judge shapes, poses and contacts at a glance; the real images come
from the Blender renderer.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.collections import PolyCollection
from scipy.spatial.transform import Rotation

LIGHT = np.array([0.35, 0.55, 0.76])


@dataclass
class MeshLayer:
    """One mesh to draw: verts (V,3) metres, faces (F,3), RGB colour in [0,1] per mesh or (F,3) per face."""

    verts: np.ndarray
    faces: np.ndarray
    color: tuple[float, float, float] | np.ndarray = (0.85, 0.65, 0.55)


def view_rotation(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Rotation taking world points into a view frame (x right, y up, z toward the viewer)."""
    return Rotation.from_euler("xy", [elevation_deg, -azimuth_deg], degrees=True).as_matrix()


def draw_meshes(ax, layers: list[MeshLayer], rotation: np.ndarray, title: str | None = None,
                center: np.ndarray | None = None, half_extent: float | None = None) -> None:
    """Draw meshes into a matplotlib axis, depth-sorted, Lambert-shaded in the view frame."""
    polys, colors, depths = [], [], []
    all_v = np.concatenate([l.verts for l in layers])
    if center is None:
        center = 0.5 * (all_v.min(0) + all_v.max(0))
    for layer in layers:
        v = (layer.verts - center) @ rotation.T
        tri = v[layer.faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
        shade = 0.25 + 0.75 * np.clip(n @ LIGHT, 0, 1)
        col = np.asarray(layer.color, dtype=float)
        col = np.broadcast_to(col, (len(layer.faces), 3)) if col.ndim == 1 else col
        visible = n[:, 2] > -0.05  # back faces are hidden by the front ones anyway
        polys.append(tri[visible, :, :2])
        colors.append(np.clip(col[visible] * shade[visible, None], 0, 1))
        depths.append(tri[visible, :, 2].mean(1))
    polys_a = np.concatenate(polys)
    order = np.argsort(np.concatenate(depths))
    ax.add_collection(PolyCollection(polys_a[order], facecolors=np.concatenate(colors)[order], edgecolors="none",
                                     antialiased=False))
    if half_extent is None:
        half_extent = 0.55 * float(np.max(np.ptp(all_v, axis=0)))
    ax.set_xlim(-half_extent, half_extent)
    ax.set_ylim(-half_extent, half_extent)
    ax.set_aspect("equal")
    ax.axis("off")
    if title:
        ax.set_title(title, fontsize=7)
