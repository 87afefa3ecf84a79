"""Named hand postures in joint-DOF space (fractions of each joint's limits).

Defined on the model's own joint axes and limits, so they work for the embedded
hand and for real MANO alike. Used for contact sheets and as grasp-search seeds.
"""
from __future__ import annotations

import numpy as np

from obman_gen.hand.model import HandModel

# Per posture: finger -> (MCP, PIP, DIP) flexion as a fraction of the flexion max,
# and (CMC flex, CMC abd, MCP, IP) for the thumb, in [-1, 1] of the limit range side.
_POSTURES: dict[str, dict[str, tuple[float, ...]]] = {
    "flat": {f: (0.0, 0.0, 0.0) for f in ("index", "middle", "ring", "pinky")} | {"thumb": (0.0, 0.0, 0.0, 0.0)},
    "relaxed": {f: (0.25, 0.3, 0.2) for f in ("index", "middle", "ring", "pinky")} | {"thumb": (0.2, 0.2, 0.2, 0.2)},
    "fist": {f: (0.9, 0.9, 0.7) for f in ("index", "middle", "ring", "pinky")} | {"thumb": (0.6, 0.3, 0.7, 0.6)},
    "power": {f: (0.55, 0.6, 0.45) for f in ("index", "middle", "ring", "pinky")} | {"thumb": (0.7, 0.6, 0.4, 0.3)},
    "pinch": {"index": (0.45, 0.45, 0.3), "middle": (0.3, 0.3, 0.2), "ring": (0.35, 0.35, 0.25),
              "pinky": (0.4, 0.4, 0.3), "thumb": (0.8, 0.6, 0.3, 0.25)},
    "tripod": {"index": (0.45, 0.45, 0.3), "middle": (0.5, 0.45, 0.3), "ring": (0.6, 0.7, 0.5),
               "pinky": (0.65, 0.75, 0.5), "thumb": (0.85, 0.6, 0.3, 0.25)},
    "point": {"index": (0.0, 0.0, 0.0), "middle": (0.9, 0.9, 0.7), "ring": (0.9, 0.9, 0.7),
              "pinky": (0.9, 0.9, 0.7), "thumb": (0.6, 0.3, 0.7, 0.6)},
    "spread": {f: (-0.2, 0.0, 0.0) for f in ("index", "middle", "ring", "pinky")} | {"thumb": (-0.5, -0.6, 0.0, 0.0)},
}
POSTURE_NAMES = tuple(_POSTURES)


def _frac(lim: np.ndarray, t: float) -> float:
    """t in [0,1] -> toward the max; t < 0 -> toward the min."""
    return float(t * lim[1]) if t >= 0 else float(-t * lim[0])


def posture_dofs(model: HandModel, name: str) -> np.ndarray:
    """(15,3) DOF angles (radians about flexion, abduction, twist) of a named posture."""
    if name not in _POSTURES:
        raise ValueError(f"unknown posture {name!r}; known: {POSTURE_NAMES}")
    spec = _POSTURES[name]
    ang = np.zeros((15, 3))
    lim = model.joint_limits
    spread = {"index": 1.0, "middle": 0.0, "ring": -1.0, "pinky": -1.6}
    for i, jn in enumerate(model.joint_names[1:], start=1):
        finger, level = jn[:-1], int(jn[-1])
        s = spec[finger]
        if finger == "thumb":
            if level == 1:
                ang[i - 1, 0] = _frac(lim[i, 0], s[0])
                ang[i - 1, 1] = _frac(lim[i, 1], s[1])
            else:
                ang[i - 1, 0] = _frac(lim[i, 0], s[level])
        else:
            ang[i - 1, 0] = _frac(lim[i, 0], s[level - 1])
            if name == "spread" and level == 1:
                ang[i - 1, 1] = _frac(lim[i, 1], 0.8 * np.sign(spread[finger])) * abs(spread[finger]) / max(
                    1.0, abs(spread[finger]))
    return ang


def posture_pose(model: HandModel, name: str, global_rot: np.ndarray | None = None) -> np.ndarray:
    """(1,48) absolute MANO pose of a named posture."""
    g = np.zeros((1, 3)) if global_rot is None else np.atleast_2d(global_rot)
    return model.pose_from_dofs(g, posture_dofs(model, name)[None])
