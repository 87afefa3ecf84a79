"""UV charts of the body: one tile of a 4x4 atlas per chart.

Charts (``uv_layout`` name -> (u0, v0, u1, v1) tile rectangle):

* ``face``: the facial area (``face_mask``), orthographic projection from the front
  (u along +x: the viewer's right when facing the person, so an image of a face
  pasted into the tile reads unmirrored; v: chin -> brow);
* ``head`` (rest of the head and the neck), ``torso`` (pelvis, spine parts and
  shoulders), and per side ``*_upper_arm``, ``*_forearm``, ``*_thigh``, ``*_shank``,
  ``*_foot``, and ``left_hand``: cylindrical projections about the segment's axis
  (u: angle, seam on the back/underside; v: along the axis).

Each chart is cut along its seam (faces straddling it get their own ``vt`` copies)
and scaled into its tile with a small margin; charts never overlap. Skin and
clothing share the cylindrical charts: ``face_region`` says which faces are which.
"""
from __future__ import annotations

import numpy as np

from .skeleton import BODY_PART_LABELS as L
from .skeleton import J

CHARTS: tuple[str, ...] = (
    "face", "head", "torso", "left_hand",
    "left_upper_arm", "right_upper_arm", "left_forearm", "right_forearm",
    "left_thigh", "right_thigh", "left_shank", "right_shank",
    "left_foot", "right_foot",
)
_LABEL_CHART = {
    L["head"]: "head", L["neck"]: "head",
    L["hips"]: "torso", L["spine"]: "torso", L["spine1"]: "torso", L["spine2"]: "torso",
    L["leftShoulder"]: "torso", L["rightShoulder"]: "torso",
    L["leftArm"]: "left_upper_arm", L["rightArm"]: "right_upper_arm",
    L["leftForeArm"]: "left_forearm", L["rightForeArm"]: "right_forearm",
    L["leftHand"]: "left_hand", L["leftHandIndex1"]: "left_hand",
    L["leftUpLeg"]: "left_thigh", L["rightUpLeg"]: "right_thigh",
    L["leftLeg"]: "left_shank", L["rightLeg"]: "right_shank",
    L["leftFoot"]: "left_foot", L["leftToeBase"]: "left_foot",
    L["rightFoot"]: "right_foot", L["rightToeBase"]: "right_foot",
}
PAD = 0.012
SEAM_SPAN = 1.12  # a cylindrical chart's u runs over [0, SEAM_SPAN) (seam faces reach past 1)


def atlas_layout() -> dict[str, tuple[float, float, float, float]]:
    out = {}
    for i, name in enumerate(CHARTS):
        r, c = divmod(i, 4)
        u0, v0 = c / 4.0, 1.0 - (r + 1) / 4.0
        out[name] = (u0 + PAD, v0 + PAD, u0 + 0.25 - PAD, v0 + 0.25 - PAD)
    return out


def _axes(name: str, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(origin, axis, reference) of a cylindrical chart."""
    y, z, x = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    if name in ("head", "torso"):
        return np.zeros(3), y, z
    if name == "left_hand":
        return joints[J["left_wrist"]], x, y
    side, part = name.split("_", 1)
    seg = {"upper_arm": ("shoulder", "elbow", y), "forearm": ("elbow", "wrist", y),
           "thigh": ("hip", "knee", z), "shank": ("knee", "ankle", z), "foot": ("ankle", "foot", y)}[part]
    a, b = joints[J[f"{side}_{seg[0]}"]], joints[J[f"{side}_{seg[1]}"]]
    d = b - a
    if part == "foot":
        d = z.copy()
    d = d / np.linalg.norm(d)
    ref = seg[2] - (seg[2] @ d) * d
    return a, d, ref / np.linalg.norm(ref)


def face_chart_names(labels: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(F,) chart name of each face."""
    names = np.array([_LABEL_CHART.get(int(l), "torso") for l in labels], dtype=object)
    names[mask] = "face"
    return names


def uv_charts(verts: np.ndarray, faces: np.ndarray, labels: np.ndarray, mask: np.ndarray,
              joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
    """(vt (T,2), ft (F,3), layout) for the rest-pose mesh."""
    layout = atlas_layout()
    charts = face_chart_names(labels, mask)
    corner_uv = np.zeros((len(faces), 3, 2))
    for name in CHARTS:
        fid = np.flatnonzero(charts == name)
        if not len(fid):
            continue
        p = verts[faces[fid]]  # (n,3,3)
        if name == "face":
            u, v = p[..., 0], p[..., 1]
            u = (u - u.min()) / max(np.ptp(u), 1e-9)
            v = (v - v.min()) / max(np.ptp(v), 1e-9)
        else:
            a, d, r0 = _axes(name, joints)
            q = p - a
            t = q @ d
            phi = np.arctan2(q @ np.cross(d, r0), q @ r0)
            u = phi / (2 * np.pi) + 0.5
            wrap = (u.max(axis=1) - u.min(axis=1)) > 0.5
            u[wrap] = np.where(u[wrap] < 0.5, u[wrap] + 1.0, u[wrap])
            u = u / SEAM_SPAN
            v = (t - t.min()) / max(np.ptp(t), 1e-9)
        u0, v0, u1, v1 = layout[name]
        corner_uv[fid, :, 0] = u0 + (u1 - u0) * np.clip(u, 0.0, 1.0)
        corner_uv[fid, :, 1] = v0 + (v1 - v0) * np.clip(v, 0.0, 1.0)
    flat = corner_uv.reshape(-1, 2)
    key = np.round(flat * 1e7).astype(np.int64)
    vt_keys, inverse = np.unique(key, axis=0, return_inverse=True)
    vt = np.zeros((len(vt_keys), 2))
    np.add.at(vt, inverse.ravel(), flat)
    vt /= np.bincount(inverse.ravel())[:, None]
    return vt, inverse.reshape(-1, 3).astype(np.int64), {k: layout[k] for k in CHARTS}
