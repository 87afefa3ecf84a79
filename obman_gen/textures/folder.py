"""A user-supplied folder of hand-skin textures (e.g. textures from hand scans).

    >>> lib = TextureFolder("~/data/hand_textures")
    >>> lib.split("train")[:2]          # paths
    >>> tex = lib.load(lib.split("train")[0])   # (H,W,3) uint8 RGB

Layouts:

* ``<root>/<subject>/<image>`` (any depth below the subject folder): textures
  are grouped by subject and whole subjects are split train/val/test in
  ObMan's 14/3/3 (of 20) proportions, so no person appears in two splits;
* a flat folder (images directly in ``root``): each file is assigned to a
  split by a hash of its name (stable as files are added or removed).

Images are read with OpenCV (PNG, JPEG, BMP, TIFF, WebP…); grayscale,
16-bit and alpha images are converted to 8-bit RGB. An unreadable file raises
:class:`TextureError` naming it.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import cv2
import numpy as np

from ..errors import UserError
from .subjects import SPLIT_FRACTIONS

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
SPLITS = ("train", "val", "test")


class TextureError(UserError, RuntimeError):
    """A texture file could not be read or decoded."""


def _hash01(text: str) -> float:
    h = hashlib.blake2b(text.encode("utf-8"), digest_size=8).digest()
    return int.from_bytes(h, "little") / 2.0 ** 64


def read_rgb(path: str | os.PathLike) -> np.ndarray:
    """Read an image file as (H,W,3) uint8 RGB.

    Raises:
        TextureError: missing, empty, corrupt or undecodable file (message names it).
    """
    path = Path(path)
    try:
        data = np.fromfile(str(path), dtype=np.uint8)
    except OSError as err:
        raise TextureError(f"cannot read texture {path}: {err}") from err
    if data.size == 0:
        raise TextureError(f"cannot decode texture {path}: the file is empty")
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise TextureError(f"cannot decode texture {path}: corrupt or unsupported image data "
                           f"({data.size} bytes)")
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype in (np.float32, np.float64):
        img = np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise TextureError(f"cannot use texture {path}: unsupported pixel type {img.dtype}")
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    elif img.shape[2] == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    else:
        raise TextureError(f"cannot use texture {path}: {img.shape[2]} channels")
    return np.ascontiguousarray(img)


def _split_names(names: list[str]) -> dict[str, str]:
    """name -> split for whole groups (subjects): 14/3/3 of 20, ordered by a name hash."""
    order = sorted(names, key=lambda s: (_hash01(s), s))
    n = len(order)
    n_val = int(np.floor(n * SPLIT_FRACTIONS["val"] + 0.5))
    n_test = int(np.floor(n * SPLIT_FRACTIONS["test"] + 0.5))
    if n >= 3:
        n_val, n_test = max(n_val, 1), max(n_test, 1)
    out = {}
    for i, s in enumerate(order):
        out[s] = "val" if i < n_val else "test" if i < n_val + n_test else "train"
    return out


class TextureFolder:
    """Hand textures found under ``root``, split by subject (sub-folders) or by file-name hash."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root).expanduser()
        if not self.root.is_dir():
            raise FileNotFoundError(f"hand texture folder {self.root} does not exist or is not a folder")
        files = sorted(p for p in self.root.rglob("*")
                       if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS
                       and not any(part.startswith(".") for part in p.relative_to(self.root).parts))
        if not files:
            raise FileNotFoundError(f"no images ({', '.join(IMAGE_EXTENSIONS)}) under {self.root}")
        self.paths: list[Path] = files
        rel = [p.relative_to(self.root) for p in files]
        #: True when textures are grouped as ``<subject>/<image>``
        self.by_subject = all(len(r.parts) >= 2 for r in rel)
        if self.by_subject:
            self._subject = {p: r.parts[0] for p, r in zip(files, rel)}
            split_of = _split_names(sorted(set(self._subject.values())))
            self._split = {p: split_of[self._subject[p]] for p in files}
        else:
            self._subject = {p: None for p in files}
            edges = np.cumsum([SPLIT_FRACTIONS[s] for s in SPLITS])
            self._split = {p: SPLITS[int(np.searchsorted(edges, _hash01(r.as_posix()), side="right"))]
                           for p, r in zip(files, rel)}

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, i: int) -> np.ndarray:
        return self.load(i)

    @property
    def subjects(self) -> list[str]:
        """Subject names (sub-folder names), sorted; empty for a flat folder."""
        return sorted({s for s in self._subject.values() if s is not None})

    def subject_of(self, path: str | os.PathLike) -> str | None:
        return self._subject[self._resolve(path)]

    def split_of(self, path: str | os.PathLike) -> str:
        return self._split[self._resolve(path)]

    def split(self, name: str) -> list[Path]:
        """Texture paths of one split ('train', 'val' or 'test'), sorted."""
        if name not in SPLITS:
            raise ValueError(f"unknown split {name!r}; valid: {', '.join(SPLITS)}")
        return [p for p in self.paths if self._split[p] == name]

    def _resolve(self, item) -> Path:
        if isinstance(item, (int, np.integer)):
            return self.paths[int(item)]
        p = Path(item)
        if not p.is_absolute():
            p = self.root / p
        if p not in self._split:
            raise KeyError(f"{item} is not a texture of {self.root}")
        return p

    def load(self, item: int | str | os.PathLike) -> np.ndarray:
        """(H,W,3) uint8 RGB of a texture given by index or path.

        Raises:
            TextureError: the file cannot be decoded (the message names it).
        """
        return read_rgb(self._resolve(item))
