"""The loader's documented name: ``from obman_gen.data import read_sample, ObManDataset``.

Everything lives in :mod:`obman_gen.loader`; the torch names (``ObManDataset``, ``collate_obman``,
``to_torch``) are imported only when asked for, so the numpy reader works without torch.
"""
from __future__ import annotations

from typing import Any

import obman_gen.loader
from obman_gen.loader import (FIELDS, MODES, TORCH_NAMES, DatasetNotFoundError, ObManSampleError, SampleReader,
                              default_intrinsics, hand_model_file, load_hand_faces, read_sample)

__all__ = ["DatasetNotFoundError", "FIELDS", "MODES", "ObManSampleError", "SampleReader", "default_intrinsics",
           "hand_model_file", "load_hand_faces", "read_sample", *TORCH_NAMES]


def __getattr__(name: str) -> Any:
    if name in TORCH_NAMES:
        return getattr(obman_gen.loader, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
