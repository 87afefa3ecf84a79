"""Anatomical joint angles <-> MANO axis-angle, and forward kinematics of points.

A finger joint's local rotation (in its parent's frame, which at rest is the
template frame) is composed from angles about the joint's rest axes
``joint_axes[j] = (flexion f, abduction a, twist t)`` as

    R_j = R_f(theta_flex) @ R_a(theta_abd) @ R_t(theta_twist)

i.e. intrinsic flexion, then abduction about the once-rotated abduction axis,
then twist about the twice-rotated bone axis (scipy ``'XYZ'`` Euler angles in the
basis ``(f, a, t)``). Flexion is the outermost rotation, fixed to the parent bone
as in an anatomical MCP joint.
"""
from __future__ import annotations

import numpy as np

from obman_gen.geometry.kinematics import forward_kinematics

from ..kinematics import dofs_from_pose, finger_axes, pose_from_dofs  # noqa: F401  (re-exported)
from ..schema import N_JOINTS, PARENTS


def _euler_xyz(angles: np.ndarray) -> np.ndarray:
    """Rx(a) @ Ry(b) @ Rz(c) for angles (...,3) -> (...,3,3)."""
    ca, cb, cc = np.cos(angles[..., 0]), np.cos(angles[..., 1]), np.cos(angles[..., 2])
    sa, sb, sc = np.sin(angles[..., 0]), np.sin(angles[..., 1]), np.sin(angles[..., 2])
    R = np.empty(angles.shape[:-1] + (3, 3))
    R[..., 0, 0] = cb * cc
    R[..., 0, 1] = -cb * sc
    R[..., 0, 2] = sb
    R[..., 1, 0] = ca * sc + sa * sb * cc
    R[..., 1, 1] = ca * cc - sa * sb * sc
    R[..., 1, 2] = -sa * cb
    R[..., 2, 0] = sa * sc - ca * sb * cc
    R[..., 2, 1] = sa * cc + ca * sb * sc
    R[..., 2, 2] = ca * cb
    return R


def fk_dofs(J: np.ndarray, joint_axes: np.ndarray, angles: np.ndarray, points: np.ndarray,
            point_joint: np.ndarray) -> np.ndarray:
    """Posed points (B,P,3) for joint angles (B,15,3), root fixed at rest.

    The points move rigidly with their joints, as the hand's skinning moves a vertex weighted
    wholly to one joint when posed with ``pose_from_dofs(angles, joint_axes)``, without the
    axis-angle round trip.

    Args:
        J: (16,3) rest joints (m). joint_axes: (16,3,3) rows f, a, t per joint, rest frame.
        angles: (B,15,3) [flexion, abduction, twist] (rad) of joints 1..15.
        points: (P,3) rest positions (m); point_joint: (P,) joint each point moves with.
    """
    angles = np.asarray(angles, dtype=np.float64).reshape(-1, N_JOINTS - 1, 3)
    B = len(angles)
    basis = np.swapaxes(finger_axes(joint_axes), 1, 2)
    local = basis[None] @ _euler_xyz(angles) @ np.swapaxes(basis, 1, 2)[None]  # (B,15,3,3)
    root = np.broadcast_to(np.eye(3), (B, 1, 3, 3))
    Rg, tg = forward_kinematics(np.concatenate([root, local], axis=1), J, PARENTS)
    rel = points - J[point_joint]
    return np.einsum("bpij,pj->bpi", Rg[:, point_joint], rel) + tg[:, point_joint]
