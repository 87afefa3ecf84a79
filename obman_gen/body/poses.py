"""Anatomically bounded random body poses (no MoCap) and the joint-angle conventions they use.

Angles are sampled per joint in anatomical terms and converted to SMPL-style
axis-angle ``body_pose`` (J,3) (each joint's rotation in its parent's frame; the
rest pose is the T-pose, palms down). Right-side conventions (the left side is
the mirror image, ``rotvec -> (x, -y, -z)``):

* collar: elevation (shrug, up +) about z, protraction (forward +) about y;
* shoulder: the upper arm's direction by ``elevation`` (0 hanging down, 90 horizontal)
  and ``plane`` of elevation (0 lateral/abduction plane, 90 forward/flexion plane,
  > 90 across the chest), reached from the anatomical neutral (arm down, palm toward
  the thigh) by the shortest swing; then ``axial`` humeral rotation (internal +);
* elbow: ``flexion`` (0 straight) about the T-pose vertical, plus half the forearm
  ``pronation`` (palm down in the T-pose is neutral; + pronation turns the thumb down);
* wrist: the other half of the pronation, palmar ``flexion`` (+) about z and radial
  ``deviation`` (+, toward the thumb) about y;
* spine (spine1..3 share the totals 0.4/0.3/0.3): flexion forward +, lateral bend,
  axial turn; neck/head share theirs 0.5/0.5;
* legs: hip flexion (thigh forward +), abduction, rotation; knee flexion; ankle flexion.

:data:`RANGES` (degrees) bound every sampled angle; legs follow one of
:data:`LEG_POSTURES` ('standing', 'seated', 'stepping'). ``split`` is accepted for
the MoCap-driven sampler's interface; the procedural ranges are the same for all
splits.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .skeleton import J, N_JOINTS

#: Sampling ranges (degrees).
RANGES: dict[str, tuple[float, float]] = {
    "collar_elevation": (-5.0, 15.0),
    "collar_protraction": (-8.0, 15.0),
    "shoulder_elevation": (10.0, 150.0),
    "shoulder_plane": (-20.0, 110.0),
    "shoulder_axial": (-40.0, 60.0),
    "elbow_flexion": (0.0, 140.0),
    "pronation": (-80.0, 75.0),
    "wrist_flexion": (-30.0, 25.0),
    "wrist_deviation": (-15.0, 8.0),
    "spine_flexion": (-12.0, 30.0),
    "spine_lateral": (-12.0, 12.0),
    "spine_axial": (-25.0, 25.0),
    "neck_flexion": (-20.0, 30.0),
    "neck_lateral": (-15.0, 15.0),
    "neck_axial": (-45.0, 45.0),
    "left_hand_flexion": (0.0, 50.0),
}
#: Leg postures: per-leg ranges (degrees) of hip flexion/abduction/rotation, knee and ankle flexion.
LEG_POSTURES: dict[str, dict[str, tuple[float, float]]] = {
    "standing": {"hip_flexion": (-8.0, 20.0), "hip_abduction": (-3.0, 10.0), "hip_rotation": (-10.0, 15.0),
                 "knee_flexion": (0.0, 20.0), "ankle_flexion": (-10.0, 10.0)},
    "seated": {"hip_flexion": (70.0, 100.0), "hip_abduction": (0.0, 15.0), "hip_rotation": (-10.0, 15.0),
               "knee_flexion": (65.0, 110.0), "ankle_flexion": (-15.0, 15.0)},
    "stepping": {"hip_flexion": (-15.0, 35.0), "hip_abduction": (-3.0, 8.0), "hip_rotation": (-10.0, 10.0),
                 "knee_flexion": (0.0, 60.0), "ankle_flexion": (-15.0, 20.0)},
}
LEG_POSTURE_P = {"standing": 0.45, "seated": 0.35, "stepping": 0.2}

_X, _Y, _Z = np.eye(3)


def _rv(axis: np.ndarray, deg: float) -> Rotation:
    return Rotation.from_rotvec(np.radians(deg) * np.asarray(axis, float))


def mirror_rotvec(r: np.ndarray) -> np.ndarray:
    """The left-side (x-mirrored) counterpart of a right-side rotation vector."""
    r = np.asarray(r, float)
    return r * np.array([1.0, -1.0, -1.0])


def swing(a: np.ndarray, b: np.ndarray) -> Rotation:
    """Shortest rotation taking unit vector a to unit vector b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ax = np.cross(a, b)
    s, c = np.linalg.norm(ax), float(a @ b)
    if s < 1e-12:
        return Rotation.identity() if c > 0 else Rotation.from_rotvec(np.pi * np.cross(a, _Y if abs(a[1]) < 0.9 else _X))
    return Rotation.from_rotvec(ax / s * np.arctan2(s, c))


# ---- right-side joint rotations from anatomical angles ------------------------------------
def collar_rotvec(elevation: float, protraction: float) -> np.ndarray:
    return (_rv(_Y, protraction) * _rv(_Z, -elevation)).as_rotvec()


def shoulder_rotvec(elevation: float, plane: float, axial: float) -> np.ndarray:
    e, p = np.radians(elevation), np.radians(plane)
    d = np.cos(e) * -_Y + np.sin(e) * (np.cos(p) * -_X + np.sin(p) * _Z)
    down = _rv(_Z, 90.0)  # T-pose -> anatomical neutral (arm down, palm toward the thigh)
    r = Rotation.from_rotvec(-np.radians(axial) * d) * swing(-_Y, d) * down
    return r.as_rotvec()


