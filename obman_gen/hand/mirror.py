"""Left hand from a right MANO-schema model by mirroring x -> -x.

Vertices and joints mirror, face winding flips, and axis-angle rotations map
(x, y, z) -> (x, -y, -z) (rotation vectors are axial: R' = M R M with M = diag(-1,1,1)).
"""
from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse

M = np.array([-1.0, 1.0, 1.0])
#: Sign of each axis-angle component under the mirror.
ROTVEC_SIGN = np.array([1.0, -1.0, -1.0])


def mirror_pose(pose: np.ndarray) -> np.ndarray:
    """(..., 3k) axis-angle poses of one hand -> the mirrored hand's poses."""
    pose = np.asarray(pose, dtype=np.float64)
    return (pose.reshape(pose.shape[:-1] + (-1, 3)) * ROTVEC_SIGN).reshape(pose.shape)


def mirror_model(data: dict[str, Any]) -> dict[str, Any]:
    """Mirror a right-hand model dict into a left-hand one (same schema, extras included)."""
    out = dict(data)
    out["v_template"] = np.asarray(data["v_template"]) * M
    out["shapedirs"] = np.asarray(data["shapedirs"]) * M[None, :, None]
    if "J" in data:
        out["J"] = np.asarray(data["J"]) * M
    # posedirs act on (R - I) of each joint; under R' = M R M entry (a,b) gains m_a m_b,
    # and the resulting displacement gains m_c.
    pd = np.asarray(data["posedirs"]).reshape(len(out["v_template"]), 3, -1, 3, 3)
    sign_ab = M[:, None] * M[None, :]
    out["posedirs"] = (pd * M[None, :, None, None, None] * sign_ab[None, None, None]).reshape(np.shape(data["posedirs"]))
    f = np.asarray(data["f"])
    out["f"] = f[:, ::-1].copy()
    if data.get("ft") is not None:
        out["ft"] = np.asarray(data["ft"])[:, ::-1].copy()
    comps = np.asarray(data["hands_components"])
    out["hands_components"] = mirror_pose(comps)
    out["hands_mean"] = mirror_pose(np.asarray(data["hands_mean"]))
    if data.get("joint_axes") is not None:
        # Rotation axes are axial vectors: a' = det(M) M a = -M a, so equal DOF angles
        # give mirror-image poses (the left twist axis then points back along the bone).
        out["joint_axes"] = -np.asarray(data["joint_axes"]) * M
        out["joint_axes"][0] = np.eye(3)
    if scipy.sparse.issparse(data["J_regressor"]):
        out["J_regressor"] = data["J_regressor"].copy()
    meta = dict(data.get("obman_gen") or {})
    meta["mirrored_from"] = "right"
    out["obman_gen"] = meta
    return out
