"""Forward kinematics and linear blend skinning on a joint tree, batched, numpy or torch (layer 0).

Conventions (MANO's and SMPL's): joints are listed parents first (``parents[j] < j``, -1 for the
root); joint j's local rotation acts in its parent's frame, which at rest is aligned with the
model frame; a bone is the rest offset ``rest[j] - rest[parent]``. Joint j's world frame is

    rot[j] = rot[parent] @ local_rot[j]
    pos[j] = pos[parent] + rot[parent] @ (rest[j] - rest[parent])

(the root: ``rot = local_rot``, ``pos`` = its rest position or ``root_pos``), so a rest-frame point
p rigidly attached to joint j goes to ``rot[j] @ (p - rest[j]) + pos[j]``. Linear blend skinning
blends these rest-to-world affine maps per vertex with its joint weights.

Lengths are in the model's unit (metres throughout this project), angles in radians. Arrays are
numpy, or torch tensors for the differentiable hand layer: the same operations in the same
order either way (torch is imported only when a tensor is passed).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np


def _namespace(x: Any) -> Any:
    """``numpy`` for numpy arrays, ``torch`` for torch tensors."""
    if isinstance(x, np.ndarray):
        return np
    import torch

    if isinstance(x, torch.Tensor):
        return torch
    raise TypeError(f"expected a numpy array or a torch tensor, got {type(x).__name__}")


def rodrigues(rotvec: np.ndarray) -> np.ndarray:
    """Axis-angle (..., 3) radians -> rotation matrices (..., 3, 3) (numpy); exact at angle 0."""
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


def forward_kinematics(local_rot: Any, rest_joints: Any, parents: Sequence[int] | np.ndarray,
                       root_pos: Any | None = None) -> tuple[Any, Any]:
    """World rotations and positions of the joints of a tree.

    Args:
        local_rot: (..., J, 3, 3) rotation of each joint in its parent's frame (the root's: its
            world rotation, about its rest position).
        rest_joints: (..., J, 3) or (J, 3) rest joint positions, model frame.
        parents: (J,) parent index of each joint, ``parents[j] < j``, -1 for the root.
        root_pos: (..., 3) world position of the root joint; None: its rest position.

    Returns:
        rot (..., J, 3, 3) world rotations (relative to rest) and pos (..., J, 3) world joint
        positions; a rest-frame point p on joint j goes to ``rot[j] @ (p - rest_joints[j]) + pos[j]``.
    """
    xp = _namespace(local_rot)
    batch = tuple(local_rot.shape[:-3])
    if len(parents) != local_rot.shape[-3]:
        raise ValueError(f"{len(parents)} parents for {local_rot.shape[-3]} joint rotations")
    rots: list[Any] = []
    poss: list[Any] = []
    for j in range(len(parents)):
        p = int(parents[j])
        if p >= j:
            raise ValueError(f"joint {j}'s parent {p} does not come before it")
        if p < 0:
            rots.append(local_rot[..., j, :, :])
            poss.append(xp.broadcast_to(rest_joints[..., j, :] if root_pos is None else root_pos, batch + (3,)))
        else:
            rots.append(rots[p] @ local_rot[..., j, :, :])
            poss.append(poss[p] + (rots[p] @ (rest_joints[..., j, :] - rest_joints[..., p, :])[..., None])[..., 0])
    return xp.stack(rots, -3), xp.stack(poss, -2)


def linear_blend_skinning(verts: Any, weights: Any, rest_joints: Any, rot: Any, pos: Any) -> Any:
    """Skinned vertices for joint world frames from :func:`forward_kinematics`.

    Args:
        verts: (..., V, 3) or (V, 3) rest-frame vertices (blend shapes already added).
        weights: (V, J) skinning weights, rows summing to 1.
        rest_joints: (..., J, 3) or (J, 3) the rest joints the frames were posed from.
        rot: (..., J, 3, 3) and pos: (..., J, 3) joint world rotations and positions.

    Returns:
        (..., V, 3) posed vertices in the frames' world frame.
    """
    xp = _namespace(rot)
    batch = tuple(rot.shape[:-3])
    n_j, n_v = rot.shape[-3], weights.shape[0]
    # Each joint's rest -> world map as a (3,4) matrix [rot | pos - rot @ rest]; blending the
    # matrices per vertex (one BLAS product) and applying them once is cheaper than blending points.
    offset = pos - (rot @ rest_joints[..., None])[..., 0]
    A = xp.concatenate([rot, offset[..., None]], -1).reshape(batch + (n_j, 12))
    T = (weights @ A).reshape(batch + (n_v, 3, 4))
    return (T[..., :3] @ verts[..., None])[..., 0] + T[..., 3]


def to_homogeneous(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """(..., 4, 4) rigid transforms from rotations (..., 3, 3) and translations (..., 3) (numpy)."""
    G = np.zeros(rot.shape[:-2] + (4, 4))
    G[..., :3, :3] = rot
    G[..., :3, 3] = pos
    G[..., 3, 3] = 1.0
    return G
