"""Which of the 21 hand keypoints the HO image shows, from its rendered depth and labels.

Pure numpy, array in, array out. A keypoint is looked up at the pixel holding its projection
(pixel i spans [i, i+1), as ``coords_2d``). Joints lie inside the hand, so the camera sees at
best the keypoint's *own skin*: the hand-mesh surface crossed nearest the keypoint on its ray
towards the camera (exact ray–triangle intersection with the posed hand mesh; a fingertip,
which is on the surface, has the skin in front of it or none). The rendered HO depth there (planar
camera z, m; 0 or inf = background) and the label there decide:

- ``OUT_OF_FRAME``: the projection is outside the image (or the keypoint behind the camera);
- ``OCCLUDED_OBJECT``: the object shows there, nearer than the keypoint;
- ``OCCLUDED_BODY``: a body part (any label but the object and this hand's two) shows there,
  more than ``SKIN_TOLERANCE_M`` nearer than the keypoint's own skin;
- ``SELF_OCCLUDED``: this hand shows there, more than ``SKIN_TOLERANCE_M`` nearer than the
  keypoint's own skin (another finger, the palm);
- ``VISIBLE``: otherwise: the camera sees the keypoint's own skin (or nothing in front of it).

``SKIN_TOLERANCE_M`` absorbs the pixel's footprint on a slanted surface and, with an SMPL+H
body, the few millimetres between the rendered SMPL+H hand and the annotated MANO hand.
"""
from __future__ import annotations

import numpy as np

from obman_gen.dataset.layout import LABEL_BACKGROUND, LABEL_OBJECT, SIDE_HAND_LABELS

VISIBLE, OCCLUDED_OBJECT, OCCLUDED_BODY, SELF_OCCLUDED, OUT_OF_FRAME = 0, 1, 2, 3, 4
NAMES = ("visible", "occluded_object", "occluded_body", "self_occluded", "out_of_frame")
#: How much nearer (m) than a keypoint's own skin the rendered surface must be to hide it.
SKIN_TOLERANCE_M = 0.005
_SELF_EPS = 1e-6  # ray parameter: hits this close to the keypoint are the keypoint (a surface vertex) itself


def keypoint_pixels(coords_2d: np.ndarray) -> np.ndarray:
    """(..., 21, 2) pixel coordinates (x right, y down) -> (..., 21, 2) int64 (column, row) of the
    pixel holding each point."""
    return np.floor(np.asarray(coords_2d, np.float64)).astype(np.int64)


def own_skin_depth(coords_3d: np.ndarray, hand_verts: np.ndarray, hand_faces: np.ndarray) -> np.ndarray:
    """(K,) camera depth (m, positive) of each keypoint's own skin: for a keypoint inside the hand
    mesh (an odd number of crossings on the segment from the camera centre to it; Möller–Trumbore
    against every face), the crossing nearest the keypoint; for one on the surface facing the
    camera (an even number), the keypoint's own depth.

    Args: coords_3d (K,3), hand_verts (V,3): Blender camera frame, m; hand_faces (F,3).
    """
    k = np.asarray(coords_3d, np.float64)
    tri = np.asarray(hand_verts, np.float64)[np.asarray(hand_faces, np.int64)]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]  # (F,3)
    h = np.cross(k[:, None, :], e2[None])  # (K,F,3): ray direction = the keypoint (origin at the camera)
    a = np.einsum("fi,kfi->kf", e1, h)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = 1.0 / a
        s = -tri[None, :, 0]  # origin − v0
        u = f * np.einsum("kfi,kfi->kf", np.broadcast_to(s, h.shape), h)
        q = np.cross(s, e1[None])  # (1,F,3)
        v = f * np.einsum("ki,kfi->kf", k, np.broadcast_to(q, h.shape))
        t = f * np.einsum("fi,kfi->kf", e2, np.broadcast_to(q, h.shape))
        hit = (np.abs(a) > 1e-18) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < 1 - _SELF_EPS)
    t_near = np.where(hit, t, 0.0).max(axis=1)  # the crossing nearest the keypoint (t = 1 at the keypoint)
    # An odd number of crossings: the keypoint is inside, and that crossing is its skin. An even one:
    # it is on the surface facing the camera (a fingertip), and is its own skin.
    # A ray through an edge or vertex hits each face there at the same t: count it once.
    ts = np.sort(np.where(hit, t, np.inf), axis=1)
    with np.errstate(invalid="ignore"):  # inf − inf past the last hit
        dup = (np.diff(ts, axis=1) < 1e-9) & np.isfinite(ts[:, 1:])
    inside = (hit.sum(axis=1) - dup.sum(axis=1)) % 2 == 1
    return -k[:, 2] * np.where(inside, t_near, 1.0)


def keypoint_visibility(coords_2d: np.ndarray, coords_3d: np.ndarray, depth_ho: np.ndarray,
                        labels_ho: np.ndarray, side: str, hand_verts: np.ndarray,
                        hand_faces: np.ndarray) -> np.ndarray:
    """(21,) uint8 visibility codes (see the module docstring) of one sample.

    Args:
        coords_2d (21,2): keypoints in pixels; coords_3d (21,3): keypoints, Blender camera frame, m.
        depth_ho (H,W): HO depth, planar camera-z distance in m, 0 or inf on background.
        labels_ho (H,W): HO segmentation labels (ObMan's values).
        side: 'right' | 'left', whose hand labels count as the hand's own.
        hand_verts (V,3), hand_faces (F,3): the annotated hand mesh (``verts_3d`` and its faces).
    """
    px = keypoint_pixels(coords_2d)
    z = -np.asarray(coords_3d, np.float64)[:, 2]  # depth in front of the camera
    hgt, wid = labels_ho.shape
    inside = (px[:, 0] >= 0) & (px[:, 0] < wid) & (px[:, 1] >= 0) & (px[:, 1] < hgt) & (z > 0)
    code = np.full(len(px), OUT_OF_FRAME, np.uint8)
    if not inside.any():
        return code
    col, row = px[inside, 0], px[inside, 1]
    d = np.asarray(depth_ho, np.float64)[row, col]
    d = np.where(np.isfinite(d) & (d > 0), d, np.inf)
    lab = np.asarray(labels_ho)[row, col].astype(np.int64)
    zi = z[inside]
    skin = own_skin_depth(np.asarray(coords_3d)[inside], hand_verts, hand_faces)
    hidden = d < skin - SKIN_TOLERANCE_M
    own = np.isin(lab, SIDE_HAND_LABELS[side])
    c = np.full(len(zi), VISIBLE, np.uint8)
    c[own & hidden] = SELF_OCCLUDED
    c[~own & (lab != LABEL_OBJECT) & (lab != LABEL_BACKGROUND) & hidden] = OCCLUDED_BODY
    c[(lab == LABEL_OBJECT) & (d < zi)] = OCCLUDED_OBJECT
    code[inside] = c
    return code
