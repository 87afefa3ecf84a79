"""Segmentation labels, skin vs clothing regions and the facial area of the body mesh.

* ``face_labels`` (F,): SMPL+H part ids of :data:`.skeleton.BODY_PART_LABELS`. A vertex
  takes the label of its dominant skinning joint (SMPL's rule; the right wrist's
  stub is ``rightForeArm``), except where its nearest primitive carries its own label
  (the left thumb: ``leftHandIndex1``, SMPL+H's finger part); a face takes the label
  most of its corners have.
* ``face_region`` (F,): 'clothing' (a shirt with sleeves to :attr:`Outfit.sleeve`,
  trousers to :attr:`Outfit.trousers`, shoes) or 'skin' (head, neck, hands, the rest
  of the arms and legs); ``face_garment`` (F,) splits the clothing into 'shirt',
  'trousers' and 'shoes' (and 'skin') so each can get its own material.
* ``face_mask`` (F,) bool: the face (front of the head from chin to brow), the area
  whose colour the skin-tone matching samples; it has its own UV chart ('face').
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .skeleton import CHAINS, J, JOINT_LABEL, chain_polyline

SKIN, CLOTHING = "skin", "clothing"


@dataclass
class Outfit:
    """Clothing extents (m at the design scale)."""

    sleeve: float = 0.14      # sleeve end, along the arm past the shoulder joint
    trousers: float = 0.03    # trouser hem, above the ankle joint (shoes reach 0.035 above it)
    neckline: float = 0.445   # shirt collar height at the back (front is 3 cm lower)
    shoes: bool = True

    @classmethod
    def sample(cls, rng: np.random.Generator) -> "Outfit":
        return cls(sleeve=float(rng.choice([0.04, 0.14, 0.22, 0.36])),
                   trousers=float(rng.choice([0.03, 0.03, 0.30, 0.50])),
                   neckline=float(rng.uniform(0.42, 0.45)), shoes=bool(rng.random() < 0.9))


def _face_mode(vlabel: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b, c = vlabel[faces[:, 0]], vlabel[faces[:, 1]], vlabel[faces[:, 2]]
    return np.where(b == c, b, a)


def vertex_labels(weights: np.ndarray, nearest_label: np.ndarray, nearest_joint: np.ndarray) -> np.ndarray:
    """(V,) part id per vertex (see the module doc)."""
    lab = JOINT_LABEL[np.argmax(weights, axis=1)]
    own = nearest_label != JOINT_LABEL[nearest_joint]
    lab[own] = nearest_label[own]
    return lab


def face_labels(weights: np.ndarray, faces: np.ndarray, nearest_label: np.ndarray,
                nearest_joint: np.ndarray) -> np.ndarray:
    return _face_mode(vertex_labels(weights, nearest_label, nearest_joint), faces)


def face_mask(verts: np.ndarray, faces: np.ndarray, labels: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """(F,) True on the face: head faces inside an oval on the front of the head."""
    c = verts[faces].mean(axis=1) / scale
    oval = (c[:, 0] / 0.07) ** 2 + ((c[:, 1] - 0.618) / 0.095) ** 2 <= 1.0
    return (labels == JOINT_LABEL[J["head"]]) & oval & (c[:, 2] > 0.025)


def face_garments(verts: np.ndarray, faces: np.ndarray, chain: np.ndarray, s: np.ndarray, joints: np.ndarray,
                  outfit: Outfit, chain_names: tuple[str, ...], scale: float = 1.0) -> np.ndarray:
    """(F,) 'skin' / 'shirt' / 'trousers' / 'shoes' per face (the garment most of its corners wear)."""
    SHIRT, TROUSERS, SHOES = 1, 2, 3
    g = np.zeros(len(verts), np.int64)
    y = verts[:, 1] / scale
    z = verts[:, 2] / scale
    for c, name in enumerate(chain_names):
        idx = np.flatnonzero(chain == c)
        if not len(idx):
            continue
        _, arc = chain_polyline(name, joints, scale)
        if name == "spine":
            neck = outfit.neckline - 0.03 * np.clip(z[idx] / 0.08, 0.0, 1.0)
            g[idx] = np.where(y[idx] < neck, np.where(y[idx] < -0.05, TROUSERS, SHIRT), 0)
        elif name.endswith("arm"):
            sh = arc[CHAINS[name].index(name.replace("arm", "shoulder"))]
            off_neck = np.abs(verts[idx, 0] / scale) > 0.12
            shirt = (s[idx] < sh + scale * outfit.sleeve) & ((y[idx] < outfit.neckline + 0.02) | off_neck)
            g[idx] = np.where(shirt, SHIRT, 0)
        else:
            ankle = arc[CHAINS[name].index(name.replace("leg", "ankle"))]
            trousers = s[idx] < ankle - scale * outfit.trousers
            shoes = (s[idx] > ankle - scale * 0.035) & outfit.shoes
            g[idx] = np.where(shoes, SHOES, np.where(trousers, TROUSERS, 0))
    counts = np.stack([(g[faces] == k).sum(axis=1) for k in range(4)], axis=1)
    names = np.array([SKIN, "shirt", "trousers", "shoes"], dtype="<U8")
    return names[np.argmax(counts, axis=1)]


def face_regions(garments: np.ndarray) -> np.ndarray:
    """(F,) 'skin' / 'clothing' from the garments."""
    return np.where(garments == SKIN, SKIN, CLOTHING).astype("<U8")
