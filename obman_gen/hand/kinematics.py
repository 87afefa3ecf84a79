"""Anatomical joint frames and limits for models that do not ship them (the real MANO).

Each joint gets three unit axes in the rest frame — flexion (positive curls the
finger toward the palm), abduction, twist (along the bone) — and limits in
radians about them. The embedded hand stores its own; for MANO they are derived
from the rest joint positions so left and right models come out consistent.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from obman_gen.hand.schema import JOINT_NAMES, N_JOINTS as _N_JOINTS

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


# Joint angles <-> MANO axis-angle. A finger joint's local rotation is composed from angles
# about its rest axes (f, a, t) as R = R_f(flexion) @ R_a(abduction) @ R_t(twist): intrinsic
# 'XYZ' Euler angles in the basis (f, a, t), flexion outermost (fixed to the parent bone).
def finger_axes(joint_axes: np.ndarray) -> np.ndarray:
    """(15,3,3) axes of the finger joints 1..15 from (16,3,3) (or (15,3,3), returned as is)."""
    joint_axes = np.asarray(joint_axes, dtype=np.float64)
    return joint_axes[1:] if joint_axes.shape[0] == _N_JOINTS else joint_axes


def pose_from_dofs(angles: np.ndarray, joint_axes: np.ndarray) -> np.ndarray:
    """Joint angles (B,15,3) [flexion, abduction, twist] (rad) -> (B,45) MANO axis-angle.

    Args:
        angles: (B,15,3) or (15,3), joints 1..15 in MANO order.
        joint_axes: (16,3,3) (or (15,3,3) for joints 1..15), rows f, a, t in the rest frame.
    Returns:
        (B,45) axis-angle of joints 1..15 in their parent frames (a (45,) for a (15,3) input).
    """
    angles = np.asarray(angles, dtype=np.float64)
    single = angles.ndim == 2
    angles = angles.reshape(-1, _N_JOINTS - 1, 3)
    basis = np.swapaxes(finger_axes(joint_axes), 1, 2)  # (15,3,3): columns f, a, t
    local = Rotation.from_euler("XYZ", angles.reshape(-1, 3)).as_matrix().reshape(-1, _N_JOINTS - 1, 3, 3)
    R = basis[None] @ local @ np.swapaxes(basis, 1, 2)[None]
    out = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(-1, 3 * (_N_JOINTS - 1))
    return out[0] if single else out


def dofs_from_pose(pose: np.ndarray, joint_axes: np.ndarray) -> np.ndarray:
    """Inverse of :func:`pose_from_dofs`: (B,45) axis-angle -> (B,15,3) angles (rad)."""
    pose = np.asarray(pose, dtype=np.float64)
    single = pose.ndim == 1
    pose = pose.reshape(-1, _N_JOINTS - 1, 3)
    basis = np.swapaxes(finger_axes(joint_axes), 1, 2)
    R = Rotation.from_rotvec(pose.reshape(-1, 3)).as_matrix().reshape(-1, _N_JOINTS - 1, 3, 3)
    local = np.swapaxes(basis, 1, 2)[None] @ R @ basis[None]
    out = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_euler("XYZ").reshape(-1, _N_JOINTS - 1, 3)
    return out[0] if single else out
