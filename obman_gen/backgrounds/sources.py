"""Background sources. Each lists image ids per split and loads one as RGB uint8 (H,W,3).

Splits are by image (or by photo for the embedded set) and fixed by a hash of the
id, so an image never changes split when others are added.
"""
from __future__ import annotations

import io
import os
import re
import struct
import warnings
from pathlib import Path

import cv2
import numpy as np

from obman_gen.errors import UserError
from obman_gen.seeding import derive_rng

SPLITS = ("train", "val", "test")


class BackgroundError(UserError, RuntimeError):
    """A background image could not be read; the message names the file (or database and key)."""


def split_of(key: str, fractions: tuple[float, float, float] = (0.8, 0.1, 0.1)) -> str:
    u = derive_rng(0, "background_split", key).random()
    c = np.cumsum(fractions)
    return SPLITS[int(np.searchsorted(c, u, side="right").clip(0, 2))]


#: Backgrounds end up as ~256 px crops: larger images are decoded at reduced size (JPEG's DCT
#: scaling) or downscaled, so a worker never holds more than about this many decoded pixels.
MAX_PIXELS = 4096 * 4096
#: Formats without reduced decoding are decoded whole first: above this they are refused.
MAX_FULL_DECODE_PIXELS = 8192 * 8192
_REDUCED = {2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4, 8: cv2.IMREAD_REDUCED_COLOR_8}


def image_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from the encoded image's header, without decoding pixels (None if unknown)."""
    from PIL import Image

    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24:  # IHDR comes first: width, height
        return struct.unpack(">II", data[16:24])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data)) as im:
                return im.size
    except Image.DecompressionBombError as exc:  # PIL refuses to open beyond ~179 MP; parse its message
        nums = [int(n) for n in re.findall(r"\d+", str(exc))]
        return (nums[0], 1) if nums else (MAX_FULL_DECODE_PIXELS + 1, 1)
    except Exception:  # noqa: BLE001 - unknown header: cv2 may still decode it (or says it cannot)
        return None


