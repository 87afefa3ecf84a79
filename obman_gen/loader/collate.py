"""Batching samples whose tensors may differ in size."""
from __future__ import annotations

from typing import Any

import torch
from torch.utils.data import default_collate


#: Keys whose size varies per sample by design; always listed (or padded), never stacked.
VARIABLE_KEYS = ("obj_verts", "obj_faces")


def collate_obman(batch: list[dict[str, Any]], pad: bool = False) -> dict[str, Any]:
    """Collate ObManDataset samples: tensors of equal shape are stacked (as ``default_collate``);
    VARIABLE_KEYS and any other tensors whose shapes differ across the batch (``verts3d`` when
    hand models are mixed) become a list of B tensors, or with ``pad=True`` are zero-padded along
    dim 0 to the longest, (B, N_max, …), with ``<key>_len`` (B,) int64 lengths. Strings -> list of str.

    Use as ``DataLoader(ds, collate_fn=collate_obman)`` or
    ``functools.partial(collate_obman, pad=True)``.
    """
    out: dict[str, Any] = {}
    for key in batch[0]:
        vals = [b[key] for b in batch]
        if isinstance(vals[0], torch.Tensor) and (key in VARIABLE_KEYS or any(v.shape != vals[0].shape for v in vals)):
            if pad:
                n = max(v.shape[0] for v in vals)
                padded = vals[0].new_zeros((len(vals), n, *vals[0].shape[1:]))
                for i, v in enumerate(vals):
                    padded[i, : v.shape[0]] = v
                out[key] = padded
                out[f"{key}_len"] = torch.tensor([v.shape[0] for v in vals], dtype=torch.int64)
            else:
                out[key] = vals
        else:
            out[key] = default_collate(vals)
    return out
