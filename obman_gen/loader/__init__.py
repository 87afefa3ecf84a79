"""Reading ObMan-layout datasets (ours or the original generator's).

With numpy alone (the base install):

>>> from obman_gen.loader import SampleReader, read_sample
>>> sample = read_sample("out/obman", "train", 0, fields=("contacts",))   # dict of numpy arrays
>>> reader = SampleReader("out/obman", split="train", crop="hand", image_size=256)

For training in torch (``torch >= 2.1``, imported only when these names are asked for):

>>> from obman_gen.loader import ObManDataset, collate_obman
>>> ds = ObManDataset("out/obman", split="train", mode="all", crop="hand", image_size=256)
>>> loader = ds.loader(batch_size=32, shuffle=True, num_workers=8)  # = DataLoader(..., collate_fn=ds.collate_fn)
"""
from __future__ import annotations

from typing import Any

from obman_gen.dataset.layout import hand_model_file
from obman_gen.extras import require
from obman_gen.loader.errors import DatasetNotFoundError, ObManSampleError
from obman_gen.loader.read import FIELDS, MODES, SampleReader, default_intrinsics, load_hand_faces, read_sample

#: The names that need torch -> the module that defines them.
TORCH_NAMES = {"ObManDataset": "obman_gen.loader.dataset", "to_torch": "obman_gen.loader.dataset",
               "collate_obman": "obman_gen.loader.collate"}

__all__ = ["DatasetNotFoundError", "FIELDS", "MODES", "ObManSampleError", "SampleReader", "default_intrinsics",
           "hand_model_file", "load_hand_faces", "read_sample", *TORCH_NAMES]


def __getattr__(name: str) -> Any:
    # Module-level __getattr__ (PEP 562): a numpy-only install imports this package without torch.
    if name in TORCH_NAMES:
        import importlib

        require("torch", name)
        return getattr(importlib.import_module(TORCH_NAMES[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
