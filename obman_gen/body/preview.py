"""Quick matplotlib previews of the posed body holding the hand (painter's algorithm, Lambert
shading, faces coloured by part label or by skin/clothing region)."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..viz.mesh_view import MeshLayer, draw_meshes

HAND_COLOR = (0.95, 0.55, 0.45)


def label_colors(labels: np.ndarray) -> np.ndarray:
    """(F,3) a distinct colour per part id (1..24)."""
    import matplotlib

    cmap = matplotlib.colormaps["tab20"]
    pal = np.array([cmap(i % 20)[:3] for i in range(25)])
    pal[20] = (0.55, 0.35, 0.75)  # leftForeArm... keep 19/20/21/23 apart
    pal[23] = (0.85, 0.85, 0.30)
    return pal[np.asarray(labels)]


def region_colors(body) -> np.ndarray:
    col = np.where((body.face_region == "skin")[:, None], [[0.93, 0.74, 0.62]], [[0.30, 0.42, 0.62]])
    col[body.face_mask] = (0.98, 0.62, 0.55)
    return col


def body_frame_rotation(transforms: np.ndarray) -> np.ndarray:
    """World -> view rotation that shows the posed body upright from the front (pelvis frame)."""
    return transforms[0, :3, :3].T


def save_views(path: str | os.PathLike, body, verts: np.ndarray, hand_verts: np.ndarray | None,
               hand_faces: np.ndarray | None, rotations: list[tuple[str, np.ndarray]], color: str = "labels",
               zoom: tuple[np.ndarray, float] | None = None, size: float = 4.0) -> Path:
    """Save one row of views. ``rotations``: (title, world->view rotation) per panel;
    ``zoom``: (world centre, half extent) to crop all panels on."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = label_colors(body.face_labels) if color == "labels" else region_colors(body)
    layers = [MeshLayer(verts, body.faces, cols)]
    if hand_verts is not None:
        layers.append(MeshLayer(hand_verts, hand_faces, HAND_COLOR))
    fig, axes = plt.subplots(1, len(rotations), figsize=(size * len(rotations), size))
    axes = np.atleast_1d(axes)
    for ax, (title, R) in zip(axes, rotations):
        if zoom is None:
            draw_meshes(ax, layers, R, title=title)
        else:
            draw_meshes(ax, layers, R, title=title, center=zoom[0], half_extent=zoom[1])
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
