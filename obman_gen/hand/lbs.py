"""Batched numpy MANO forward pass (``bs_type='lrotmin'``): blend shapes, then the shared
forward kinematics and linear blend skinning of :mod:`obman_gen.geometry.kinematics`.

All arrays are float64 metres; rotations are axis-angle (radians) in the parent
joint's frame, which in MANO is aligned with the template frame at rest.
"""
from __future__ import annotations

import numpy as np

from obman_gen.geometry.kinematics import forward_kinematics, linear_blend_skinning, rodrigues, to_homogeneous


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

    rot, joints = forward_kinematics(R, J, parents)
    verts = linear_blend_skinning(v_posed, weights, J, rot, joints)
    G = to_homogeneous(rot, joints)
    if trans is not None:
        trans = np.asarray(trans, dtype=np.float64)[:, None, :]
        verts = verts + trans
        joints = joints + trans
        G[:, :, :3, 3] += trans
    return verts, joints, G
