"""The values a sample's meta may hold: finite numbers within physical ranges, and a camera that is one.

A damaged or crafted meta can hold NaN joints, a 10⁶ m vertex, a camera with a negative focal
length or a transform whose last row is not (0, 0, 0, 1); handed on, they turn into NaN
losses far from the file that caused them. ``verify`` reports every such value
(:func:`value_problems`) and the loader refuses the sample naming the key.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

#: Meta keys of finite numbers -> the largest magnitude a value may have (3-D values are metres in
#: the camera frame; poses radians; shape coefficients as the grasp files bound them).
BOUNDS: dict[str, float] = {
    "coords_3d": 10.0, "verts_3d": 10.0, "hand_trans": 10.0, "coords_2d": 1e5,
    "hand_pose": 4 * math.pi, "hand_global_rot": 4 * math.pi, "pca_pose": 1e3, "mano_pose": 1e3, "shape": 20.0,
    "affine_transform": 1e3, "cam_extr": 1e3, "world_to_cam": 1e3, "obj_to_world": 1e3,
    "obj_scale": 1e3, "depth_min": 1e3, "depth_max": 1e3, "hand_depth_min": 1e3, "hand_depth_max": 1e3,
    "obj_depth_min": 1e3, "obj_depth_max": 1e3,
}
#: Of those, the ones that must be positive.
POSITIVE = ("obj_scale",)
#: 4x4 transforms whose last row must be (0, 0, 0, 1).
TRANSFORMS = ("affine_transform", "world_to_cam", "obj_to_world")


def intrinsics_problem(K: Any) -> str | None:
    """Why ``K`` is not a pinhole camera's (3,3) intrinsics (None if it is): finite, positive focal
    lengths, no skew, last row (0, 0, 1)."""
    try:
        K = np.asarray(K, np.float64)
    except (TypeError, ValueError):
        return "is not a 3x3 matrix of numbers"
    if K.shape != (3, 3) or not np.isfinite(K).all():
        return "is not a finite 3x3 matrix"
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        return f"has focal lengths {K[0, 0]:g}, {K[1, 1]:g} (they must be positive)"
    if K[0, 1] != 0 or K[1, 0] != 0 or not np.array_equal(K[2], [0.0, 0.0, 1.0]):
        return "is not a pinhole camera ([[fx, 0, cx], [0, fy, cy], [0, 0, 1]])"
    return None


def value_problem(key: str, value: Any) -> str | None:
    """Why ``meta[key]`` is out of its range (None when it is fine or ``key`` has no bound)."""
    bound = BOUNDS.get(key)
    if bound is None and key != "cam_intr":
        return None
    if key == "cam_intr":
        why = intrinsics_problem(value)
        return f"meta['cam_intr'] {why}" if why else None
    try:
        arr = np.asarray(value, np.float64)
    except (TypeError, ValueError):
        return f"meta[{key!r}] is not numbers"
    if not np.isfinite(arr).all():
        return f"meta[{key!r}] holds NaN or infinite values"
    if arr.size and np.abs(arr).max() > bound:
        return f"meta[{key!r}] reaches {np.abs(arr).max():.3g}, beyond the physical range (|x| <= {bound:g})"
    if key in POSITIVE and not (arr > 0).all():
        return f"meta[{key!r}] is {arr.tolist()}, it must be positive"
    if key in TRANSFORMS and (arr.shape != (4, 4) or not np.allclose(arr[3], [0.0, 0.0, 0.0, 1.0])):
        return f"meta[{key!r}] is not a 4x4 transform with last row (0, 0, 0, 1)"
    return None


#: Meta keys that name one folder of the object tree (``objects/<class_id>/<sample_id>/``).
FOLDER_NAMES = ("class_id", "sample_id")


def folder_name_problem(key: str, value: Any) -> str | None:
    """Why ``meta[key]`` cannot name one folder: empty, ``.``/``..``, a separator or a NUL in it."""
    text = value.decode("latin1") if isinstance(value, bytes) else str(value)
    if text in ("", ".", "..") or any(c in text for c in "/\\\x00"):
        return (f"meta[{key!r}] is {text!r}, not a folder name: it would lead the reader outside the object "
                f"folder; the file was made elsewhere or crafted: get the dataset again")
    return None


def value_problems(meta: Mapping[str, Any]) -> list[str]:
    """Every bounded key of ``meta`` out of its range (see :data:`BOUNDS`), the camera included, and
    object ids that are not folder names."""
    out = [p for k in (*BOUNDS, "cam_intr") if k in meta for p in [value_problem(k, meta[k])] if p]
    return out + [p for k in FOLDER_NAMES if k in meta for p in [folder_name_problem(k, meta[k])] if p]
