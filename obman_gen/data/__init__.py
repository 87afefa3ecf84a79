"""Loading ObMan-layout datasets (ours or the original generator's) for training.

>>> from obman_gen.data import ObManDataset, collate_obman
>>> ds = ObManDataset("out/obman", split="train", mode="all", crop="hand", image_size=256)
>>> loader = torch.utils.data.DataLoader(ds, batch_size=32, num_workers=8, collate_fn=collate_obman)
"""
from obman_gen.data.collate import collate_obman
from obman_gen.data.dataset import ObManDataset, default_intrinsics, hand_model_file, load_hand_faces
from obman_gen.data.errors import ObManSampleError

__all__ = ["ObManDataset", "ObManSampleError", "collate_obman", "default_intrinsics", "hand_model_file",
           "load_hand_faces"]
