"""Skin-tone matching of hand textures to a body's face colour, as in ObMan.

ObMan: "For each body texture, the skin tone of the hand is matched to the
subject's face color. Based on the face skin color, we query in the HSV color
space the 3 closest hand texture matches. We further shift the HSV channels of
the hand to better match the person's skin tone."

    >>> means = [mean_skin_color(t, skin_mask(512)) for t in textures]
    >>> i, tex = match_hand_texture(face_rgb, textures, rng, k=3, means=means)

Colour conventions: RGB is sRGB, uint8 (0..255) or float (0..1; floats above
1 are read as 0..255); HSV has hue in turns [0,1), S and V in [0,1]. The HSV
distance uses the circular hue difference (so hues on both sides of red are
close), doubled so that it spans [0,1] like S and V.
"""
from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from .color import hsv_to_rgb, hue_difference, rgb_to_hsv, to_uint8


def _as_rgb01(rgb) -> np.ndarray:
    a = np.asarray(rgb)
    if a.dtype == np.uint8:
        return a.astype(np.float64) / 255.0
    a = a.astype(np.float64)
    return a / 255.0 if a.size and a.max() > 1.0 + 1e-9 else a


def mean_skin_color(texture: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """(3,) mean sRGB (floats in [0,1]) over a texture's skin texels.

    Args:
        texture: (H,W,3) uint8 or float image.
        mask: (H,W) bool of skin texels (e.g. :func:`obman_gen.textures.skin_mask`
            for the embedded hand's atlas: charts without nails). Without a mask
            the background is guessed: near-black and near-white texels and a
            flat fill colour (the colour of most of the image border, when it
            covers over 10% of the image) are ignored, as are the darkest and
            brightest 5% (nails, creases, highlights).
    """
    img = _as_rgb01(texture)
    if img.ndim != 3 or img.shape[2] < 3:
        raise ValueError(f"texture must be (H,W,3), got shape {img.shape}")
    px = img[..., :3].reshape(-1, 3)
    if mask is not None:
        m = np.asarray(mask, dtype=bool).reshape(-1)
        if m.shape[0] != px.shape[0]:
            raise ValueError(f"mask shape {np.shape(mask)} does not match texture {img.shape[:2]}")
        sel = px[m]
        if len(sel) == 0:
            raise ValueError("the skin mask selects no texels")
        return sel.mean(0)
    hsv = rgb_to_hsv(px)
    keep = (hsv[:, 2] > 0.06) & ~((hsv[:, 1] < 0.06) & (hsv[:, 2] > 0.94))
    q = to_uint8(img[..., :3])
    key_img = (q[..., 0].astype(np.int64) << 16) | (q[..., 1].astype(np.int64) << 8) | q[..., 2]
    key = key_img.reshape(-1)
    border = np.concatenate([key_img[0], key_img[-1], key_img[:, 0], key_img[:, -1]])
    vals, counts = np.unique(border, return_counts=True)
    fill = vals[np.argmax(counts)]
    if counts.max() > 0.4 * len(border) and np.mean(key == fill) > 0.1:  # a flat background fill
        keep &= key != fill
    sel = px[keep] if keep.any() else px
    lum = sel @ np.array([0.2126, 0.7152, 0.0722])
    lo, hi = np.percentile(lum, [5, 95])
    core = (lum >= lo) & (lum <= hi)
    return (sel[core] if core.any() else sel).mean(0)


def hsv_distance(hsv_a: np.ndarray, hsv_b: np.ndarray) -> np.ndarray:
    """Euclidean HSV distance with a circular hue term (hue difference doubled to span [0,1])."""
    a, b = np.asarray(hsv_a, dtype=np.float64), np.asarray(hsv_b, dtype=np.float64)
    dh = 2.0 * np.abs(hue_difference(a[..., 0], b[..., 0]))
    return np.sqrt(dh ** 2 + (a[..., 1] - b[..., 1]) ** 2 + (a[..., 2] - b[..., 2]) ** 2)


def closest_textures(face_rgb, means_rgb: np.ndarray, k: int = 3) -> np.ndarray:
    """Indices of the ``k`` mean colours closest to ``face_rgb`` in HSV, closest first (ties by index)."""
    face = rgb_to_hsv(_as_rgb01(face_rgb).reshape(3))
    hsv = rgb_to_hsv(np.stack([_as_rgb01(m).reshape(3) for m in means_rgb]))
    d = hsv_distance(hsv, face[None])
    order = np.lexsort((np.arange(len(d)), d))
    return order[:max(1, min(int(k), len(d)))]


def shift_hsv(rgb: np.ndarray, from_rgb, to_rgb, strength: float = 1.0) -> np.ndarray:
    """Shift an image's (or colour's) HSV channels so that ``from_rgb`` maps onto ``to_rgb``.

    Hue is rotated by the circular difference, saturation and value are scaled
    by the ratios (clipped to [0,1]); ``strength`` in [0,1] blends from no
    shift (0) to the full shift (1). uint8 in -> uint8 out, float in -> float out.
    """
    src = rgb_to_hsv(_as_rgb01(from_rgb).reshape(3))
    dst = rgb_to_hsv(_as_rgb01(to_rgb).reshape(3))
    arr = np.asarray(rgb)
    t = float(strength)
    dh = t * hue_difference(dst[0], src[0])
    ratios = [(dst[c] / src[c] if src[c] > 1e-6 else 1.0) ** t for c in (1, 2)]
    if arr.ndim == 3 and arr.shape[2] == 3:  # images: OpenCV's HSV (hue in degrees) is much faster
        hsv = cv2.cvtColor(_as_rgb01(arr).astype(np.float32), cv2.COLOR_RGB2HSV)
        hsv[..., 0] = (hsv[..., 0] + np.float32(360.0 * dh)) % np.float32(360.0)
        for c, ratio in zip((1, 2), ratios):
            hsv[..., c] = np.clip(hsv[..., c] * np.float32(ratio), 0.0, 1.0)
        out = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB).astype(np.float64)
    else:
        hsv = rgb_to_hsv(_as_rgb01(arr))
        hsv[..., 0] = (hsv[..., 0] + dh) % 1.0
        for c, ratio in zip((1, 2), ratios):
            hsv[..., c] = np.clip(hsv[..., c] * ratio, 0.0, 1.0)
        out = hsv_to_rgb(hsv)
    return to_uint8(out) if arr.dtype == np.uint8 else out


