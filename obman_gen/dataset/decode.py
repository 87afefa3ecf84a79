"""Decoding a dataset's files from their bytes, checking what each header declares first.

Decoders allocate what a header claims: a 40-byte JPEG can declare 65,500 × 65,500 pixels,
an EXR a 10⁶ × 10⁶ data window. Every reader of a dataset (the loader, ``verify``, the
exports) reads a file's bytes through :class:`obman_gen.confined.Confined` (its size checked
against :data:`MAX_BYTES`) and decodes them here, where the declared size is checked against
:data:`MAX_PIXELS` before the decoder runs. Each function raises :class:`DecodeError` with the
problem; the caller adds the file and the sample.
"""
from __future__ import annotations

import io
from typing import Any

import numpy as np

from obman_gen.safe_pickle import safe_loads

#: The widest side and the most pixels a dataset image may declare (ObMan's are 256²): a decoded
#: image of the most pixels is 48 MiB, so a reader decoding a few damaged ones stays far under 1 GB.
MAX_SIDE, MAX_PIXELS = 8192, 1 << 24
#: The most channels and parts an EXR of a dataset may declare (ours: one part, HO, H and O).
MAX_EXR_CHANNELS, MAX_EXR_PARTS = 16, 4
#: Size budgets (bytes) of a dataset's files, by kind: checked before a file is read.
MAX_BYTES = {"image": 64 << 20, "exr": 256 << 20, "meta": 64 << 20, "object": 1 << 30, "json": 64 << 20}
#: How deep a pickle's containers may nest (ours: 4).
MAX_NESTING = 32

_JPEG_EOI = b"\xff\xd9"
_PNG_SIG, _PNG_IEND = b"\x89PNG\r\n\x1a\n", b"IEND\xaeB`\x82"
_JPEG_SOF = frozenset({0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF})


class DecodeError(ValueError):
    """A file's bytes are not what its format allows; the message says what is wrong."""


def structure_problem(suffix: str, data: bytes) -> str | None:
    """Cheap container checks before decoding. libjpeg decodes a truncated JPEG without error
    (grey fill), and OpenCV's PNG decoder can spend seconds on a damaged chunk table, so
    JPEGs must end in their end-of-image marker and PNGs start with IHDR and end in IEND
    (both within the last 64 bytes, tolerating trailing padding)."""
    suffix = suffix.lower()
    if suffix in (".jpg", ".jpeg"):
        if data[:2] != b"\xff\xd8":
            return "not a JPEG (no start-of-image marker)"
        if _JPEG_EOI not in data[-64:]:
            return "truncated JPEG (no end-of-image marker)"
    if suffix == ".png":
        if not data.startswith(_PNG_SIG) or data[12:16] != b"IHDR":
            return "not a PNG (bad signature or header)"
        if _PNG_IEND not in data[-64:]:
            return "truncated PNG (no IEND chunk)"
    return None


