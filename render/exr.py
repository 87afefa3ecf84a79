"""Read Blender's multilayer EXR back into numpy (the ``OpenEXR`` package; cv2 cannot read multilayer).

Blender 5.0 writes one EXR part per pass, named ``<ViewLayer>.<Pass>``, e.g.
``ViewLayer.Combined`` (one RGBA channel group), ``ViewLayer.Depth`` (channel
``ViewLayer.Depth.Z``) and ``ViewLayer.Material Index`` (channel ``... .X``; older
releases called it ``IndexMA``). Rows come top row first (image convention).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BACKGROUND_DEPTH = 1e9  # Cycles writes 1e10 on background pixels; anything above this is "no hit"


def read_channels(path: str) -> dict[str, np.ndarray]:
    """All channels of an EXR file (every part) as ``{name: array}``.

    Channel groups that OpenEXR merges (RGBA of a pass) come as (H,W,C) arrays, single
    channels as (H,W); all float32 for Blender's 32-bit output.
    """
    import OpenEXR

    out: dict[str, np.ndarray] = {}
    with OpenEXR.File(path, separate_channels=False) as f:
        for part in f.parts:
            for name, ch in part.channels.items():
                out[name] = np.asarray(ch.pixels)
    return out


def _find(channels: dict[str, np.ndarray], *keys: str) -> np.ndarray:
    for name, arr in channels.items():
        for k in keys:
            if name.endswith(k):
                return arr
    raise KeyError(f"none of the EXR channels {sorted(channels)} ends with {keys}; "
                   "was the pass enabled on the view layer?")


@dataclass
class Passes:
    """The passes one render writes. ``rgba`` is linear, premultiplied (film transparent)."""

    rgba: np.ndarray  # (H,W,4) float32, linear Rec.709, premultiplied alpha
    depth: np.ndarray  # (H,W) float32 planar camera-z distance (m), np.inf where nothing was hit
    material_index: np.ndarray  # (H,W) int32 exact material pass_index, 0 on background


def read_passes(path: str) -> Passes:
    """Combined + Depth + Material Index from one Blender multilayer EXR."""
    ch = read_channels(path)
    rgba = _find(ch, ".Combined", "Combined").astype(np.float32, copy=False)
    if rgba.ndim == 2:  # separate channels were written
        rgba = np.stack([_find(ch, f"Combined.{c}") for c in "RGBA"], axis=-1)
    depth = _find(ch, "Depth.Z", ".Z").astype(np.float32, copy=True)
    depth[~(depth < BACKGROUND_DEPTH)] = np.inf
    index = _find(ch, "Material Index.X", "IndexMA.X", "IndexMA")
    return Passes(rgba=rgba, depth=depth, material_index=np.rint(index).astype(np.int32))