def match_hand_texture(face_rgb, candidates: Sequence[np.ndarray], rng: np.random.Generator, k: int = 3,
                       means: Sequence[np.ndarray] | None = None,
                       masks: np.ndarray | Sequence[np.ndarray | None] | None = None,
                       strength: float = 1.0) -> tuple[int, np.ndarray]:
    """Pick a hand texture for a face colour and shift it toward that colour (ObMan's recipe).

    Args:
        face_rgb: (3,) face skin colour, uint8 or float.
        candidates: hand textures (H,W,3), or their mean skin colours (3,).
        rng: picks one of the ``k`` closest at random.
        k: how many closest candidates to choose from (ObMan: 3).
        means: precomputed mean skin colours of the candidates (skips
            :func:`mean_skin_color`; recommended for a fixed library).
        masks: skin mask(s) for :func:`mean_skin_color` — one (H,W) mask for
            all candidates or one per candidate.
        strength: 0..1, how far the HSV shift goes (1: the mean lands on the face colour).

    Returns:
        (index of the chosen candidate, the shifted candidate — same kind and dtype).
    """
    if len(candidates) == 0:
        raise ValueError("no hand textures to match")
    if means is None:
        if masks is None or (isinstance(masks, np.ndarray) and masks.ndim == 2):
            masks = [masks] * len(candidates)
        means = [np.asarray(_as_rgb01(c)).reshape(3) if np.asarray(c).size == 3 else mean_skin_color(c, m)
                 for c, m in zip(candidates, masks)]
    elif len(means) != len(candidates):
        raise ValueError(f"{len(means)} means for {len(candidates)} candidates")
    top = closest_textures(face_rgb, np.asarray(means, dtype=np.float64), k)
    idx = int(top[int(rng.integers(len(top)))])
    return idx, shift_hsv(candidates[idx], means[idx], face_rgb, strength)
