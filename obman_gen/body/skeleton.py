"""The body's skeleton: SMPL-ordered joints, their rest positions, kinematic chains and part labels.

Frame (SMPL's): metres, +y up, the body faces +z, +x is the body's LEFT side; the
pelvis joint is the origin. Rest pose is a T-pose with both arms horizontal along
x, palms down. In that pose the right hand's own frame (wrist at the origin,
fingers along -x, palm facing -y, thumb toward +z) is the body frame translated
to the right wrist, so the MANO-style hand mounts with an identity rotation.

Proportions follow anthropometric stature fractions (Winter, *Biomechanics and
Motor Control of Human Movement*; SMPL's neutral joint layout) for a stature of
~1.73 m, the adult whose hand length (wrist crease to middle fingertip) is
0.186 m (hand length ~ 0.108 stature); :func:`rest_joints` scales them to the
actual hand.
"""
from __future__ import annotations

import numpy as np

#: SMPL's first 22 joints plus the left hand (SMPL's joint 22); no right hand joint:
#: the separate MANO-style hand is mounted at ``right_wrist``.
JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hand",
)
J = {name: i for i, name in enumerate(JOINT_NAMES)}
N_JOINTS = len(JOINT_NAMES)
#: SMPL's kinematic tree (parent of each joint, -1 for the root).
PARENTS = np.array([-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20],
                   dtype=np.int64)

#: Segmentation ids (1..24; 0 is background) in SMPL+H / SURREAL part order, the order
#: ObMan's texturing and segmentation use: label = SMPL joint index + 1.
BODY_PART_LABELS: dict[str, int] = {
    "hips": 1, "leftUpLeg": 2, "rightUpLeg": 3, "spine": 4, "leftLeg": 5, "rightLeg": 6,
    "spine1": 7, "leftFoot": 8, "rightFoot": 9, "spine2": 10, "leftToeBase": 11,
    "rightToeBase": 12, "neck": 13, "leftShoulder": 14, "rightShoulder": 15, "head": 16,
    "leftArm": 17, "rightArm": 18, "leftForeArm": 19, "rightForeArm": 20, "leftHand": 21,
    "rightHand": 22, "leftHandIndex1": 23, "rightHandIndex1": 24,
}
#: The part each joint's rigid region is labelled with (joint index + 1, SMPL's rule).
#: ``rightHand`` (22) and ``rightHandIndex1`` (24) never occur on the body: the body ends
#: at the right wrist and its stub there is ``rightForeArm``; those two ids belong to the
#: mounted hand (palm and fingers).
JOINT_LABEL = np.arange(1, N_JOINTS + 1, dtype=np.int64)
JOINT_LABEL[J["right_wrist"]] = BODY_PART_LABELS["rightForeArm"]

#: Design hand length (m) the nominal proportions below are drawn for.
DESIGN_HAND_LENGTH = 0.186
#: Ground height (pelvis joint at 0) and head top at the design scale: stature 1.73 m.
GROUND_Y = -0.965
HEAD_TOP_Y = 0.765

#: Left-side and midline rest joint positions at the design scale; right = mirror in x.
_LEFT_AND_MID: dict[str, tuple[float, float, float]] = {
    "pelvis": (0.0, 0.0, 0.0),
    "left_hip": (0.085, -0.06, -0.005),
    "spine1": (0.0, 0.11, -0.02),
    "left_knee": (0.10, -0.48, 0.0),
    "spine2": (0.0, 0.245, -0.02),
    "left_ankle": (0.095, -0.89, -0.035),
    "spine3": (0.0, 0.30, -0.01),
    "left_foot": (0.112, -0.94, 0.10),
    "neck": (0.0, 0.49, -0.035),
    "left_collar": (0.075, 0.42, -0.035),
    "head": (0.0, 0.585, -0.005),
    "left_shoulder": (0.19, 0.43, -0.045),
    "left_elbow": (0.45, 0.43, -0.045),
    "left_wrist": (0.705, 0.43, -0.045),
    "left_hand": (0.79, 0.43, -0.045),
}


def _mirror(p: tuple[float, float, float]) -> tuple[float, float, float]:
    return (-p[0], p[1], p[2])


def rest_joints(scale: float = 1.0) -> np.ndarray:
    """(J,3) rest joint positions for a body ``scale`` times the design size."""
    out = np.zeros((N_JOINTS, 3))
    for name, j in J.items():
        if name in _LEFT_AND_MID:
            out[j] = _LEFT_AND_MID[name]
        else:
            out[j] = _mirror(_LEFT_AND_MID[name.replace("right_", "left_")])
    return scale * out


#: Kinematic chains used for skinning: each a list of joints from a chain root (whose
#: weight applies before the first blend) outward. The polyline of a chain runs through
#: these joints and then to an end point (see :func:`chain_end`).
CHAINS: dict[str, tuple[str, ...]] = {
    "spine": ("pelvis", "spine1", "spine2", "spine3", "neck", "head"),
    "left_arm": ("spine3", "left_collar", "left_shoulder", "left_elbow", "left_wrist", "left_hand"),
    "right_arm": ("spine3", "right_collar", "right_shoulder", "right_elbow", "right_wrist"),
    "left_leg": ("pelvis", "left_hip", "left_knee", "left_ankle", "left_foot"),
    "right_leg": ("pelvis", "right_hip", "right_knee", "right_ankle", "right_foot"),
}


def chain_end(chain: str, joints: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """The point a chain's polyline ends at, beyond its last joint."""
    if chain == "spine":
        return np.array([0.0, HEAD_TOP_Y * scale, 0.0])
    if chain == "left_arm":
        return joints[J["left_hand"]] + scale * np.array([0.10, 0.0, 0.0])
    if chain == "right_arm":
        return joints[J["right_wrist"]] + scale * np.array([-0.03, 0.0, 0.0])
    side = chain.split("_")[0]
    return joints[J[f"{side}_foot"]] + scale * np.array([0.0, 0.0, 0.08])


def chain_polyline(chain: str, joints: np.ndarray, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(K+1,3) polyline points (the chain's joints, then its end) and (K+1,) arc length (0 at the root)."""
    pts = np.concatenate([joints[[J[n] for n in CHAINS[chain]]], chain_end(chain, joints, scale)[None]])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return pts, arc
