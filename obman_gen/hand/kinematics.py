"""Anatomical joint frames and limits for models that do not ship them (the real MANO).

Each joint gets three unit axes in the rest frame — flexion (positive curls the
finger toward the palm), abduction, twist (along the bone) — and limits in
radians about them. The embedded hand stores its own; for MANO they are derived
from the rest joint positions so left and right models come out consistent.
"""
from __future__ import annotations

import numpy as np

from obman_gen.hand.schema import JOINT_NAMES

# (flexion, abduction, twist) limits in radians per joint level; MCP/PIP/DIP for fingers,
# CMC/MCP/IP for the thumb. Broad anatomical ranges (hyperextension slightly allowed).
_FINGER_LIMITS = {
    1: ((-0.35, 1.6), (-0.35, 0.35), (-0.1, 0.1)),
    2: ((0.0, 1.9), (-0.05, 0.05), (-0.05, 0.05)),
    3: ((0.0, 1.4), (-0.05, 0.05), (-0.05, 0.05)),
}
_THUMB_LIMITS = {
    1: ((-0.6, 1.2), (-0.7, 0.7), (-0.6, 0.6)),
    2: ((-0.2, 1.0), (-0.2, 0.2), (-0.2, 0.2)),
    3: ((-0.3, 1.4), (-0.05, 0.05), (-0.05, 0.05)),
}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def derive_joint_axes(
    joints: np.ndarray, tips: dict[str, np.ndarray], side: str, joint_names: tuple[str, ...] = JOINT_NAMES
) -> tuple[np.ndarray, np.ndarray]:
    """Joint axes and limits from rest joint positions.

    Args:
        joints: (16,3) rest joint positions (metres, model frame).
        tips: finger name -> (3,) rest fingertip position (child of joint 3).
        side: 'right' or 'left' (the palm normal flips with handedness).

    Returns:
        axes (16,3,3) rows [flexion, abduction, twist]; limits (16,3,2) radians.
    """
    if side == "left":
        # Derive on the mirrored (right) skeleton, then mirror the axes as rotation
        # vectors (a -> -M a) so equal DOF angles give mirror-image poses.
        m = np.array([-1.0, 1.0, 1.0])
        axes, limits = derive_joint_axes(joints * m, {k: v * m for k, v in tips.items()}, "right", joint_names)
        axes = -axes * m
        axes[0] = np.eye(3)
        return axes, limits
    j = {n: joints[i] for i, n in enumerate(joint_names)}
    palmar = _unit(np.cross(j["index1"] - j["wrist"], j["pinky1"] - j["wrist"]))
    axes = np.zeros((len(joint_names), 3, 3))
    limits = np.zeros((len(joint_names), 3, 2))
    axes[0] = np.eye(3)
    limits[0] = [[-np.pi, np.pi]] * 3
    for i, name in enumerate(joint_names):
        if name == "wrist":
            continue
        finger, level = name[:-1], int(name[-1])
        child = tips[finger] if level == 3 else j[f"{finger}{level + 1}"]
        twist = _unit(child - joints[i])
        normal = palmar - np.dot(palmar, twist) * twist
        flex = _unit(np.cross(twist, _unit(normal)))
        abd = np.cross(twist, flex)
        axes[i] = np.stack([flex, abd, twist])
        limits[i] = (_THUMB_LIMITS if finger == "thumb" else _FINGER_LIMITS)[level]
    return axes, limits


def pose_from_dofs(angles: np.ndarray, joint_axes: np.ndarray) -> np.ndarray:
    """Angles about joint axes -> MANO axis-angle.

    Args:
        angles: (B,15,3) radians about each finger joint's [flexion, abduction, twist].
        joint_axes: (15,3,3) those axes (rows) for joints 1..15, rest frame.

    Returns:
        (B,45) axis-angle per joint; the rotation is R = R_flex · R_abd · R_twist.
    """
    from scipy.spatial.transform import Rotation

    from obman_gen.hand.lbs import rodrigues

    angles = np.asarray(angles, dtype=np.float64)
    B = angles.shape[0]
    R = np.broadcast_to(np.eye(3), (B, 15, 3, 3)).copy()
    for a in range(3):
        R = R @ rodrigues(angles[..., a, None] * joint_axes[:, a])
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(B, 45)
