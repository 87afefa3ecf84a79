"""Per-worker texture caches for the scene sampler.

A texture's content depends only on its key (subject/variant or object/variant), never
on which samples a worker rendered before, so sample content stays deterministic; the
cache only saves repainting (a 512² skin texture costs ~0.2 s).
"""
from __future__ import annotations

from collections import OrderedDict
from typing import Callable

import numpy as np

from obman_gen.seeding import derive_rng


class LRU:
    def __init__(self, size: int):
        self.size, self._d = size, OrderedDict()

    def get(self, key, make: Callable[[], np.ndarray]) -> np.ndarray:
        if key in self._d:
            self._d.move_to_end(key)
            return self._d[key]
        val = make()
        self._d[key] = val
        if len(self._d) > self.size:
            self._d.popitem(last=False)
        return val


class SkinPool:
    """Hand skin textures of one split: procedural subjects (or a user folder), a few variants each."""

    def __init__(self, split: str, model, folder: str | None = None, size: int = 256, variants: int = 3):
        self.split, self.model, self.size, self.variants = split, model, size, variants
        self.cache = LRU(64)
        self.folder = None
        if folder:
            from obman_gen.textures import TextureFolder

            self.folder = TextureFolder(folder)
            self.items = list(self.folder.split(split))
        else:
            from obman_gen.textures import split_subjects, subjects_library

            self.items = split_subjects(subjects_library(24, seed=0))[split]
        if not self.items:
            raise ValueError(f"no hand textures for split {split!r}" + (f" in {folder}" if folder else ""))

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, str]:
        """A texture and its id for this sample."""
        k = int(rng.integers(len(self.items)))
        if self.folder is not None:
            item = self.items[k]
            return self.cache.get(("folder", str(item)), lambda: self.folder.load(item)), f"folder:{item}"
        subject = self.items[k]
        var = int(rng.integers(self.variants))
        from obman_gen.textures import skin_texture

        key = (subject.subject_id, var)
        tex = self.cache.get(key, lambda: skin_texture(subject, self.size, derive_rng(0, "skin_texture", f"{subject.subject_id}/{var}"),
                                                      model=self.model))
        return tex, f"procedural_skin:{subject.subject_id}/{var}"


class ObjectTexturePool:
    """Procedural object textures (a few variants per object); ShapeNet's own images win when present."""

    def __init__(self, size: int = 256, variants: int = 3):
        self.size, self.variants, self.cache = size, variants, LRU(64)

    def sample(self, rng: np.random.Generator, object_id: str, mesh) -> tuple[np.ndarray | None, str | None]:
        if mesh.metadata.get("vt") is None:
            return None, None
        tex_path = mesh.metadata.get("texture")
        if tex_path:
            import cv2

            img = cv2.imread(str(tex_path), cv2.IMREAD_COLOR)
            if img is not None:
                return self.cache.get(("file", str(tex_path)), lambda: cv2.cvtColor(img, cv2.COLOR_BGR2RGB)), str(tex_path)
        var = int(rng.integers(self.variants))
        from obman_gen.textures import object_texture_for_mesh

        tex = self.cache.get((object_id, var), lambda: object_texture_for_mesh(
            mesh, derive_rng(0, "object_texture", f"{object_id}/{var}"), self.size))
        return tex, f"procedural_object:{object_id}/{var}"
