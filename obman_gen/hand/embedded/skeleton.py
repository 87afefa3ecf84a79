"""Rest skeleton of the embedded right hand: joint centres, bone radii, joint axes and limits.

Frame (as the real MANO right hand): metres, wrist joint at the origin, fingers
point along -x, the dorsum faces +y, the palm faces -y, the thumb is on the +z
side (index at +z, pinky at -z). Joint order is :data:`schema.JOINT_NAMES`.

A *bone* ``j`` (j = 1..15) is the segment driven by joint ``j``: from joint ``j``
to its child joint, or to the skin end of the fingertip for the distal joints.
Bone 0 is the palm (driven by the wrist).

Joint DOF frames (``joint_axes[j]``, rows): flexion ``f``, abduction ``a`` and
twist ``t`` axes, right-handed (``f x a = t``); ``t`` is the bone direction
(distal), ``f = normalize(n x t)`` with ``n`` the bone's dorsal (nail-side)
normal, so a positive rotation about ``f`` curls the bone toward its palmar
side; a positive rotation about ``a`` swings the tip toward ``+f`` (toward the
thumb, radially, for the four fingers).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..schema import JOINT_NAMES, N_JOINTS, PARENTS

#: Joint indices (MANO order) of each finger's chain, proximal to distal.
FINGER_JOINTS: dict[str, tuple[int, int, int]] = {
    "index": (1, 2, 3),
    "middle": (4, 5, 6),
    "pinky": (7, 8, 9),
    "ring": (10, 11, 12),
    "thumb": (13, 14, 15),
}
#: Finger owning each joint (joint 0, the wrist, owns the palm).
JOINT_FINGER: tuple[str, ...] = ("palm",) + tuple(
    name for j in range(1, N_JOINTS) for name, js in FINGER_JOINTS.items() if j in js
)
#: Child joint of every joint, -1 for the three distal joints of each finger (and the wrist).
CHILD = np.array([-1] + [j + 1 if JOINT_NAMES[j][-1] != "3" else -1 for j in range(1, N_JOINTS)], dtype=np.int64)


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@dataclass(frozen=True)
class FingerSpec:
    """One long finger at rest (straight, pointing along -x fanned by ``fan_deg``)."""

    mcp: tuple[float, float, float]          # MCP joint centre (m)
    fan_deg: float                           # rotation about +y toward +z (the thumb side)
    lengths: tuple[float, float, float]      # MCP->PIP, PIP->DIP, DIP->skin end of the tip (m)
    radii: tuple[float, float, float, float]  # half-width at MCP, PIP, DIP and of the tip cap (m)
    abduction: tuple[float, float]           # MCP abduction limits (rad)


@dataclass(frozen=True)
class ThumbSpec:
    """The thumb at rest: CMC position, pointing direction and nail roll."""

    cmc: tuple[float, float, float]
    direction: tuple[float, float, float]    # metacarpal direction (normalised on use)
    bend_deg: float                          # the phalanges point this much closer to -x than the metacarpal
    nail: tuple[float, float, float]         # rough nail normal, orthogonalised against the bone
    lengths: tuple[float, float, float]      # CMC->MCP, MCP->IP, IP->skin end of the tip (m)
    radii: tuple[float, float, float, float]  # half-width at CMC, MCP, IP and of the tip cap (m)


@dataclass(frozen=True)
class HandParams:
    """Anatomical proportions of the mean embedded hand (an average adult hand).

    Hand length (wrist joint to middle fingertip) ~0.185 m, palm breadth at the
    MCP heads ~0.085 m.
    """

    fingers: dict[str, FingerSpec] = field(default_factory=lambda: {
        "index": FingerSpec((-0.0850, -0.0005, 0.0285), 7.0, (0.0415, 0.0250, 0.0235),
                            (0.0100, 0.0091, 0.0082, 0.0076), (-0.35, 0.35)),
        "middle": FingerSpec((-0.0885, 0.0010, 0.0080), 0.5, (0.0450, 0.0280, 0.0245),
                             (0.0102, 0.0094, 0.0085, 0.0078), (-0.30, 0.30)),
        "ring": FingerSpec((-0.0850, -0.0005, -0.0125), -6.0, (0.0420, 0.0270, 0.0235),
                           (0.0096, 0.0088, 0.0079, 0.0073), (-0.30, 0.30)),
        "pinky": FingerSpec((-0.0770, -0.0030, -0.0320), -13.0, (0.0335, 0.0200, 0.0215),
                            (0.0086, 0.0078, 0.0071, 0.0066), (-0.45, 0.30)),
    })
    thumb: ThumbSpec = field(default_factory=lambda: ThumbSpec(
        cmc=(-0.0200, -0.0090, 0.0200),
        direction=(-0.66, -0.28, 0.70),
        bend_deg=15.0,
        nail=(0.0, 0.45, 0.89),
        lengths=(0.0430, 0.0320, 0.0275),
        radii=(0.0135, 0.0112, 0.0106, 0.0094),
    ))
    #: Dorsal-palmar thickness of a finger over its width.
    finger_squash: float = 0.90

    def summary(self) -> dict:
        """Plain-type description for the model file's ``obman_gen`` record."""
        return {
            "fingers": {k: {"mcp": list(s.mcp), "fan_deg": s.fan_deg, "lengths": list(s.lengths),
                            "radii": list(s.radii)} for k, s in self.fingers.items()},
            "thumb": {"cmc": list(self.thumb.cmc), "direction": list(self.thumb.direction),
                      "bend_deg": self.thumb.bend_deg, "lengths": list(self.thumb.lengths),
                      "radii": list(self.thumb.radii)},
            "finger_squash": self.finger_squash,
        }


