"""The background library: weighted sources, deterministic sampling and cropping to the image size."""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from obman_gen.backgrounds.sources import (
    BackgroundError,
    EmbeddedPhotos,
    ImageFolder,
    LSUNSource,
    ProceduralBackgrounds,
)


@dataclass
class BackgroundLibrary:
    sources: list  # objects with ids(split), load(key), path_of(key), name
    weights: list[float]
    _bad: dict[str, str] = field(default_factory=dict)  # path -> error, remembered for the run

    def sample(self, rng: np.random.Generator, split: str, width: int = 256, height: int = 256,
               max_tries: int = 50) -> tuple[np.ndarray, str, list[str]]:
        """A random background of ``split`` cropped and resized to (height, width, 3) uint8.

        A corrupt image is skipped (the next draw from the same ``rng`` is taken, so the
        result does not depend on what was drawn before) and reported in the third return
        value, so a bad file does not stop a shard. Known-bad files are not re-read.
        """
        errors: list[str] = []
        w = np.asarray([wt if src.ids(split) else 0.0 for src, wt in zip(self.sources, self.weights)], dtype=float)
        if w.sum() <= 0:
            raise BackgroundError(f"no background images for split {split!r} in any source "
                                  f"({', '.join(s.name for s in self.sources)})")
        for _ in range(max_tries):
            src = self.sources[int(rng.choice(len(self.sources), p=w / w.sum()))]
            ids = src.ids(split)
            key = ids[int(rng.integers(len(ids)))]
            path = src.path_of(key)
            if path in self._bad:
                errors.append(self._bad[path])
                continue
            try:
                img = src.load(key)
            except BackgroundError as exc:
                self._bad[path] = str(exc)
                errors.append(str(exc))
                continue
            return random_crop(img, rng, width, height), src.path_of(key), errors
        raise BackgroundError(f"{max_tries} background draws failed: " + "; ".join(errors))


def random_crop(img: np.ndarray, rng: np.random.Generator, width: int, height: int) -> np.ndarray:
    """A random square-ish crop (≥ 50% of the short side), random flip, resized to the output size."""
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    img = img[..., :3]
    h, w = img.shape[:2]
    side = int(min(h, w) * rng.uniform(0.5, 1.0))
    side = max(side, 1)
    y0 = int(rng.integers(0, h - side + 1))
    x0 = int(rng.integers(0, w - side + 1))
    crop = img[y0:y0 + side, x0:x0 + side]
    if rng.random() < 0.5:
        crop = crop[:, ::-1]
    interp = cv2.INTER_AREA if side > max(width, height) else cv2.INTER_LINEAR
    return np.ascontiguousarray(cv2.resize(np.ascontiguousarray(crop), (width, height), interpolation=interp))


def library_from_config(cfg) -> BackgroundLibrary:
    """User sources when configured (LSUN, ImageNet, a folder), else embedded photos + procedural."""
    p = cfg.paths
    sources, weights = [], []
    if p.lsun_root:
        sources.append(LSUNSource(p.lsun_root, cache_dir=p.cache_dir or None))
        weights.append(1.0)
    if p.imagenet_root:
        sources.append(ImageFolder(p.imagenet_root, name="imagenet"))
        weights.append(1.0)
    if p.backgrounds_dir:
        sources.append(ImageFolder(p.backgrounds_dir, name="folder"))
        weights.append(1.0)
    if not sources:
        sources = [EmbeddedPhotos(), ProceduralBackgrounds()]
        weights = [0.6, 0.4]
    return BackgroundLibrary(sources, weights)
