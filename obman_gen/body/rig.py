"""Forward kinematics and linear blend skinning of the body (batched numpy), in the body's pose
convention on top of the shared :mod:`obman_gen.geometry.kinematics`.

Pose convention (SMPL's): ``body_pose`` (B,J,3) axis-angle rotation of every joint
in its parent's frame, which at rest is aligned with the body frame (zeros = the
T-pose template); the pelvis entry rotates the whole body about the pelvis joint.
``root_rot`` (B,3) and ``root_trans`` (B,3) then move the posed body rigidly:
world = R(root_rot) @ x + root_trans, about the body-frame origin (the pelvis joint).
"""
from __future__ import annotations

import numpy as np

from ..geometry import kinematics
from ..geometry.kinematics import rodrigues, to_homogeneous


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
    B = body_pose.shape[0]
    rot, pos = kinematics.forward_kinematics(rodrigues(body_pose), rest_joints, parents)
    # The root motion is applied to the posed body as a whole, after the chain.
    R0 = rodrigues(_batch(root_rot, B, (3,)))[:, None]
    return to_homogeneous(R0 @ rot, (R0 @ pos[..., None])[..., 0] + _batch(root_trans, B, (3,))[:, None])


def skin(v_template: np.ndarray, weights: np.ndarray, rest_joints: np.ndarray, G: np.ndarray) -> np.ndarray:
    """(B,V,3) skinned vertices for joint world transforms G (B,J,4,4) of :func:`forward_kinematics`."""
    return kinematics.linear_blend_skinning(v_template, weights, rest_joints, G[:, :, :3, :3], G[:, :, :3, 3])
