"""Background decoding never holds a huge image: big JPEGs decode at reduced scale, other huge
images are refused by their header (a 20000x20000 PNG is 48 KB on disk and 1.2 GB decoded)."""
from __future__ import annotations

import struct
import zlib

import cv2
import numpy as np
import pytest

from obman_gen.backgrounds.library import BackgroundLibrary
from obman_gen.backgrounds.sources import MAX_PIXELS, BackgroundError, ImageFolder, decode_image
from obman_gen.seeding import derive_rng


def _png_chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def huge_png(side: int = 20000) -> bytes:
    """A valid side x side 1-bit grey PNG, written row by row (never held decoded)."""
    comp, row = zlib.compressobj(9), b"\x00" + b"\x00" * ((side + 7) // 8)
    idat = b"".join(comp.compress(row) for _ in range(side)) + comp.flush()
    ihdr = struct.pack(">IIBBBBB", side, side, 1, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr) + _png_chunk(b"IDAT", idat) + _png_chunk(b"IEND", b"")


def test_huge_png_is_refused_from_its_header(tmp_path):
    data = huge_png()
    assert len(data) < 200_000
    with pytest.raises(BackgroundError, match=r"bomb\.png: a 400-megapixel image is over"):
        decode_image(data, str(tmp_path / "bomb.png"))


def test_large_jpeg_decodes_reduced():
    img = np.zeros((5000, 6000, 3), np.uint8)
    img[:, :3000] = (0, 0, 255)  # left half red (BGR)
    ok, buf = cv2.imencode(".jpg", img)
    out = decode_image(buf.tobytes(), "big.jpg")
    assert out.shape[0] * out.shape[1] <= MAX_PIXELS and out.shape[:2] == (2500, 3000)  # 1/2 scale
    assert out[1000, 500, 0] > 200 and out[1000, 2500, 0] < 50  # RGB, left half still red


def test_large_png_below_the_cap_is_downscaled():
    img = np.full((4500, 4200, 3), 90, np.uint8)
    ok, buf = cv2.imencode(".png", img)
    out = decode_image(buf.tobytes(), "big.png")
    assert out.shape[0] * out.shape[1] <= MAX_PIXELS and abs(out.shape[0] / out.shape[1] - 4500 / 4200) < 0.01


def test_a_huge_file_in_a_folder_is_skipped_and_reported(tmp_path):
    (tmp_path / "bomb.png").write_bytes(huge_png())
    for i in range(40):
        cv2.imwrite(str(tmp_path / f"ok_{i:02d}.png"), np.full((64, 64, 3), i, np.uint8))
    folder = ImageFolder(tmp_path)
    split = next(s for s in ("train", "val", "test") if "bomb.png" in folder.ids(s))
    lib = BackgroundLibrary([folder], [1.0])
    errors = []
    for k in range(60):
        img, path, errs = lib.sample(derive_rng(0, "t", k), split, 32, 32)
        assert img.shape == (32, 32, 3) and not path.endswith("bomb.png")
        errors += errs
    assert any("bomb.png" in e and "megapixel" in e for e in errors)
