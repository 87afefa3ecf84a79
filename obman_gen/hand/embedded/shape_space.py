"""The 10-D linear shape space, built as analytic displacement fields on the template.

Each component is a small set of anatomical parameter changes (relative bone
lengths and thicknesses, palm scalings, finger fan angles) for one standard
deviation of an adult population. A parameter change defines, per rigid part
``b``, a displacement field ``A_b(v)`` that is affine on the part (translation
of the part's joint, stretch along its bone, scaling about its axis, small
rotation about its MCP); the vertex displacement is

    d(v) = size * v + sum_b weights[v, b] * A_b(v),

so parts move like the skin they belong to and joints stay consistent: the
fields of a parent and a child agree at the joint between them. Everything is
linear in the parameters, hence ``v_template + shapedirs @ beta`` is exactly
the MANO shape model; ``beta ~ N(0, I)`` gives plausible adult hands and
``beta = 0`` is the mean hand. Joint displacements come out of the same
construction (:func:`shape_space` returns them) and the joint regressor is
fitted to follow them.

Components (``SHAPE_COMPONENTS``, in order): overall size, palm width, palm
length, all finger lengths, finger thickness (with a matching palm width),
thumb length, index-vs-ring length (digit ratio), pinky length, palm
thickness, finger spread (fan angles of the fingers and the thumb).
"""
from __future__ import annotations

import numpy as np

from ..schema import N_JOINTS, N_SHAPE
from .skeleton import FINGER_JOINTS, Skeleton
from .skinning import smoothstep

LONG = ("index", "middle", "ring", "pinky")


def _bones(*fingers: str) -> list[int]:
    return [j for f in fingers for j in FINGER_JOINTS[f]]


def _per_bone(values: dict[tuple[int, ...] | list[int], float]) -> np.ndarray:
    out = np.zeros(N_JOINTS)
    for bones, x in values.items():
        out[list(bones)] += x
    return out


#: (name, parameters per +1 sigma). Lengths/thicknesses are relative, angles in radians.
SHAPE_COMPONENTS: tuple[tuple[str, dict], ...] = (
    ("size", {"size": 0.060}),
    ("palm_width", {"palm_width": 0.050}),
    ("palm_length", {"palm_length": 0.050}),
    ("finger_length", {"length": _per_bone({tuple(_bones(*LONG)): 0.055, tuple(_bones("thumb")): 0.035})}),
    ("finger_thickness", {"thickness": _per_bone({tuple(range(1, N_JOINTS)): 0.070}), "palm_width": 0.050}),
    ("thumb_length", {"length": _per_bone({tuple(_bones("thumb")): 0.060})}),
    ("index_ring_ratio", {"length": _per_bone({tuple(_bones("index")): 0.035, tuple(_bones("ring")): -0.035})}),
    ("pinky_length", {"length": _per_bone({tuple(_bones("pinky")): 0.070})}),
    ("palm_thickness", {"palm_thickness": 0.090}),
    ("finger_spread", {"fan_gain": 0.25, "thumb_fan": 0.060}),
)
assert len(SHAPE_COMPONENTS) == N_SHAPE

PALM_CENTRE_Y = -0.001
PALM_CENTRE_Z = -0.0015


def palm_field(p: np.ndarray, params: dict) -> np.ndarray:
    """(N,3) displacement of palm points (wrist part) for a parameter change, excluding ``size``."""
    d = np.zeros_like(p)
    x = p[:, 0]
    if params.get("palm_width"):
        # Wider palms have somewhat wider wrists.
        g = 0.6 + 0.4 * smoothstep((-x - 0.03) / 0.02)
        d[:, 2] += params["palm_width"] * (p[:, 2] - PALM_CENTRE_Z) * g
    if params.get("palm_length"):
        # Distal of the wrist the palm stretches along -x; the stump barely moves (smooth ramp).
        scale = 0.006
        ramp = -scale * np.logaddexp(0.0, -x / scale)
        d[:, 0] += params["palm_length"] * ramp
    if params.get("palm_thickness"):
        d[:, 1] += params["palm_thickness"] * (p[:, 1] - PALM_CENTRE_Y)
    return d


def _fan_angles(skel: Skeleton, params: dict) -> dict[str, float]:
    """Rotation (rad, about +y at the chain's first joint) of each chain."""
    gain = params.get("fan_gain", 0.0)
    out = {}
    for f in LONG:
        u = skel.direction[FINGER_JOINTS[f][0]]
        out[f] = gain * float(np.arctan2(u[2], -u[0]))
    out["thumb"] = params.get("thumb_fan", 0.0)
    return out


def joint_displacement(skel: Skeleton, params: dict) -> np.ndarray:
    """(16,3) displacement of the rest joints for a parameter change."""
    size = params.get("size", 0.0)
    length = params.get("length", np.zeros(N_JOINTS))
    fan = _fan_angles(skel, params)
    y = np.array([0.0, 1.0, 0.0])
    T = np.zeros((N_JOINTS, 3))
    T[0] = palm_field(skel.J[:1], params)[0]
    for f, (j1, j2, j3) in FINGER_JOINTS.items():
        T[j1] = palm_field(skel.J[j1 : j1 + 1], params)[0]
        for j, c in ((j1, j2), (j2, j3)):
            T[c] = T[j] + length[j] * skel.length[j] * skel.direction[j] + fan[f] * np.cross(y, skel.J[c] - skel.J[j])
    return T + size * skel.J


def displacement(skel: Skeleton, verts: np.ndarray, weights: np.ndarray, params: dict) -> np.ndarray:
    """(V,3) vertex displacement for a parameter change (linear in ``params``)."""
    size = params.get("size", 0.0)
    length = params.get("length", np.zeros(N_JOINTS))
    thick = params.get("thickness", np.zeros(N_JOINTS))
    fan = _fan_angles(skel, params)
    y = np.array([0.0, 1.0, 0.0])
    T = joint_displacement(skel, params) - size * skel.J
    d = weights[:, :1] * palm_field(verts, params)
    for f, joints in FINGER_JOINTS.items():
        for j in joints:
            u, L = skel.direction[j], skel.length[j]
            rel = verts - skel.J[j]
            along = rel @ u
            radial = rel - along[:, None] * u
            A = (T[j] + np.clip(along / L, 0.0, 1.0)[:, None] * (length[j] * L * u)
                 + thick[j] * radial + fan[f] * np.cross(y, rel))
            d += weights[:, j : j + 1] * A
    return d + size * verts


def shape_space(skel: Skeleton, verts: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shape blend shapes and joint displacements of the 10 components.

    Returns:
        shapedirs (V,3,10) metres per unit beta; joint_dirs (16,3,10) the matching
        analytic joint displacements (what the joint regressor must reproduce).
    """
    dirs = np.stack([displacement(skel, verts, weights, p) for _, p in SHAPE_COMPONENTS], axis=-1)
    jdirs = np.stack([joint_displacement(skel, p) for _, p in SHAPE_COMPONENTS], axis=-1)
    return dirs, jdirs
