"""Per-sample file readers. Each opens, reads and closes its file inside the call, so
nothing (file handles, decoder state) is shared across DataLoader worker forks. Every
failure raises :class:`ObManSampleError` naming the sample and the file."""
from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from obman_gen.loader.errors import ObManSampleError

_JPEG_EOI = b"\xff\xd9"
_PNG_SIG, _PNG_IEND = b"\x89PNG\r\n\x1a\n", b"IEND\xaeB`\x82"


def structure_problem(path: Path, data: bytes) -> str | None:
    """Cheap container checks before decoding. libjpeg decodes a truncated JPEG without error
    (grey fill), and OpenCV's PNG decoder can spend seconds on a damaged chunk table, so
    JPEGs must end in their end-of-image marker and PNGs start with IHDR and end in IEND
    (both within the last 64 bytes, tolerating trailing padding)."""
    suffix = path.suffix.lower()
    if suffix in (".jpg", ".jpeg") and _JPEG_EOI not in data[-64:]:
        return "truncated JPEG (no end-of-image marker)"
    if suffix == ".png":
        if not data.startswith(_PNG_SIG) or data[12:16] != b"IHDR":
            return "not a PNG (bad signature or header)"
        if _PNG_IEND not in data[-64:]:
            return "truncated PNG (no IEND chunk)"
    return None


def _read_bytes(path: Path, index: int) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except FileNotFoundError:
        raise ObManSampleError.at(index, path, "file missing") from None
    except OSError as exc:
        raise ObManSampleError.at(index, path, f"unreadable ({exc})") from exc


def read_color(path: Path, index: int) -> np.ndarray:
    """An 8-bit 3-channel image as ``cv2.imread(p, 1)`` returns it: (H,W,3) uint8, channel order as on disk
    (BGR for photos; HO, H, O for segm/depth PNGs).

    """
    data = _read_bytes(path, index)
    problem = structure_problem(path, data)
    if problem:
        raise ObManSampleError.at(index, path, problem)
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR) if data else None
    if img is None:
        raise ObManSampleError.at(index, path, "not a decodable image")
    return img


def read_exr_channel(path: Path, channel: str, index: int) -> np.ndarray:
    """One channel of an EXR as (H,W) float32 (our depth extra: channels HO, H, O, metres, 0 = background)."""
    import OpenEXR

    if not os.path.isfile(path):
        raise ObManSampleError.at(index, path, "file missing")
    try:
        if hasattr(OpenEXR, "InputFile"):  # the classic API reads one channel, ~15% faster
            import Imath

            f = OpenEXR.InputFile(str(path))
            try:
                hdr = f.header()
                if channel not in hdr["channels"]:
                    raise KeyError(f"no channel {channel!r} (has {sorted(hdr['channels'])})")
                dw = hdr["dataWindow"]
                w, h = dw.max.x - dw.min.x + 1, dw.max.y - dw.min.y + 1
                buf = f.channel(channel, Imath.PixelType(Imath.PixelType.FLOAT))
            finally:
                f.close()
            return np.frombuffer(buf, np.float32).reshape(h, w).copy()
        with OpenEXR.File(str(path)) as f:
            chans = f.channels()
            if channel not in chans:
                raise KeyError(f"no channel {channel!r} (has {sorted(chans)})")
            return np.asarray(chans[channel].pixels, dtype=np.float32)
    except ObManSampleError:
        raise
    except Exception as exc:  # OpenEXR raises OSError/RuntimeError/TypeError on damaged files
        raise ObManSampleError.at(index, path, f"unreadable EXR ({type(exc).__name__}: {exc})") from exc
