"""Forward kinematics and linear blend skinning of the body (batched numpy).

Pose convention (SMPL's): ``body_pose`` (B,J,3) axis-angle rotation of every joint
in its parent's frame, which at rest is aligned with the body frame (zeros = the
T-pose template); the pelvis entry rotates the whole body about the pelvis joint.
``root_rot`` (B,3) and ``root_trans`` (B,3) then move the posed body rigidly:
world = R(root_rot) @ x + root_trans, about the body-frame origin (the pelvis joint).
"""
from __future__ import annotations

import numpy as np

from ..hand.lbs import rodrigues


def _batch(x: np.ndarray | None, B: int, shape: tuple[int, ...]) -> np.ndarray:
    if x is None:
        return np.zeros((B,) + shape)
    x = np.asarray(x, dtype=np.float64).reshape((-1,) + shape)
    return np.repeat(x, B, axis=0) if x.shape[0] == 1 and B > 1 else x


def forward_kinematics(rest_joints: np.ndarray, parents: np.ndarray, body_pose: np.ndarray,
                       root_rot: np.ndarray | None = None, root_trans: np.ndarray | None = None) -> np.ndarray:
    """(B,J,4,4) world transforms of the joints: rotation relative to rest and posed position.

    A rest-frame point p rigidly attached to joint j goes to G[j] @ [p - rest_joints[j], 1].
    """
    body_pose = np.asarray(body_pose, dtype=np.float64)
    if body_pose.ndim == 2:
        body_pose = body_pose[None]
    B, n_j = body_pose.shape[:2]
    R = rodrigues(body_pose)
    G = np.zeros((B, n_j, 4, 4))
    for j in range(n_j):
        local = np.zeros((B, 4, 4))
        local[:, :3, :3] = R[:, j]
        local[:, :3, 3] = rest_joints[j] - (rest_joints[parents[j]] if parents[j] >= 0 else 0.0)
        local[:, 3, 3] = 1.0
        G[:, j] = local if parents[j] < 0 else G[:, parents[j]] @ local
    root = np.tile(np.eye(4), (B, 1, 1))
    root[:, :3, :3] = rodrigues(_batch(root_rot, B, (3,)))
    root[:, :3, 3] = _batch(root_trans, B, (3,))
    return root[:, None] @ G


def skin(v_template: np.ndarray, weights: np.ndarray, rest_joints: np.ndarray, G: np.ndarray) -> np.ndarray:
    """(B,V,3) skinned vertices for joint world transforms G (B,J,4,4)."""
    A = G[:, :, :3, :].copy()
    A[:, :, :, 3] -= np.einsum("bjcd,jd->bjc", G[:, :, :3, :3], rest_joints)
    # Blend the (3,4) matrices per vertex, then apply: memory B*V*12.
    T = np.einsum("vj,bjcd->bvcd", weights, A)
    return np.einsum("bvcd,vd->bvc", T[..., :3], v_template) + T[..., 3]
