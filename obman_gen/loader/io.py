"""Per-sample file readers. Each opens, reads and closes its file inside the call, so
nothing (file handles, decoder state) is shared across DataLoader worker forks. Files are
read through a :class:`~obman_gen.confined.Confined` view of the dataset (inside its root,
regular files, sizes checked) and decoded by :mod:`obman_gen.dataset.decode` (headers checked
before allocating). Every failure raises :class:`ObManSampleError` naming the sample and the file."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from obman_gen.confined import Confined, UnsafePathError
from obman_gen.dataset.decode import MAX_BYTES, DecodeError, decode_color, decode_exr
from obman_gen.loader.errors import ObManSampleError


def read_bytes(path: Path, index: int, kind: str, files: Confined | None = None) -> bytes:
    """The bytes of a dataset file of ``kind`` (a key of :data:`~obman_gen.dataset.decode.MAX_BYTES`),
    read through ``files`` (the dataset's view; default: confined to the file's own folder)."""
    path = Path(path)
    try:
        return (files or Confined(path.parent)).read(path, MAX_BYTES[kind])
    except FileNotFoundError:
        raise ObManSampleError.at(index, path, "file missing") from None
    except UnsafePathError as exc:
        raise ObManSampleError.at(index, path, exc.problem) from None
    except OSError as exc:  # a checksum mismatch (loader/records.py) carries its own problem
        raise ObManSampleError.at(index, path, getattr(exc, "problem", None) or f"unreadable ({exc})") from None


def read_color(path: Path, index: int, files: Confined | None = None) -> np.ndarray:
    """An 8-bit 3-channel image as ``cv2.imread(p, 1)`` returns it: (H,W,3) uint8, channel order as on disk
    (BGR for photos; HO, H, O for segm/depth PNGs)."""
    path = Path(path)
    data = read_bytes(path, index, "image", files)
    try:
        return decode_color(data, path.suffix)
    except DecodeError as exc:
        raise ObManSampleError.at(index, path, str(exc)) from None


def read_exr_channel(path: Path, channel: str, index: int, hw: tuple[int, int] | None = None,
                     files: Confined | None = None) -> np.ndarray:
    """One channel of an EXR as (H,W) float32 (our depth extra: channels HO, H, O, metres, 0 = background);
    ``hw``: the size its data window must have (the sample's images), checked before decoding."""
    data = read_bytes(path, index, "exr", files)
    try:
        return decode_exr(data, (channel,), hw)[channel]
    except DecodeError as exc:
        raise ObManSampleError.at(index, path, str(exc)) from None
