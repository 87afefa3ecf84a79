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
    n_j = parents.shape[0]
    v_shaped = v_template[None] + np.einsum("vcs,bs->bvc", shapedirs, betas)
    J = np.einsum("jv,bvc->bjc", J_regressor, v_shaped)
    R = rodrigues(pose.reshape(B, n_j, 3))
    pose_feature = (R[:, 1:] - np.eye(3)).reshape(B, -1)
    v_posed = v_shaped + np.einsum("vcp,bp->bvc", posedirs, pose_feature)

    G = np.zeros((B, n_j, 4, 4))
    for j in range(n_j):
        local = np.zeros((B, 4, 4))
        local[:, :3, :3] = R[:, j]
        local[:, :3, 3] = J[:, j] - (J[:, parents[j]] if parents[j] >= 0 else 0.0)
        local[:, 3, 3] = 1.0
        G[:, j] = local if parents[j] < 0 else G[:, parents[j]] @ local
    joints = G[:, :, :3, 3].copy()
    # Remove the rest-pose joint location so transforms act on rest-frame vertices.
    A = G.copy()
    A[:, :, :3, 3] -= np.einsum("bjcd,bjd->bjc", G[:, :, :3, :3], J)
    T = np.einsum("vj,bjcd->bvcd", weights, A)
    verts = np.einsum("bvcd,bvd->bvc", T[:, :, :3, :3], v_posed) + T[:, :, :3, 3]
    if trans is not None:
        trans = np.asarray(trans, dtype=np.float64)[:, None, :]
        verts = verts + trans
        joints = joints + trans
        G[:, :, :3, 3] += trans
    return verts, joints, G