def decode_image(data: bytes, where: str) -> np.ndarray:
    """Encoded bytes (JPEG/PNG/WebP) -> RGB uint8 of at most ``MAX_PIXELS`` pixels.

    Raises BackgroundError naming ``where`` if undecodable, or if it is a non-JPEG image too
    large to decode whole (``MAX_FULL_DECODE_PIXELS``).
    """
    flag = cv2.IMREAD_COLOR
    size = image_size(data) if data else None
    if size is not None and size[0] * size[1] > MAX_PIXELS:
        n = size[0] * size[1]
        if data[:2] == b"\xff\xd8":  # JPEG: decode at 1/2, 1/4 or 1/8 scale directly
            factor = next((f for f in (2, 4, 8) if n / f**2 <= MAX_PIXELS), 8)
            flag = _REDUCED[factor]
        elif n > MAX_FULL_DECODE_PIXELS:
            raise BackgroundError(f"{where}: a {n / 1e6:.0f}-megapixel image is over the "
                                  f"{MAX_FULL_DECODE_PIXELS / 1e6:.0f} MP decoding cap; downscale it or remove it")
    img = cv2.imdecode(np.frombuffer(data, np.uint8), flag) if data else None
    if img is None or img.size == 0:
        raise BackgroundError(f"{where}: not a decodable image (corrupt or unsupported format)")
    h, w = img.shape[:2]
    if h * w > MAX_PIXELS:
        s = np.sqrt(MAX_PIXELS / (h * w))
        img = cv2.resize(img, (max(1, int(w * s)), max(1, int(h * s))), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


class ImageFolder:
    """Any folder tree of images (e.g. ImageNet's ``train/<wnid>/*.JPEG``)."""

    EXTS = {".jpg", ".jpeg", ".png", ".webp", ".bmp"}

    def __init__(self, root: str | os.PathLike, name: str = "folder"):
        self.root = Path(root)
        if not self.root.is_dir():
            raise BackgroundError(f"{self.root}: background folder not found; fix paths.backgrounds_dir / "
                                  f"paths.imagenet_root or leave it empty for the embedded backgrounds")
        self.name = name
        self._files = sorted(p for p in self.root.rglob("*") if p.suffix.lower() in self.EXTS)
        if not self._files:
            raise BackgroundError(f"{self.root}: no images ({', '.join(sorted(self.EXTS))}) found")
        self._by_split = {s: [] for s in SPLITS}
        for p in self._files:
            rel = str(p.relative_to(self.root))
            self._by_split[split_of(f"{name}:{rel}")].append(rel)

    def ids(self, split: str) -> list[str]:
        return self._by_split[split]

    def load(self, key: str) -> np.ndarray:
        path = self.root / key
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise BackgroundError(f"{path}: unreadable ({exc})") from exc
        return decode_image(data, str(path))

    def path_of(self, key: str) -> str:
        return str(self.root / key)


class LSUNSource:
    """LSUN scene databases: a folder holding ``<category>_<split>_lmdb/`` LMDB databases
    (``data.mdb``), or one such database. Keys are ASCII image ids, values encoded images."""

    def __init__(self, root: str | os.PathLike, cache_dir: str | os.PathLike | None = None):
        import lmdb  # noqa: F401  (fail early with a clear message if missing)

        root = Path(root)
        dbs = [root] if (root / "data.mdb").is_file() else sorted(p for p in root.iterdir()
                                                                 if (p / "data.mdb").is_file()) if root.is_dir() else []
        if not dbs:
            raise BackgroundError(f"{root}: no LSUN LMDB database (a folder with data.mdb, e.g. "
                                  f"bedroom_train_lmdb/) found; fix paths.lsun_root")
        self.name = "lsun"
        self.dbs = dbs
        self._envs: dict[str, object] = {}
        self._pid = os.getpid()
        self._by_split = {s: [] for s in SPLITS}
        for db in dbs:
            keys = self._keys(db, cache_dir)
            if not keys:
                raise BackgroundError(f"{db}: the LSUN LMDB database is empty (no images); fix paths.lsun_root")
            for key in keys:
                ref = f"{db.name}/{key}"
                self._by_split[split_of(f"lsun:{ref}")].append(ref)

    def _env(self, db_name: str):
        import lmdb

        if os.getpid() != self._pid:  # LMDB handles must not cross fork()
            self._envs, self._pid = {}, os.getpid()
        if db_name not in self._envs:
            path = next(d for d in self.dbs if d.name == db_name)
            self._envs[db_name] = lmdb.open(str(path), readonly=True, lock=False, readahead=False, meminit=False,
                                            max_readers=126)
        return self._envs[db_name]

    def _keys(self, db: Path, cache_dir) -> list[str]:
        cache = Path(cache_dir) / f"lsun_keys_{db.name}.txt" if cache_dir else None
        stamp = f"{(db / 'data.mdb').stat().st_size}"
        if cache and cache.is_file():
            lines = cache.read_text().splitlines()
            if lines and lines[0] == stamp:
                return lines[1:]
        import lmdb

        try:
            with self._env(db.name).begin(write=False) as txn:
                keys = [k.decode("ascii") for k in txn.cursor().iternext(keys=True, values=False)]
        except (lmdb.Error, UnicodeDecodeError) as exc:
            raise BackgroundError(f"{db}: not a readable LSUN LMDB database ({type(exc).__name__}: {exc}); "
                                  f"re-download it or fix paths.lsun_root") from None
        if cache:
            from obman_gen.atomic import write_text

            write_text(cache, "\n".join([stamp] + keys) + "\n")
        return keys

    def ids(self, split: str) -> list[str]:
        return self._by_split[split]

    def load(self, ref: str) -> np.ndarray:
        db_name, key = ref.split("/", 1)
        with self._env(db_name).begin(write=False) as txn:
            data = txn.get(key.encode("ascii"))
        if data is None:
            raise BackgroundError(f"{db_name}: key {key!r} not in the LSUN database")
        return decode_image(data, f"{db_name}[{key}]")

    def path_of(self, ref: str) -> str:
        return f"lsun:{ref}"


# Photos bundled with installed packages (scikit-image, matplotlib): no download needed.
_EMBEDDED = {
    "train": ["astronaut.png", "brick.png", "chelsea.png", "coffee.png", "grass.png", "gravel.png",
              "motorcycle_left.png", "rocket.jpg", "hubble_deep_field.jpg", "color.png"],
    "val": ["ihc.png", "retina.jpg", "camera.png"],
    "test": ["motorcycle_right.png", "grace_hopper.jpg", "coins.png"],
}


def _package_dir(package: str, *parts: str) -> Path | None:
    """A folder inside an installed package, found without importing it (matplotlib's import
    alone is a tenth of a render worker's start), or None when the package is not installed."""
    import importlib.util

    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations))).joinpath(*parts)


