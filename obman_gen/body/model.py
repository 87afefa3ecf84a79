"""The body model: a skinned, segmented, UV-mapped human that holds the hand, posed by its rig.

The embedded body is one (:mod:`.build` makes it; :mod:`.body_file` loads the shipped one). Its
mesh is one closed genus-0 surface with no right hand: the right forearm ends in a cap hidden
inside the mounted hand's wrist stump.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import rig
from .wrist import WristProfile


@dataclass
class BodyModel:
    """A posable body. Arrays are float64 metres in the body frame (SMPL's: +y up, facing +z,
    +x the body's left; pelvis joint at the origin; T-pose at rest)."""

    v_template: np.ndarray        # (V,3)
    faces: np.ndarray             # (F,3) int64, outward (counter-clockwise) winding
    joint_names: tuple[str, ...]  # SMPL order, 23 joints (no right hand)
    parents: np.ndarray           # (J,) int64, -1 for the root
    rest_joints: np.ndarray       # (J,3)
    weights: np.ndarray           # (V,J), rows sum to 1
    face_labels: np.ndarray       # (F,) int64 part ids of BODY_PART_LABELS (1..24)
    vt: np.ndarray                # (T,2) texture coordinates
    ft: np.ndarray                # (F,3) int64 indices into vt
    face_region: np.ndarray       # (F,) '<U8': 'skin' | 'clothing'
    face_mask: np.ndarray         # (F,) bool: the facial area (its own UV chart, uv_layout['face'])
    face_garment: np.ndarray      # (F,) '<U8': 'skin' | 'shirt' | 'trousers' | 'shoes'
    uv_layout: dict[str, tuple[float, float, float, float]]  # chart -> (u0, v0, u1, v1)
    hand_mount: np.ndarray        # (4,4): hand-local (wrist-relative) coords -> right-wrist rest frame
    scale: float                  # body size relative to the design body (hand length / 0.186 m)
    extras: dict[str, Any] = field(default_factory=dict)

    # ---- conveniences ------------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def joint_index(self, name: str) -> int:
        return self.joint_names.index(name)

    @property
    def face_uv(self) -> tuple[float, float, float, float]:
        """The face chart's (u0, v0, u1, v1) tile in the texture atlas."""
        return self.uv_layout["face"]

    @property
    def stature(self) -> float:
        """Standing height (m): ground to the top of the head."""
        return float(self.v_template[:, 1].max() - self.v_template[:, 1].min())

    # ---- posing ------------------------------------------------------------------------------
    def pose(self, body_pose: np.ndarray, root_rot: np.ndarray | None = None,
             root_trans: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose the body by LBS.

        Args:
            body_pose: (B,J,3) or (J,3) axis-angle per joint in its parent's frame (zeros: T-pose).
            root_rot: (B,3) axis-angle, root_trans (B,3) m: world = R(root_rot) @ x + root_trans,
                applied after the joint rotations, about the pelvis joint (the origin).

        Returns:
            verts (B,V,3), joints (B,J,3) posed joint positions, transforms (B,J,4,4) joint world
            transforms (rotation relative to rest, translation = posed joint position).
        """
        G = rig.forward_kinematics(self.rest_joints, self.parents, body_pose, root_rot, root_trans)
        verts = rig.skin(self.v_template, self.weights, self.rest_joints, G)
        return verts, G[:, :, :3, 3].copy(), G

    def right_wrist_frame(self, transforms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World frame (R, t) at the right wrist that the hand's local coordinates map through
        (see :func:`.attach.right_wrist_frame`)."""
        from .attach import right_wrist_frame

        return right_wrist_frame(transforms, self.hand_mount)

    def joint_transforms(self, body_pose: np.ndarray, root_rot: np.ndarray | None = None,
                         root_trans: np.ndarray | None = None) -> np.ndarray:
        """(B,J,4,4) joint world transforms only (no skinning; cheap)."""
        return rig.forward_kinematics(self.rest_joints, self.parents, body_pose, root_rot, root_trans)


def wrist_profile_of(body: BodyModel) -> WristProfile:
    p = body.extras["wrist_profile"]
    return WristProfile(float(p["x_seam"]), np.asarray(p["centre"]), np.asarray(p["radii"]),
                        None if p.get("lift") is None else np.asarray(p["lift"]))
