"""Eigengrasps: a low-dimensional posture space (Ciocarlie & Allen's posture synergies).

For a MANO-schema hand the natural synergies are the leading PCA axes of its
pose space (``hands_components``), as in the GraspIt MANO model ObMan used.
Amplitudes are in units of each axis' standard deviation over the model's
posture library, so a box of ±2 covers plausible postures.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from obman_gen.hand.model import HandModel


@dataclass
class EigengraspBasis:
    mean: np.ndarray  # (45,) MANO hands_mean (axis-angle)
    axes: np.ndarray  # (k,45) components scaled by their standard deviation

    @classmethod
    def from_model(cls, model: HandModel, k: int = 6) -> "EigengraspBasis":
        comps = model.hands_components[:k]
        if model.hands_coeffs is not None and len(model.hands_coeffs) > 1:
            std = model.hands_coeffs[:, :k].std(axis=0)
        else:  # no posture library in the file: unit amplitudes
            std = np.ones(k)
        return cls(mean=model.hands_mean.copy(), axes=comps * std[:, None])

    @property
    def dim(self) -> int:
        return int(self.axes.shape[0])

    def posture(self, amplitudes: np.ndarray) -> np.ndarray:
        """(B,k) amplitudes -> (B,45) finger axis-angle pose."""
        return self.mean + np.asarray(amplitudes) @ self.axes
