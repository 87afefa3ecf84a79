"""The embedded procedural human body that holds the hand (ObMan's SMPL+H stand-in).

``build_embedded_body(seed)`` -> :class:`BodyModel` (skinned, segmented with SMPL+H part
ids, UV-mapped, no right hand: the MANO-style hand mounts at the right wrist);
``sample_body_pose`` draws anatomically bounded poses; ``right_wrist_frame`` /
``attach_hand`` place the hand on a posed body and ``fit_body_to_wrist`` poses the body
so its right wrist meets a given hand frame exactly; ``covers_camera`` flags bodies
that reach the camera. See :mod:`.attach` for how the frames compose.
"""
from .attach import (arm_clear, attach_hand, fit_body_to_wrist, hand_placement, hand_wrist_frame,
                     right_wrist_frame)
from .camera import covers_camera
from .build import build_embedded_body
from .model import BodyModel
from .poses import LEG_POSTURES, RANGES, sample_body_pose
from .skeleton import BODY_PART_LABELS, JOINT_NAMES, PARENTS

__all__ = [
    "BODY_PART_LABELS", "BodyModel", "JOINT_NAMES", "LEG_POSTURES", "PARENTS", "RANGES", "arm_clear",
    "attach_hand", "build_embedded_body", "covers_camera", "fit_body_to_wrist", "hand_placement",
    "hand_wrist_frame", "right_wrist_frame", "sample_body_pose",
]
