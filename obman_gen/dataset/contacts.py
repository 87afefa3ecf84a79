"""Hand–object contact maps: exact signed distances between the posed hand and object.

Points and vertices are metres in one frame (the samples use the Blender camera frame). The
distances are :func:`obman_gen.geometry.distance.signed_distance`'s: exact Euclidean distances to
the closest point of the other mesh's triangle surface, negative inside (the sign from the closest
feature's angle-weighted pseudonormal: exact for the closed meshes the objects are; MANO, open at
the wrist, gets the side of its nearest surface).
"""
from __future__ import annotations

import numpy as np

from obman_gen.geometry.distance import signed_distance

#: A hand vertex is in contact when its signed distance to the object is below this (m).
CONTACT_THRESHOLD_M = 0.002


def contact_maps(hand_verts: np.ndarray, hand_faces: np.ndarray, obj_verts: np.ndarray, obj_faces: np.ndarray,
                 obj_points: np.ndarray) -> dict[str, np.ndarray]:
    """The sample's contact annotations (all in the frame of the inputs, metres):

    ``hand_obj_dist`` float32 (V,): each hand vertex's signed distance to the object surface;
    ``hand_contact`` bool (V,): ``hand_obj_dist < CONTACT_THRESHOLD_M``;
    ``obj_points_hand_dist`` float32 (P,): each object surface point's signed distance to the
    hand surface (``obj_points`` in ``surface_points.pkl`` order, posed like the object).
    """
    hd = signed_distance(hand_verts, obj_verts, obj_faces)
    od = signed_distance(obj_points, hand_verts, hand_faces)
    return {"hand_obj_dist": hd.astype(np.float32), "hand_contact": hd < CONTACT_THRESHOLD_M,
            "obj_points_hand_dist": od.astype(np.float32)}
