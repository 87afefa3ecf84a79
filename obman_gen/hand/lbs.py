"""Batched numpy linear blend skinning in MANO's formulation (``bs_type='lrotmin'``).

All arrays are float64 metres; rotations are axis-angle (radians) in the parent
joint's frame, which in MANO is aligned with the template frame at rest.
"""
from __future__ import annotations

import numpy as np


def rodrigues(rotvec: np.ndarray) -> np.ndarray:
    """Axis-angle (..., 3) -> rotation matrices (..., 3, 3); exact at angle 0."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    theta = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    small = theta < 1e-12
    axis = rotvec / np.where(small, 1.0, theta)
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zeros = np.zeros_like(x)
    K = np.stack([zeros, -z, y, z, zeros, -x, -y, x, zeros], axis=-1).reshape(rotvec.shape[:-1] + (3, 3))
    s = np.sin(theta)[..., None]
    c = np.cos(theta)[..., None]
    eye = np.broadcast_to(np.eye(3), K.shape)
    R = eye + s * K + (1.0 - c) * (K @ K)
    return np.where(small[..., None], eye, R)


def lbs(
    v_template: np.ndarray,
    shapedirs: np.ndarray,
    posedirs: np.ndarray,
    J_regressor: np.ndarray,
    weights: np.ndarray,
    parents: np.ndarray,
    pose: np.ndarray,
    betas: np.ndarray,
    trans: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose and shape a MANO-schema model.

    Args:
        v_template: (V,3) rest vertices.
        shapedirs: (V,3,S) shape blend shapes.
        posedirs: (V,3,9*(J-1)) pose-corrective blend shapes (on R - I of joints 1..J-1).
        J_regressor: (J,V) dense joint regressor.
        weights: (V,J) skinning weights, rows summing to 1.
        parents: (J,) parent index, -1 for the root.
        pose: (B,3J) absolute axis-angle of every joint, root first.
        betas: (B,S) shape coefficients.
        trans: (B,3) translation added last, or None.

    Returns:
        verts (B,V,3), joints (B,J,3) posed joint positions, transforms (B,J,4,4)
        world transforms of the joints (rotation and posed joint position).
    """
    pose = np.asarray(pose, dtype=np.float64)
    betas = np.asarray(betas, dtype=np.float64)
    B = pose.shape[0]
    n_v, n_j = v_template.shape[0], parents.shape[0]
    # Blend shapes as plain matrix products (BLAS), not einsum loops.
    v_shaped = v_template[None] + (betas @ shapedirs.reshape(n_v * 3, -1).T).reshape(B, n_v, 3)
    J = np.matmul(J_regressor[None], v_shaped)
    R = rodrigues(pose.reshape(B, n_j, 3))
    pose_feature = (R[:, 1:] - np.eye(3)).reshape(B, -1)
    v_posed = v_shaped + (pose_feature @ posedirs.reshape(n_v * 3, -1).T).reshape(B, n_v, 3)

    G = np.zeros((B, n_j, 4, 4))
    G[:, :, 3, 3] = 1.0
    for j in range(n_j):
        p = parents[j]
        if p < 0:
            G[:, j, :3, :3] = R[:, j]
            G[:, j, :3, 3] = J[:, j]
        else:
            G[:, j, :3, :3] = G[:, p, :3, :3] @ R[:, j]
            G[:, j, :3, 3] = G[:, p, :3, 3] + (G[:, p, :3, :3] @ (J[:, j] - J[:, p])[..., None])[..., 0]
    joints = G[:, :, :3, 3].copy()
    # Remove the rest-pose joint location so transforms act on rest-frame vertices.
    A = G[:, :, :3, :].copy()
    A[..., 3] -= (G[:, :, :3, :3] @ J[..., None])[..., 0]
    T = np.matmul(weights[None], A.reshape(B, n_j, 12)).reshape(B, n_v, 3, 4)
    verts = (T[..., :3] @ v_posed[..., None])[..., 0] + T[..., 3]
    if trans is not None:
        trans = np.asarray(trans, dtype=np.float64)[:, None, :]
        verts = verts + trans
        joints = joints + trans
        G[:, :, :3, 3] += trans
    return verts, joints, G
