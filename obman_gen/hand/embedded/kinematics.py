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

from ..kinematics import _finger_axes, dofs_from_pose, pose_from_dofs  # noqa: F401  (re-exported)
from ..lbs import lbs
from ..schema import N_JOINTS, PARENTS


def posed_points(J: np.ndarray, pose45: np.ndarray, points: np.ndarray, point_joint: np.ndarray,
                 global_rot: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics of rigidly attached points, with the project's LBS.

    Args:
        J: (16,3) rest joints. pose45: (B,45) finger axis-angle.
        points: (P,3) rest positions; point_joint: (P,) joint each point moves with.
        global_rot: (B,3) root axis-angle, default zero.
    Returns:
        posed points (B,P,3) and posed joints (B,16,3).
    """
    pose45 = np.atleast_2d(np.asarray(pose45, dtype=np.float64))
    B = len(pose45)
    root = np.zeros((B, 3)) if global_rot is None else np.asarray(global_rot, dtype=np.float64)
    verts = np.concatenate([J, points])
    n = len(verts)
    W = np.zeros((n, N_JOINTS))
    W[np.arange(N_JOINTS), np.arange(N_JOINTS)] = 1.0
    W[N_JOINTS + np.arange(len(points)), point_joint] = 1.0
    reg = np.zeros((N_JOINTS, n))
    reg[np.arange(N_JOINTS), np.arange(N_JOINTS)] = 1.0
    v, joints, _ = lbs(verts, np.zeros((n, 3, 1)), np.zeros((n, 3, 9 * (N_JOINTS - 1))), reg, W, PARENTS,
                       np.concatenate([root, pose45], axis=1), np.zeros((B, 1)))
    return v[:, N_JOINTS:], joints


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
    """Posed points (B,P,3) for joint angles (B,15,3), root fixed; same result as
    ``posed_points(J, pose_from_dofs(angles, joint_axes), ...)`` without axis-angle round trips.
    """
    angles = np.asarray(angles, dtype=np.float64).reshape(-1, N_JOINTS - 1, 3)
    B = len(angles)
    basis = np.swapaxes(_finger_axes(joint_axes), 1, 2)
    local = basis[None] @ _euler_xyz(angles) @ np.swapaxes(basis, 1, 2)[None]  # (B,15,3,3)
    Rg = np.empty((B, N_JOINTS, 3, 3))
    tg = np.empty((B, N_JOINTS, 3))
    Rg[:, 0] = np.eye(3)
    tg[:, 0] = J[0]
    for j in range(1, N_JOINTS):
        p = PARENTS[j]
        Rg[:, j] = Rg[:, p] @ local[:, j - 1]
        tg[:, j] = tg[:, p] + np.einsum("bij,j->bi", Rg[:, p], J[j] - J[p])
    rel = points - J[point_joint]
    return np.einsum("bpij,pj->bpi", Rg[:, point_joint], rel) + tg[:, point_joint]
