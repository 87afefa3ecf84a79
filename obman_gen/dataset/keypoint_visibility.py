"""Which of the 21 hand keypoints the HO image shows, from its rendered depth and labels.

Pure numpy, array in, array out. A keypoint is looked up at the pixel holding its projection
(pixel i spans [i, i+1), as ``coords_2d``); the rendered HO depth there (planar camera-z, m,
0 or inf = background) and the label there decide:

- ``OUT_OF_FRAME``: the projection is outside the image (or the keypoint behind the camera);
- ``OCCLUDED_OBJECT``: the object shows there, in front of the keypoint;
- ``OCCLUDED_BODY``: a body part other than this hand shows there, more than
  ``SURFACE_MARGIN_M`` in front of the keypoint;
- ``SELF_OCCLUDED``: this hand shows there, more than ``SURFACE_MARGIN_M`` in front of the
  keypoint (another finger, the palm);
- ``VISIBLE``: otherwise (the hand's own skin over the joint, or nothing in front).

Joints lie inside the fingers, so the hand's (and the wrist's forearm) surface over a visible
joint is up to a finger's half-thickness in front of it: ``SURFACE_MARGIN_M`` bounds that. The
object never covers the hand's skin over a joint it does not hide, so any object pixel in front
of the keypoint occludes it.
"""
from __future__ import annotations

import numpy as np

VISIBLE, OCCLUDED_OBJECT, OCCLUDED_BODY, SELF_OCCLUDED, OUT_OF_FRAME = 0, 1, 2, 3, 4
NAMES = ("visible", "occluded_object", "occluded_body", "self_occluded", "out_of_frame")
#: How far (m) the hand's own surface may lie in front of a keypoint that it does not hide.
SURFACE_MARGIN_M = 0.02
HAND_LABELS = {"right": (22, 24), "left": (21, 23)}  # palm, fingers
OBJECT_LABEL = 100


def keypoint_pixels(coords_2d: np.ndarray) -> np.ndarray:
    """(..., 21, 2) pixel coordinates (x right, y down) -> (..., 21, 2) int64 (column, row) of the
    pixel holding each point."""
    return np.floor(np.asarray(coords_2d, np.float64)).astype(np.int64)


def keypoint_visibility(coords_2d: np.ndarray, coords_3d: np.ndarray, depth_ho: np.ndarray,
                        labels_ho: np.ndarray, side: str) -> np.ndarray:
    """(21,) uint8 visibility codes (see the module docstring) of one sample.

    Args:
        coords_2d (21,2): keypoints in pixels; coords_3d (21,3): keypoints, Blender camera frame, m.
        depth_ho (H,W): HO depth, planar camera-z distance in m, 0 or inf on background.
        labels_ho (H,W): HO segmentation labels (ObMan's values).
        side: 'right' | 'left', whose hand labels count as the hand's own.
    """
    px = keypoint_pixels(coords_2d)
    z = -np.asarray(coords_3d, np.float64)[:, 2]  # depth in front of the camera
    hgt, wid = labels_ho.shape
    inside = (px[:, 0] >= 0) & (px[:, 0] < wid) & (px[:, 1] >= 0) & (px[:, 1] < hgt) & (z > 0)
    code = np.full(len(px), OUT_OF_FRAME, np.uint8)
    col, row = px[inside, 0], px[inside, 1]
    d = np.asarray(depth_ho, np.float64)[row, col]
    d = np.where(np.isfinite(d) & (d > 0), d, np.inf)
    lab = np.asarray(labels_ho)[row, col].astype(np.int64)
    zi = z[inside]
    own = np.isin(lab, HAND_LABELS[side])
    c = np.full(len(zi), VISIBLE, np.uint8)
    c[own & (d < zi - SURFACE_MARGIN_M)] = SELF_OCCLUDED
    c[~own & (lab != OBJECT_LABEL) & (lab != 0) & (d < zi - SURFACE_MARGIN_M)] = OCCLUDED_BODY
    c[(lab == OBJECT_LABEL) & (d < zi)] = OCCLUDED_OBJECT
    code[inside] = c
    return code