@dataclass(frozen=True)
class Skeleton:
    """Rest skeleton. Arrays are indexed by joint (MANO order); row 0 is the wrist/palm.

    Attributes:
        J: (16,3) joint centres.
        bone_end: (16,3) distal end of each bone (child joint, or the skin end of a
            fingertip); row 0 is the middle MCP.
        r_start, r_end: (16,) bone half-width at its proximal / distal end (m); for a
            distal bone ``r_end`` is the radius of the rounded tip cap.
        dorsal: (16,3) unit dorsal (nail-side) normal of each bone, orthogonal to it.
        squash: (16,) thickness/width ratio of each bone's cross-section.
        joint_axes: (16,3,3) rows flexion, abduction, twist axes of each joint.
        joint_limits: (16,3,2) radians [min, max] about those axes.
    """

    J: np.ndarray
    bone_end: np.ndarray
    r_start: np.ndarray
    r_end: np.ndarray
    dorsal: np.ndarray
    squash: np.ndarray
    joint_axes: np.ndarray
    joint_limits: np.ndarray

    @property
    def direction(self) -> np.ndarray:
        """(16,3) unit bone directions (distal)."""
        return _unit(self.bone_end - self.J)

    @property
    def length(self) -> np.ndarray:
        """(16,) bone lengths (m)."""
        return np.linalg.norm(self.bone_end - self.J, axis=-1)

    def tip(self, finger: str) -> np.ndarray:
        """(3,) skin end of a fingertip at rest."""
        return self.bone_end[FINGER_JOINTS[finger][2]]


def _joint_frame(t: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Rows (flexion, abduction, twist) from bone direction ``t`` and dorsal normal ``n``."""
    t = _unit(t)
    f = _unit(np.cross(n, t))
    a = np.cross(t, f)
    return np.stack([f, a, t])


def build_skeleton(params: HandParams | None = None) -> Skeleton:
    """The rest skeleton of ``params`` (default: the mean hand)."""
    p = params or HandParams()
    J = np.zeros((N_JOINTS, 3))
    end = np.zeros((N_JOINTS, 3))
    r0 = np.zeros(N_JOINTS)
    r1 = np.zeros(N_JOINTS)
    dorsal = np.zeros((N_JOINTS, 3))
    squash = np.full(N_JOINTS, p.finger_squash)
    limits = np.zeros((N_JOINTS, 3, 2))
    limits[0] = [[-np.pi, np.pi]] * 3
    tiny = (-0.03, 0.03)  # hinge joints keep a sliver of play about their other axes

    for name, spec in p.fingers.items():
        j1, j2, j3 = FINGER_JOINTS[name]
        fan = np.radians(spec.fan_deg)
        u = np.array([-np.cos(fan), 0.0, np.sin(fan)])
        pos = np.asarray(spec.mcp, dtype=np.float64)
        for k, j in enumerate((j1, j2, j3)):
            J[j] = pos
            pos = pos + spec.lengths[k] * u
            end[j] = pos
            r0[j], r1[j] = spec.radii[k], spec.radii[k + 1]
            dorsal[j] = _unit(np.array([0.0, 1.0, 0.0]) - u[1] * u)
        limits[j1] = [[-0.35, 1.60], list(spec.abduction), [-0.15, 0.15]]
        limits[j2] = [[0.0, 1.90], tiny, tiny]
        limits[j3] = [[0.0, 1.40], tiny, tiny]

    th = p.thumb
    d1 = _unit(np.asarray(th.direction))
    # The phalanges turn a little back toward -x, in the plane of d1 and -x.
    side = _unit(np.cross(d1, [-1.0, 0.0, 0.0]))
    c, s = np.cos(np.radians(th.bend_deg)), np.sin(np.radians(th.bend_deg))
    d2 = _unit(c * d1 + s * np.cross(side, d1))
    nail = _unit(np.asarray(th.nail))
    pos = np.asarray(th.cmc, dtype=np.float64)
    for k, j in enumerate(FINGER_JOINTS["thumb"]):
        u = d1 if k == 0 else d2
        J[j] = pos
        pos = pos + th.lengths[k] * u
        end[j] = pos
        r0[j], r1[j] = th.radii[k], th.radii[k + 1]
        dorsal[j] = _unit(nail - (nail @ u) * u)
    squash[13:16] = [0.94, 0.92, 0.88]
    j1, j2, j3 = FINGER_JOINTS["thumb"]
    limits[j1] = [[-0.50, 1.10], [-0.60, 0.90], [-0.50, 0.80]]
    limits[j2] = [[-0.25, 1.00], [-0.15, 0.15], [-0.20, 0.25]]
    limits[j3] = [[-0.35, 1.40], tiny, tiny]

    # Palm "bone": wrist to the middle MCP, dorsal +y.
    end[0] = J[FINGER_JOINTS["middle"][0]]
    dorsal[0] = [0.0, 1.0, 0.0]
    r0[0] = r1[0] = 0.02
    squash[0] = 1.0

    axes = np.zeros((N_JOINTS, 3, 3))
    for j in range(N_JOINTS):
        axes[j] = _joint_frame(end[j] - J[j], dorsal[j])
    return Skeleton(J=J, bone_end=end, r_start=r0, r_end=r1, dorsal=dorsal, squash=squash,
                    joint_axes=axes, joint_limits=limits)


def kintree_table() -> np.ndarray:
    """(2,16) int64: row 0 parents (-1 for the root), row 1 joint ids."""
    return np.stack([PARENTS.astype(np.int64), np.arange(N_JOINTS, dtype=np.int64)])