def declared_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) that a PNG's IHDR or a JPEG's first frame header declares; None when the
    bytes hold neither (the decoder then refuses them)."""
    if data.startswith(_PNG_SIG) and len(data) >= 24:
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    if data[:2] != b"\xff\xd8":
        return None
    pos, n = 2, len(data)
    while pos + 4 <= n:
        if data[pos] != 0xFF:
            return None
        marker = data[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker == 0x01 or 0xD0 <= marker <= 0xD7:  # no length
            pos += 2
            continue
        length = int.from_bytes(data[pos + 2:pos + 4], "big")
        if marker in _JPEG_SOF:
            if pos + 9 > n:
                return None
            return int.from_bytes(data[pos + 7:pos + 9], "big"), int.from_bytes(data[pos + 5:pos + 7], "big")
        if marker == 0xDA or length < 2:  # scan data before any frame header
            return None
        pos += 2 + length
    return None


def check_pixels(width: int, height: int, what: str = "image", max_side: int = MAX_SIDE) -> None:
    """Refuse a declared size over ``max_side`` a side or :data:`MAX_PIXELS` (or empty) before anything
    is allocated for it."""
    if width <= 0 or height <= 0:
        raise DecodeError(f"{what} declares {width}×{height} pixels")
    if max(width, height) > max_side or width * height > MAX_PIXELS:
        raise DecodeError(f"{what} declares {width}×{height} pixels, more than a dataset image may have "
                          f"({max_side} a side, {MAX_PIXELS} in all): the header is damaged or the file is not from a dataset")


def decode_color(data: bytes, suffix: str, max_side: int = MAX_SIDE) -> np.ndarray:
    """A JPEG or PNG as ``cv2.imread(p, 1)`` returns it: (H,W,3) uint8, channel order as on disk;
    ``suffix`` ('.jpg', '.png') is the format the bytes must have."""
    import cv2

    problem = structure_problem(suffix, data) if data else "empty file"
    if problem:
        raise DecodeError(problem)
    size = declared_size(data)
    if size is None:
        raise DecodeError("no image header (not a JPEG or PNG)")
    check_pixels(*size, max_side=max_side)
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise DecodeError("not a decodable image")
    if (img.shape[1], img.shape[0]) != size:
        raise DecodeError(f"decodes to {img.shape[1]}x{img.shape[0]}, its header says {size[0]}x{size[1]}")
    return img


def decode_exr(data: bytes, channels: tuple[str, ...], hw: tuple[int, int] | None = None,
               max_side: int = MAX_SIDE) -> dict[str, np.ndarray]:
    """The named channels of a one-part EXR as (H,W) float32; the header's parts, channels and data
    window (``hw`` when given: the sample's image size) are checked before the pixels are read."""
    import OpenEXR

    if data[:4] != b"\x76\x2f\x31\x01":
        raise DecodeError("not an EXR (bad magic number)")
    try:
        head = OpenEXR.File(io.BytesIO(data), header_only=True)
        parts = head.parts
        if not 1 <= len(parts) <= MAX_EXR_PARTS:
            raise DecodeError(f"EXR has {len(parts)} parts")
        hdr = parts[0].header
        lo, hi = (np.asarray(c, np.int64) for c in hdr["dataWindow"])
        names = [c.name for c in hdr["channels"]]
    except DecodeError:
        raise
    except Exception as exc:  # OpenEXR raises OSError/RuntimeError/TypeError on damaged headers
        raise DecodeError(f"unreadable EXR header ({type(exc).__name__}: {exc})") from None
    shape = (int(hi[1] - lo[1] + 1), int(hi[0] - lo[0] + 1))
    check_pixels(shape[1], shape[0], "EXR data window", max_side)
    if hw is not None and shape != tuple(hw):
        raise DecodeError(f"EXR data window is {shape}, the image {tuple(hw)}")
    if len(names) > MAX_EXR_CHANNELS:
        raise DecodeError(f"EXR declares {len(names)} channels")
    missing = [c for c in channels if c not in names]
    if missing:
        raise DecodeError(f"no channel {missing[0]!r} (has {sorted(names)})")
    try:
        with OpenEXR.File(io.BytesIO(data), separate_channels=True) as f:
            chans = f.channels()
            out = {c: np.asarray(chans[c].pixels, dtype=np.float32) for c in channels}
    except Exception as exc:
        raise DecodeError(f"unreadable EXR ({type(exc).__name__}: {exc})") from None
    bad = [c for c, a in out.items() if a.shape != shape]
    if bad:
        raise DecodeError(f"channel {bad[0]!r} is {out[bad[0]].shape}, the data window {shape}")
    return out


def _plain(obj: Any, depth: int = 0) -> None:
    if depth > MAX_NESTING:
        raise DecodeError(f"containers nested deeper than {MAX_NESTING}")
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            raise DecodeError(f"an array of Python objects (dtype {obj.dtype}, shape {obj.shape}); "
                              f"a dataset's arrays hold numbers")
    elif isinstance(obj, dict):
        for k, v in obj.items():
            _plain(k, depth + 1)
            _plain(v, depth + 1)
    elif isinstance(obj, (list, tuple, set, frozenset)):
        for v in obj:
            _plain(v, depth + 1)


def decode_pickle(data: bytes, source: str) -> Any:
    """A pickle of a dataset (meta, object model, surface points) through the restricted unpickler,
    refused when it holds arrays of Python objects or nests deeper than :data:`MAX_NESTING`.
    Unpickled from memory, so a length an opcode claims cannot make it read past the bytes."""
    try:
        obj = safe_loads(data, source=source)
    except RecursionError:
        raise DecodeError(f"containers nested deeper than {MAX_NESTING}") from None
    _plain(obj)
    return obj
