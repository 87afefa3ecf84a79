"""Synthetic skin "subjects": the people a hand-texture library is made of, and their split.

ObMan textures its hands from 176 hand scans of 20 subjects, 14 subjects for
training and 3 each for validation and test. :func:`subjects_library` makes a
deterministic library of synthetic subjects spanning Fitzpatrick skin types I
to VI (light to dark); :func:`split_subjects` splits any list of subjects in
the same 14/3/3 proportions, stratified by skin tone so that every split spans
light to dark.

Skin colours are specified in CIELAB (D65) after published skin-colour
measurements: dorsal skin ranges from L* ~ 72 (type I) to L* ~ 28 (type VI);
palms are lighter and less saturated than the dorsum, the more so the darker
the skin (palmar skin has little melanin).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from obman_gen.seeding import derive_rng, derive_seed

from .color import lab_to_srgb, srgb_to_lab

#: Fitzpatrick type -> (L* range of dorsal skin, a*, b*) anchors for sampling.
FITZPATRICK_LAB: dict[int, tuple[tuple[float, float], float, float]] = {
    1: ((69.0, 74.0), 8.5, 14.5),
    2: ((63.5, 68.5), 10.0, 16.5),
    3: ((57.0, 63.0), 11.0, 19.0),
    4: ((49.0, 56.0), 12.0, 20.5),
    5: ((39.0, 48.0), 12.0, 20.0),
    6: ((27.0, 37.0), 10.0, 16.0),
}

#: ObMan's subject split: 14 / 3 / 3 of 20 subjects.
SPLIT_FRACTIONS = {"train": 14 / 20, "val": 3 / 20, "test": 3 / 20}


@dataclass(frozen=True)
class SkinSubject:
    """One synthetic person's skin, in parameters the skin painter understands.

    Attributes:
        subject_id: unique name within a library (also the split key).
        fitzpatrick: skin type 1..6.
        base_rgb: dorsal (back of the hand) skin tone, sRGB floats in [0,1].
        palm_lightness: L* added on the palm (palms are lighter).
        palm_saturation: chroma factor on the palm (<1: palms are less saturated).
        palm_redness: a* added on the palm's eminences and finger pads (pinker).
        nail_rgb: nail plate colour, sRGB (the lunula and free edge are paler).
        crease_strength: 0..1 contrast of palmar creases and dorsal wrinkles.
        knuckle_darkening: 0..1 extra pigment over the dorsal knuckles.
        mottling: 0..1 amplitude of low-frequency tone variation.
        freckles: 0..1 density of freckles / small naevi on the dorsum.
        vein_tint: 0..1 visibility of bluish dorsal veins.
        redness: 0..1 redness of the knuckles, fingertips and palm edges.
        pattern_seed: fixes the subject's crease and freckle layout, so every
            texture of one subject (like several scans of a person) shares it.
    """

    subject_id: str
    fitzpatrick: int
    base_rgb: tuple[float, float, float]
    palm_lightness: float = 8.0
    palm_saturation: float = 0.8
    palm_redness: float = 2.0
    nail_rgb: tuple[float, float, float] = (0.85, 0.66, 0.62)
    crease_strength: float = 0.6
    knuckle_darkening: float = 0.3
    mottling: float = 0.4
    freckles: float = 0.0
    vein_tint: float = 0.3
    redness: float = 0.4
    pattern_seed: int = 0

    @property
    def base_lab(self) -> np.ndarray:
        return srgb_to_lab(np.asarray(self.base_rgb))

    @property
    def lightness(self) -> float:
        """L* of the dorsal base tone."""
        return float(self.base_lab[0])

    def to_dict(self) -> dict:
        d = asdict(self)
        d["base_rgb"] = [float(x) for x in self.base_rgb]
        d["nail_rgb"] = [float(x) for x in self.nail_rgb]
        return d


def _subject(i: int, n: int, seed: int) -> SkinSubject:
    rng = derive_rng(seed, "skin_subjects", i)
    ftype = 1 + (i * 6) // n
    # Position inside this type's group: lightness decreases through the library.
    group = [j for j in range(n) if 1 + (j * 6) // n == ftype]
    pos = (group.index(i) + 0.5) / len(group)
    (l_hi, l_lo) = FITZPATRICK_LAB[ftype][0][::-1]
    L = l_hi - (l_hi - l_lo) * (pos + rng.uniform(-0.4, 0.4) / len(group))  # stays in its sub-band
    a0, b0 = FITZPATRICK_LAB[ftype][1], FITZPATRICK_LAB[ftype][2]
    a = a0 + rng.uniform(-1.5, 1.5)
    b = b0 + rng.uniform(-2.5, 2.5)  # undertone: olive (higher b*) to pink (lower b*)
    base = lab_to_srgb([L, a, b])
    dark = (ftype - 1) / 5.0  # 0 light .. 1 dark
    # Nails: pinkish over the nail bed; on dark skin pinkish-beige and clearly lighter than the dorsum.
    nail_lab = np.array([max(L + 2 + 12 * dark, 60 - 14 * dark) + rng.uniform(-2, 2),
                         14.0 - 2 * dark + rng.uniform(-1.5, 1.5),
                         11.0 + 3 * dark + rng.uniform(-1.5, 1.5)])
    return SkinSubject(
        subject_id=f"synth{i:02d}",
        fitzpatrick=ftype,
        base_rgb=tuple(float(x) for x in base),
        palm_lightness=float(3.0 + 20.0 * dark ** 1.2 + rng.uniform(-1.0, 1.5)),
        palm_saturation=float(0.92 - 0.14 * dark + rng.uniform(-0.04, 0.04)),
        palm_redness=float(1.5 + 2.5 * (1 - dark) * rng.uniform(0.5, 1.0) + 1.5 * dark),
        nail_rgb=tuple(float(x) for x in lab_to_srgb(nail_lab)),
        crease_strength=float(np.clip(rng.normal(0.6, 0.12), 0.3, 0.95)),
        knuckle_darkening=float(np.clip(0.15 + 0.6 * dark + rng.normal(0, 0.08), 0.05, 0.9)),
        mottling=float(np.clip(rng.normal(0.45, 0.12), 0.15, 0.8)),
        freckles=float(np.clip((1 - dark) ** 2 * rng.uniform(0.0, 1.0) - 0.1, 0.0, 1.0)),
        vein_tint=float(np.clip((1 - dark) * rng.uniform(0.2, 0.7), 0.0, 1.0)),
        redness=float(np.clip((1 - 0.7 * dark) * rng.uniform(0.3, 0.8), 0.0, 1.0)),
        pattern_seed=derive_seed(seed, "skin_subject_pattern", i),
    )


def subjects_library(n: int = 24, seed: int = 0) -> list[SkinSubject]:
    """``n`` deterministic synthetic subjects from Fitzpatrick I (lightest) to VI (darkest).

    Types are spread evenly over the library (``n // 6`` or one more each) and
    dorsal lightness decreases monotonically with the index.
    """
    if n < 1:
        raise ValueError(f"need at least one subject, got n={n}")
    subs = [_subject(i, n, seed) for i in range(n)]
    return subs


def _count(n: int, frac: float) -> int:
    return int(np.floor(n * frac + 0.5))


def split_subjects(subjects: list[SkinSubject]) -> dict[str, list[SkinSubject]]:
    """Split subjects 14/3/3 (of 20) into train/val/test, disjoint, stratified by skin tone.

    Deterministic for a given set of subjects, whatever their order: subjects
    are ranked by lightness (ties by id) and val/test take evenly spaced ranks
    so every split spans light to dark. Counts are ``round(n * 3/20)`` for val
    and test (at least one each when n >= 3), the rest train.
    """
    subs = sorted(subjects, key=lambda s: (-round(s.lightness, 6), s.subject_id))
    ids = [s.subject_id for s in subs]
    if len(set(ids)) != len(ids):
        raise ValueError("subject ids must be unique")
    n = len(subs)
    n_val = _count(n, SPLIT_FRACTIONS["val"])
    n_test = _count(n, SPLIT_FRACTIONS["test"])
    if n >= 3:
        n_val, n_test = max(n_val, 1), max(n_test, 1)
    taken: dict[int, str] = {}

    def place(name: str, k_total: int, phase: float) -> None:
        for k in range(k_total):
            p = int(np.floor((k + phase) * n / k_total))
            for off in range(n):  # nearest free rank
                for q in (p + off, p - off):
                    if 0 <= q < n and q not in taken:
                        taken[q] = name
                        break
                else:
                    continue
                break

    place("val", n_val, 0.25)
    place("test", n_test, 0.75)
    out: dict[str, list[SkinSubject]] = {"train": [], "val": [], "test": []}
    for i, s in enumerate(subs):
        out[taken.get(i, "train")].append(s)
    return out
