"""MANO-format hand models: the real MANO release or the embedded procedural hand."""
from obman_gen.hand.mano_pkl import MANOFileError, read_mano_pkl, save_mano_pkl
from obman_gen.hand.model import HandModel, HandOutput, load_hand_file, load_hand_model
from obman_gen.hand.schema import JOINT_NAMES, KEYPOINT_NAMES

__all__ = [
    "HandModel", "HandOutput", "JOINT_NAMES", "KEYPOINT_NAMES", "MANOFileError",
    "load_hand_file", "load_hand_model", "read_mano_pkl", "save_mano_pkl",
]
