"""The MANO model-file schema, joint names and keypoint conventions.

The real MANO release (``MANO_RIGHT.pkl``) and the project's embedded hand share
this schema, so one loader and one LBS implementation serve both.
"""
from __future__ import annotations

import numpy as np

N_JOINTS = 16
N_POSE_PARAMS = 3 * N_JOINTS  # 48: global axis-angle + 15 finger joints x 3
N_SHAPE = 10

#: MANO joint order (kintree order of the release): wrist, index, middle, pinky, ring, thumb.
JOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "index1", "index2", "index3",
    "middle1", "middle2", "middle3",
    "pinky1", "pinky2", "pinky3",
    "ring1", "ring2", "ring3",
    "thumb1", "thumb2", "thumb3",
)
#: Parent of each joint (-1 for the root), as MANO's ``kintree_table[0]``.
PARENTS = np.array([-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14], dtype=np.int64)

FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "pinky")

#: The 21 keypoints in ObMan's order: wrist, then per finger (thumb..pinky) joints 1-3 and the tip.
KEYPOINT_NAMES: tuple[str, ...] = ("wrist",) + tuple(
    f"{finger}{k}" for finger in FINGERS for k in ("1", "2", "3", "_tip")
)

#: Fingertip vertex ids of the real MANO release, thumb..pinky (manopth convention).
MANO_TIP_IDS_MANOPTH = {"thumb": 745, "index": 317, "middle": 444, "ring": 556, "pinky": 673}
#: manopth reads the left hand's middle tip from vertex 445.
MANO_TIP_IDS_MANOPTH_LEFT = {**MANO_TIP_IDS_MANOPTH, "middle": 445}
#: smplx's default fingertip vertex ids for MANO (``vertex_ids['mano']``).
MANO_TIP_IDS_SMPLX = {"thumb": 744, "index": 320, "middle": 443, "ring": 554, "pinky": 671}
#: Fingertip vertex ids used by the original ObMan ground truth.
MANO_TIP_IDS_OBMAN = {"thumb": 744, "index": 333, "middle": 443, "ring": 554, "pinky": 672}



def mano_tip_ids(side: str) -> dict[str, int]:
    """manopth's fingertip vertex ids for ``side`` (what MANO files without ``tip_vertex_ids`` use)."""
    return dict(MANO_TIP_IDS_MANOPTH if side == "right" else MANO_TIP_IDS_MANOPTH_LEFT)


#: Keypoint index of the hand root used for placement (middle-finger MCP).
ROOT_KEYPOINT = KEYPOINT_NAMES.index("middle1")

#: Required keys of a MANO-schema file and their shapes (None: any size on that axis;
#: "V" is the vertex count, fixed by ``v_template``).
REQUIRED_KEYS: dict[str, tuple] = {
    "v_template": ("V", 3),
    "shapedirs": ("V", 3, N_SHAPE),
    "posedirs": ("V", 3, 9 * (N_JOINTS - 1)),
    "J_regressor": (N_JOINTS, "V"),
    "weights": ("V", N_JOINTS),
    "kintree_table": (2, N_JOINTS),
    "f": (None, 3),
    "hands_components": (45, 45),
    "hands_mean": (45,),
}
#: Keys the real release carries that the loader reads when present.
OPTIONAL_KEYS = ("J", "hands_coeffs", "bs_style", "bs_type")

#: Extra keys written by the embedded hand (ignored by MANO consumers).
EXTRA_KEYS = (
    "vt", "ft",                 # UVs: (T,2) texture coords, (F,3) per-face indices into vt
    "joint_names",              # tuple of 16 names in the model's order
    "tip_vertex_ids",           # dict finger -> vertex id
    "joint_axes",               # (16,3,3) rows: flexion, abduction, twist axes in the rest frame
    "joint_limits",             # (16,3,2) radians about those axes: [min, max]
    "obman_gen",                # dict: generator name, version, seed, parameters
)


def keypoint_joint_index(joint_names: tuple[str, ...] = JOINT_NAMES) -> list[int | str]:
    """Map each of the 21 ObMan keypoints to a joint index (int) or a tip name (str).

    Goes by joint *name*, never by position: conventions differ in finger order
    (the upstream GraspIt converter wrote ring before pinky).
    """
    out: list[int | str] = []
    for name in KEYPOINT_NAMES:
        if name.endswith("_tip"):
            out.append(name[: -len("_tip")])
        else:
            out.append(joint_names.index(name))
    return out
