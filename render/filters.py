"""Visibility filters (ObMan's): enough hand, enough object, and the object not hidden by the hand."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from obman_gen.dataset.layout import HAND_LABELS, LABEL_OBJECT


@dataclass
class Visibility:
    hand_pixels: int  # hand pixels visible in HO
    obj_pixels_o: int  # object pixels in O (object alone)
    obj_pixels_ho: int  # object pixels still visible in HO
    ratio: float  # obj_pixels_ho / obj_pixels_o

    def reject_reason(self, min_hand: int, min_obj: int, min_ratio: float) -> str | None:
        if self.hand_pixels < min_hand:
            return "hand_pixels"
        if self.obj_pixels_o < min_obj:
            return "obj_pixels"
        if self.ratio < min_ratio:
            return "obj_occluded"
        return None


def hand_pixels(labels_ho: np.ndarray) -> int:
    return int(np.isin(labels_ho, HAND_LABELS).sum())


def visibility(labels_ho: np.ndarray, labels_o: np.ndarray) -> Visibility:
    o = int((labels_o == LABEL_OBJECT).sum())
    ho = int((labels_ho == LABEL_OBJECT).sum())
    return Visibility(hand_pixels(labels_ho), o, ho, ho / o if o else 0.0)
