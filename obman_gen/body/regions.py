"""Segmentation labels, skin vs clothing regions and the facial area of the body mesh.

* ``face_labels`` (F,): SMPL+H part ids of :data:`.skeleton.BODY_PART_LABELS`. A vertex
  takes the label of its dominant skinning joint (SMPL's rule; the right wrist's
  stub is ``rightForeArm``), except where its nearest primitive carries its own label
  (the left thumb: ``leftHandIndex1``, SMPL+H's finger part); a face takes the label
  most of its corners have.
* ``face_region`` (F,): 'clothing' (a shirt with sleeves to :attr:`Outfit.sleeve`,
  trousers to :attr:`Outfit.trousers`, shoes) or 'skin' (head, neck, hands, the rest
  of the arms and legs); ``face_garment`` (F,) splits the clothing into 'shirt',
  'trousers' and 'shoes' (and 'skin') so each can get its own material. Both come from
  ``garment_fields`` (V,3): smooth signed per-vertex coverage of each garment, from which
  the body atlas paints garment edges that cross triangles (smooth sleeves, collars, hems).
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


#: The garments, in painting order (later ones cover earlier ones: trousers over the shirt's hem).
GARMENTS: tuple[str, ...] = ("shirt", "trousers", "shoes")
_NONE = -1.0  # field value of a garment a chain never wears (m)
WAIST_Y = -0.05  # trousers' waistband height (design scale)
COLLAR_HALF_WIDTH, COLLAR_RISE = 0.06, 20.0  # the collar rises by COLLAR_RISE (|x| - half width)^2 (design m)
SHIRT_HEM_Y = -0.25  # the shirt's (hidden, tucked-in) hem, well inside the shortest trousers


def garment_fields(verts: np.ndarray, chain: np.ndarray, s: np.ndarray, joints: np.ndarray, outfit: Outfit,
                   chain_names: tuple[str, ...], scale: float = 1.0) -> np.ndarray:
    """(V,3) signed coverage of each of :data:`GARMENTS` per vertex (m): > 0 where it covers the vertex.

    Each value is a signed distance-like quantity (arc length along the limb to a sleeve or
    hem, height below the collar or the waist), smooth over the surface within a chain, so
    interpolated over a triangle and thresholded at 0 it gives a smooth garment edge that
    crosses triangles (the body atlas paints it that way, see
    :class:`obman_gen.textures.body_atlas.BodyAtlas`).
    """
    f = np.full((len(verts), len(GARMENTS)), _NONE)
    y = verts[:, 1] / scale
    z = verts[:, 2] / scale
    # The collar (3 cm lower at the front, rising smoothly over the shoulders so they stay
    # covered) and the waist are the same functions of the position on every chain, so they do
    # not step where the chains meet (neck base, armpits, hips).
    neck = (outfit.neckline - 0.03 * np.clip(z / 0.08, 0.0, 1.0)
            + COLLAR_RISE * np.maximum(np.abs(verts[:, 0] / scale) - COLLAR_HALF_WIDTH, 0.0) ** 2)
    collar = scale * (neck - y)
    waist = scale * (WAIST_Y - y)
    for c, name in enumerate(chain_names):
        idx = np.flatnonzero(chain == c)
        if not len(idx):
            continue
        _, arc = chain_polyline(name, joints, scale)
        if name.endswith("arm"):
            sh = arc[CHAINS[name].index(name.replace("arm", "shoulder"))]
            f[idx, 0] = np.minimum(sh + scale * outfit.sleeve - s[idx], collar[idx])
            continue
        # torso and legs: the shirt from the collar to below the waist (tucked in: the trousers cover it)
        f[idx, 0] = np.minimum(collar[idx], scale * (y[idx] - SHIRT_HEM_Y))
        f[idx, 1] = waist[idx]
        if name != "spine":
            ankle = arc[CHAINS[name].index(name.replace("leg", "ankle"))]
            f[idx, 1] = np.minimum(waist[idx], ankle - scale * outfit.trousers - s[idx])
            if outfit.shoes:
                f[idx, 2] = s[idx] - (ankle - scale * 0.035)
    return f


def vertex_garments(fields: np.ndarray) -> np.ndarray:
    """(V,) 0 skin, else 1 + index into :data:`GARMENTS` of the topmost garment covering the vertex."""
    g = np.zeros(len(fields), np.int64)
    for k in range(len(GARMENTS)):
        g[fields[:, k] > 0] = k + 1
    return g


def face_garments(verts: np.ndarray, faces: np.ndarray, chain: np.ndarray, s: np.ndarray, joints: np.ndarray,
                  outfit: Outfit, chain_names: tuple[str, ...], scale: float = 1.0,
                  fields: np.ndarray | None = None) -> np.ndarray:
    """(F,) 'skin' / 'shirt' / 'trousers' / 'shoes' per face (the garment most of its corners wear).

    This per-face value picks a face's material (BSDF) only; the garment *colours* are painted
    per texel from :func:`garment_fields`, so their edges do not follow the triangles."""
    if fields is None:
        fields = garment_fields(verts, chain, s, joints, outfit, chain_names, scale)
    g = vertex_garments(fields)
    counts = np.stack([(g[faces] == k).sum(axis=1) for k in range(4)], axis=1)
    names = np.array([SKIN, *GARMENTS], dtype="<U8")
    return names[np.argmax(counts, axis=1)]


def face_regions(garments: np.ndarray) -> np.ndarray:
    """(F,) 'skin' / 'clothing' from the garments."""
    return np.where(garments == SKIN, SKIN, CLOTHING).astype("<U8")
