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
        """A texture and its id for this sample (no body to match)."""
        k = int(rng.integers(len(self.items)))
        var = 0 if self.folder is not None else int(rng.integers(self.variants))
        return self.sample_key(k, var)

    def matched(self, rng: np.random.Generator) -> tuple[np.ndarray, str, np.ndarray]:
        """ObMan's skin-tone matching: draw the body's face colour, take the 3 split textures
        closest to it in HSV, pick one and shift its HSV toward the face colour.

        Returns the shifted texture, its id, and the face colour (sRGB floats) the body uses.
        """
        from obman_gen.textures import match_hand_texture, mean_skin_color

        if not hasattr(self, "_cands"):
            self._cands = [self.sample_key(k, 0) for k in range(len(self.items))]
            self._means = [mean_skin_color(t) for t, _ in self._cands]
        # The face colour: one of the split's skin tones, slightly varied (our body's skin is procedural).
        base = np.asarray(self._means[int(rng.integers(len(self._means)))], float)
        face = np.clip(base * rng.uniform(0.9, 1.1) + rng.normal(scale=0.02, size=3), 0.0, 1.0)
        k, shifted = match_hand_texture(face, [t for t, _ in self._cands], rng, k=3, means=self._means)
        return shifted, f"{self._cands[k][1]}+matched", face

    def sample_key(self, k: int, var: int) -> tuple[np.ndarray, str]:
        """Texture ``var`` of split item ``k`` (deterministic by key)."""
        if self.folder is not None:
            item = self.items[k]
            return self.cache.get(("folder", str(item)), lambda: self.folder.load(item)), f"folder:{item}"
        from obman_gen.textures import skin_texture

        subject = self.items[k]
        tex = self.cache.get((subject.subject_id, var), lambda: skin_texture(
            subject, self.size, derive_rng(0, "skin_texture", f"{subject.subject_id}/{var}"), model=self.model))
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