def elbow_rotvec(flexion: float, pronation: float) -> np.ndarray:
    return (_rv(_Y, flexion) * _rv(_X, pronation)).as_rotvec()


def wrist_rotvec(pronation: float, flexion: float, deviation: float) -> np.ndarray:
    return (_rv(_X, pronation) * _rv(_Z, flexion) * _rv(_Y, deviation)).as_rotvec()


def trunk_rotvec(flexion: float, lateral: float, axial: float) -> np.ndarray:
    """Spine/neck joint: forward flexion about x, lateral bend (toward the body's right +) about z,
    axial turn (to the left +) about y."""
    return (_rv(_Y, axial) * _rv(_X, flexion) * _rv(_Z, lateral)).as_rotvec()


def hip_rotvec(flexion: float, abduction: float, rotation: float) -> np.ndarray:
    """Right hip: flexion brings the thigh forward (-x rotation), abduction outward, internal rotation +."""
    return (_rv(_X, -flexion) * _rv(_Z, -abduction) * _rv(_Y, rotation)).as_rotvec()


def knee_rotvec(flexion: float) -> np.ndarray:
    return _rv(_X, flexion).as_rotvec()


def ankle_rotvec(flexion: float) -> np.ndarray:
    """Plantar flexion (toes down) +."""
    return _rv(_X, flexion).as_rotvec()


# ---- sampling ----------------------------------------------------------------------------
def _u(rng: np.random.Generator, key: str, table: dict = RANGES) -> float:
    lo, hi = table[key]
    return float(rng.uniform(lo, hi))


def sample_arm(rng: np.random.Generator) -> dict[str, float]:
    """Anatomical angles (degrees) of one arm."""
    a = {k: _u(rng, k) for k in ("collar_elevation", "collar_protraction", "shoulder_elevation", "shoulder_plane",
                                 "shoulder_axial", "elbow_flexion", "pronation", "wrist_flexion",
                                 "wrist_deviation")}
    # Across-the-chest planes only with the arm raised (else the arm would pass through the trunk).
    if a["shoulder_elevation"] < 45.0:
        a["shoulder_plane"] = min(a["shoulder_plane"], 75.0)
    return a


def arm_rotvecs(a: dict[str, float]) -> dict[str, np.ndarray]:
    """Right-side rotation vectors of collar, shoulder, elbow, wrist from anatomical angles."""
    half = 0.5 * a["pronation"]
    return {
        "collar": collar_rotvec(a["collar_elevation"], a["collar_protraction"]),
        "shoulder": shoulder_rotvec(a["shoulder_elevation"], a["shoulder_plane"], a["shoulder_axial"]),
        "elbow": elbow_rotvec(a["elbow_flexion"], half),
        "wrist": wrist_rotvec(half, a["wrist_flexion"], a["wrist_deviation"]),
    }


def set_arm(pose: np.ndarray, side: str, a: dict[str, float]) -> None:
    for name, r in arm_rotvecs(a).items():
        pose[J[f"{side}_{name}"]] = r if side == "right" else mirror_rotvec(r)


def sample_body_pose(rng: np.random.Generator, split: str | None = None, legs: str | None = None) -> np.ndarray:
    """(J,3) random body pose (axis-angle, pelvis entry zero) within :data:`RANGES`.

    Args:
        legs: a key of :data:`LEG_POSTURES`, or None to draw one.
    """
    del split  # same procedural distribution for every split
    pose = np.zeros((N_JOINTS, 3))
    for side in ("right", "left"):
        set_arm(pose, side, sample_arm(rng))
    pose[J["left_hand"]] = mirror_rotvec(_rv(_Z, _u(rng, "left_hand_flexion")).as_rotvec())
    flex, lat, ax = (_u(rng, f"spine_{k}") for k in ("flexion", "lateral", "axial"))
    for name, share in (("spine1", 0.4), ("spine2", 0.3), ("spine3", 0.3)):
        pose[J[name]] = trunk_rotvec(share * flex, share * lat, share * ax)
    flex, lat, ax = (_u(rng, f"neck_{k}") for k in ("flexion", "lateral", "axial"))
    for name in ("neck", "head"):
        pose[J[name]] = trunk_rotvec(0.5 * flex, 0.5 * lat, 0.5 * ax)
    if legs is None:
        names = list(LEG_POSTURE_P)
        legs = names[int(rng.choice(len(names), p=[LEG_POSTURE_P[n] for n in names]))]
    table = LEG_POSTURES[legs]
    for side in ("right", "left"):
        hip = hip_rotvec(_u(rng, "hip_flexion", table), _u(rng, "hip_abduction", table),
                         _u(rng, "hip_rotation", table))
        knee = knee_rotvec(_u(rng, "knee_flexion", table))
        ankle = ankle_rotvec(_u(rng, "ankle_flexion", table))
        for name, r in (("hip", hip), ("knee", knee), ("ankle", ankle)):
            pose[J[f"{side}_{name}"]] = r if side == "right" else mirror_rotvec(r)
    return pose
