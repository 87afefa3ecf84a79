"""Tight 2-D boxes of label masks, in pixels (x0, y0, x1, y1).

Edge convention, as ``coords_2d``: pixel (row i, column j) spans [j, j+1) × [i, i+1), so a box
is (min column, min row, max column + 1, max row + 1) and contains every pixel of its mask. An
empty mask gives NaNs. Pure numpy, array in, array out.
"""
from __future__ import annotations

import numpy as np

from obman_gen.dataset.layout import LABEL_OBJECT, SIDE_HAND_LABELS


def mask_box(mask: np.ndarray) -> np.ndarray:
    """(H,W) bool -> (4,) float32 tight box (x0, y0, x1, y1), NaN when the mask is empty."""
    rows, cols = np.any(mask, axis=1), np.any(mask, axis=0)
    if not rows.any():
        return np.full(4, np.nan, np.float32)
    r, c = np.flatnonzero(rows), np.flatnonzero(cols)
    return np.array([c[0], r[0], c[-1] + 1, r[-1] + 1], np.float32)


def sample_boxes(labels_ho: np.ndarray, labels_o: np.ndarray, side: str) -> dict[str, np.ndarray]:
    """A sample's boxes: ``hand_box`` (this hand's pixels visible in HO), ``obj_box`` (object pixels
    visible in HO), ``obj_box_amodal`` (the object's whole projection: its pixels in O, where the
    hand and body are hidden; clipped to the frame)."""
    return {"hand_box": mask_box(np.isin(labels_ho, SIDE_HAND_LABELS[side])),
            "obj_box": mask_box(labels_ho == LABEL_OBJECT),
            "obj_box_amodal": mask_box(labels_o == LABEL_OBJECT)}
