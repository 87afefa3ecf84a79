"""The name the README has documented for the loader: ``from obman_gen.data import ObManDataset``
keeps working. The loader lives in :mod:`obman_gen.loader`."""
from obman_gen.loader import (DatasetNotFoundError, ObManDataset, ObManSampleError, collate_obman,
                              default_intrinsics, hand_model_file, load_hand_faces)

__all__ = ["DatasetNotFoundError", "ObManDataset", "ObManSampleError", "collate_obman", "default_intrinsics",
           "hand_model_file", "load_hand_faces"]