class EmbeddedPhotos:
    """Sample photos shipped inside scikit-image and matplotlib, split by photo."""

    def __init__(self):
        dirs = [d for d in (_package_dir("skimage", "data"), _package_dir("matplotlib", "mpl-data", "sample_data")) if d]
        self.name = "embedded"
        self._paths = {}
        for split, names in _EMBEDDED.items():
            for n in names:
                p = next((d / n for d in dirs if (d / n).is_file()), None)
                if p is not None:
                    self._paths[n] = (split, p)

    def ids(self, split: str) -> list[str]:
        return sorted(n for n, (s, _) in self._paths.items() if s == split)

    def load(self, key: str) -> np.ndarray:
        # PIL rather than cv2: two bundled PNGs carry an sRGB profile libpng warns about on every read.
        from PIL import Image

        path = self._paths[key][1]
        try:
            with Image.open(path) as im:
                return np.asarray(im.convert("RGB"))
        except OSError as exc:
            raise BackgroundError(f"{path}: not a decodable image ({exc})") from exc

    def path_of(self, key: str) -> str:
        return f"embedded:{key}"


class ProceduralBackgrounds:
    """Procedural images: smooth multi-octave noise, gradients, stripes and tiles in random
    palettes. ``n_per_split`` distinct seeds per split."""

    def __init__(self, n_per_split: int = 2000):
        self.name = "procedural"
        self.n = n_per_split

    def ids(self, split: str) -> list[str]:
        return [f"{split}/{i}" for i in range(self.n)]

    def load(self, key: str, size: int = 320) -> np.ndarray:
        rng = derive_rng(0, "procedural_background", key)
        kind = rng.integers(4)
        yy, xx = np.mgrid[0:size, 0:size] / size
        pal = rng.uniform(0, 255, size=(3, 3))
        if kind == 0:  # fractal noise
            f = np.zeros((size, size))
            for octave in range(5):
                n = 2 ** (octave + 2)
                small = rng.normal(size=(n, n)).astype(np.float32)
                f += cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC) / (1.6 ** octave)
            t = (f - f.min()) / (np.ptp(f) + 1e-9)
        elif kind == 1:  # gradient
            a = rng.uniform(0, 2 * np.pi)
            t = (np.cos(a) * xx + np.sin(a) * yy)
            t = (t - t.min()) / (np.ptp(t) + 1e-9)
        elif kind == 2:  # stripes
            a, freq = rng.uniform(0, np.pi), rng.uniform(3, 20)
            t = 0.5 + 0.5 * np.sign(np.sin(2 * np.pi * freq * (np.cos(a) * xx + np.sin(a) * yy)))
        else:  # tiles (floor-like)
            freq = rng.integers(3, 12)
            t = ((np.floor(xx * freq) + np.floor(yy * freq)) % 2) * 0.7 + 0.15
        t = t[..., None]
        img = (1 - t) * pal[0] + t * pal[1]
        img += rng.normal(scale=rng.uniform(0, 12), size=img.shape)
        return np.clip(img, 0, 255).astype(np.uint8)

    def path_of(self, key: str) -> str:
        return f"procedural:{key}"
