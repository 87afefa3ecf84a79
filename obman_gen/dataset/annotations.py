"""The annotations obman-gen adds to ObMan's meta, computed from what a sample stores: contact
maps (:mod:`.contacts`), keypoint visibility (:mod:`.keypoint_visibility`) and boxes
(:mod:`.boxes`). The renderer and ``verify`` call the same functions on the same stored values
(float32 meta arrays, the dataset's object model files, the EXR depth and the segmentation), so
verify's recomputation is a check of the files against each other.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from obman_gen.dataset.boxes import sample_boxes
from obman_gen.dataset.contacts import contact_maps
from obman_gen.dataset.keypoint_visibility import OUT_OF_FRAME, keypoint_visibility



def posed(points: np.ndarray, affine: np.ndarray) -> np.ndarray:
    """(N,3) normalised-model points moved by a sample's (4,4) ``affine_transform`` -> camera frame (m)."""
    A = np.asarray(affine, np.float64)
    return np.asarray(points, np.float64) @ A[:3, :3].T + A[:3, 3]


def contact_annotations(meta: dict[str, Any], hand_faces: np.ndarray, obj_verts: np.ndarray, obj_faces: np.ndarray,
                        surface_points: np.ndarray) -> dict[str, np.ndarray]:
    """Contact maps of a sample from its meta (``verts_3d``, ``affine_transform``) and its object's
    ``model_normalized`` vertices/faces and ``surface_points`` (normalised frame)."""
    A = meta["affine_transform"]
    return contact_maps(np.asarray(meta["verts_3d"], np.float64), hand_faces, posed(obj_verts, A), obj_faces,
                        posed(surface_points, A))


def image_annotations(meta: dict[str, Any], depth_ho: np.ndarray, labels_ho: np.ndarray,
                      labels_o: np.ndarray, hand_faces: np.ndarray) -> dict[str, np.ndarray]:
    """Keypoint visibility and boxes of a sample from its meta (``coords_2d``, ``coords_3d``,
    ``verts_3d``, ``side``), the hand model's faces, the HO depth (m) and the HO and O labels."""
    code = keypoint_visibility(meta["coords_2d"], meta["coords_3d"], depth_ho, labels_ho, meta["side"],
                               meta["verts_3d"], hand_faces)
    return {"keypoint_visibility": code, "keypoint_in_frame": code != OUT_OF_FRAME,
            **sample_boxes(labels_ho, labels_o, meta["side"])}
