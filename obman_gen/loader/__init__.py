"""Loading ObMan-layout datasets (ours or the original generator's) for training.

>>> from obman_gen.loader import ObManDataset, collate_obman
>>> ds = ObManDataset("out/obman", split="train", mode="all", crop="hand", image_size=256)
>>> loader = ds.loader(batch_size=32, shuffle=True, num_workers=8)  # = DataLoader(..., collate_fn=ds.collate_fn)
"""
from obman_gen.loader.collate import collate_obman
from obman_gen.loader.dataset import ObManDataset, default_intrinsics, load_hand_faces
from obman_gen.dataset.layout import hand_model_file
from obman_gen.loader.errors import DatasetNotFoundError, ObManSampleError

__all__ = ["DatasetNotFoundError", "ObManDataset", "ObManSampleError",
           "collate_obman", "default_intrinsics", "hand_model_file",
           "load_hand_faces"]
