"""``ObManDataset``: a torch Dataset over the ObMan layout (ours or the original generator's).

It is :class:`~obman_gen.loader.read.SampleReader` (the reading, crops and augmentation, in numpy;
frames, units and random draws are documented there) with each sample's arrays turned into
tensors. This module is the one place of the base install that imports torch (``torch >= 2.1``):
``obman_gen.loader`` and ``obman_gen.data`` import it only when ``ObManDataset`` is asked for.
"""
from __future__ import annotations

import os
from typing import Any, Callable

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from obman_gen.loader.collate import collate_obman
from obman_gen.loader.read import SampleReader


def to_torch(sample: dict[str, Any]) -> dict[str, Any]:
    """A :class:`SampleReader` sample with every numpy array (0-d included) as a tensor sharing its
    memory; strings and ints stay as they are."""
    return {k: torch.from_numpy(v) if isinstance(v, np.ndarray) else v for k, v in sample.items()}


class ObManDataset(SampleReader, Dataset):
    """Samples of one split of an ObMan-layout dataset, as dicts of tensors.

    Arguments as :class:`~obman_gen.loader.read.SampleReader`, plus

        transform: a callable applied to each sample dict after loading and the built-in crop /
            augmentation (torchvision style: ``transform(sample) -> sample``).

    ``self.hand_faces[side]`` holds (F,3) int64 tensors. Batches: samples with ``return_obj_mesh``
    differ in size, so use :attr:`collate_fn` (``DataLoader(ds, collate_fn=ds.collate_fn)``) or
    :meth:`loader`.
    """

    #: The collate function for this dataset's samples (variable-size meshes become lists).
    collate_fn = staticmethod(collate_obman)

    def __init__(self, root: str | os.PathLike, split: str = "train", mode: str = "all", *args: Any,
                 transform: Callable[[dict[str, Any]], dict[str, Any]] | None = None, **options: Any) -> None:
        SampleReader.__init__(self, root, split, mode, *args, **options)
        self.transform = transform
        self.hand_faces = {side: torch.from_numpy(f) for side, f in self.hand_faces.items()}

    def __getitem__(self, k: int) -> dict[str, Any]:
        """:meth:`SampleReader.__getitem__` as tensors (same keys, shapes and dtypes), then ``transform``."""
        out = to_torch(SampleReader.__getitem__(self, k))
        return self.transform(out) if self.transform is not None else out

    def loader(self, batch_size: int = 1, shuffle: bool = False, **kwargs: Any) -> DataLoader:
        """A ``torch.utils.data.DataLoader`` over this dataset with :attr:`collate_fn` (kwargs pass through)."""
        kwargs.setdefault("collate_fn", self.collate_fn)
        return DataLoader(self, batch_size=batch_size, shuffle=shuffle, **kwargs)
