"""DeepSDF-style signed-distance samples of a hand-object pair: the per-sample ``sdf_hand/<id>.npz``,
``sdf_obj/<id>.npz`` and ``norm/<id>.npz`` that gSDF and AlignSDF read (AlignSDF's
``PreprocessMesh``, run on each sample's hand and object meshes).

Frames and units. The caller's vertices are in metres, in one frame of its choice (the exporters pass
the OpenCV camera frame). :func:`sdf_normalisation` maps both meshes into one normalised frame,
``p_norm = (p + offset) * scale``, where the pair fits in the unit sphere with a 3 % margin. Every
sample, sdf and variance here is in normalised units (1 = ``1 / scale`` metres). A reader maps back
with ``p = p_norm / scale - offset`` and ``sdf_m = sdf_norm / scale``.

Sampling (DeepSDF's proportions and variances, in normalised units). 47/50 of the samples lie near
the surface. Area-weighted surface points each give two samples, perturbed by N(0, 0.005 I) and by
N(0, 0.0005 I). These are *variances*, so σ = √0.005 and √0.0005. The other 3/50 are uniform in the
cube [-1, 1]³.

Values. Each sample gets the exact signed distance to its own mesh and to the other mesh
(:func:`obman_gen.geometry.distance.signed_closest`, negative inside), and the closest face of each.
The original voted the sign from rendered views and dropped the samples whose 11 votes disagreed. An
exact distance drops nothing, so each file holds all ``n_points`` rows, split into ``pos`` (sdf > 0)
and ``neg`` (sdf <= 0). Labels name the nearest hand part: every hand sample, and every object
sample's cross labels, take the labels of the nearest hand face (the lowest-numbered of the faces on
the closest edge or vertex: :func:`~obman_gen.geometry.distance.canonical_faces`, so the files do not
depend on the search's order). The original took a near-surface hand sample's labels from the face
it was drawn from, which names another finger for a few percent of the samples near the surface.
The object's own labels and the hand file's cross labels are zeros, as in the original.

The meshes must be closed and wound outward (seal MANO's open wrist with
:func:`obman_gen.geometry.meshing.seal_boundary`): the sign, and hence the pos/neg split, depend on it.
"""
from __future__ import annotations

import logging

import numpy as np

from obman_gen.geometry.distance import TriangleBVH, canonical_faces, signed_closest

log = logging.getLogger(__name__)

#: DeepSDF's defaults (PreprocessMesh ``-var``, and ``/10`` for the second shell): variances per
#: axis of the two perturbations, normalised units².
VARIANCE = 0.005
SECOND_VARIANCE = VARIANCE / 10
#: The fraction of the samples that lie near the surface (the rest are uniform in the cube).
NEAR_SURFACE_FRACTION = (47, 50)
#: Half the side of the uniform samples' cube, normalised units.
CUBE_HALF_SIDE = 1.0
#: max_dist = BUFFER × the largest distance of a vertex to the centre.
BUFFER = 1.03
#: The npz keys of one sample's file, in the order of the spec's table.
SDF_KEYS = ("pos", "neg", "pos_other", "neg_other", "lab_pos", "lab_neg", "lab_pos_other", "lab_neg_other")
N_LABEL_COLUMNS = 4  # finger, part, contact region, seal flag


# ----------------------------------------------------------------------------- normalisation


def sdf_normalisation(verts_a: np.ndarray, verts_b: np.ndarray) -> tuple[np.ndarray, float]:
    """``(offset (3,) float32, scale)`` of the pair's normalised frame, ``p_norm = (p + offset) * scale``.

    The centre is the centre of the joint axis-aligned box of both vertex sets (V_a,3), (V_b,3). Then
    ``max_dist = 1.03 ×`` the largest distance of any vertex to the centre, ``offset = -centre`` and
    ``scale = 1 / max_dist``. Both are rounded to float32, as the file stores them, and the samples
    are made with the rounded values, so a reader's inverse matches the samples. (The original C++
    took the box's z max from the hand's y max, a typo. Its files carry it, but readers only use
    the stored offset and scale, so the correct box is as good for them.)
    """
    v = np.concatenate([np.asarray(verts_a, np.float64).reshape(-1, 3), np.asarray(verts_b, np.float64).reshape(-1, 3)])
    if not len(v) or not np.isfinite(v).all():
        raise ValueError("sdf_normalisation needs finite vertices")
    centre = (v.min(axis=0) + v.max(axis=0)) / 2
    max_dist = BUFFER * float(np.linalg.norm(v - centre, axis=1).max())
    if not max_dist > 0:
        raise ValueError("sdf_normalisation: all vertices coincide")
    return (-centre).astype(np.float32), float(np.float32(1.0 / max_dist))


def normalise(points: np.ndarray, offset: np.ndarray, scale: float) -> np.ndarray:
    """(P,3) float64 ``(points + offset) * scale``: points (P,3) into the normalised frame."""
    return (np.asarray(points, np.float64) + np.asarray(offset, np.float64)) * float(scale)


# ----------------------------------------------------------------------------- sampling


def surface_points(verts: np.ndarray, faces: np.ndarray, n: int,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points uniform on the mesh's area (verts (V,3), faces (F,3)): (n,3) points and their
    (n,) int64 source faces."""
    tri = np.asarray(verts, np.float64)[np.asarray(faces, np.int64)]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    cdf = np.cumsum(area)
    if not cdf[-1] > 0:
        raise ValueError("surface_points: the mesh has no area")
    face = np.minimum(np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right"), len(tri) - 1)
    r1, r2 = rng.random((2, n))
    s = np.sqrt(r1)  # uniform on the triangle (Osada et al. 2002)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
    return np.einsum("nk,nkd->nd", w, tri[face]), face.astype(np.int64)


def sdf_sample_points(verts: np.ndarray, faces: np.ndarray, n_points: int,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The ``n_points`` sample positions of one mesh (verts (V,3), faces (F,3), normalised frame):
    (n_points,3) float64 and each one's (n_points,) int64 source face (-1 for a uniform sample).

    Rows ``2i`` and ``2i + 1`` are surface point i plus N(0, VARIANCE I) and plus
    N(0, SECOND_VARIANCE I); there are ``(47 n_points // 50) // 2`` surface points (9400 of 20000). The
    remaining rows are uniform in the cube [-1, 1]³.
    """
    n_surface = n_points * NEAR_SURFACE_FRACTION[0] // NEAR_SURFACE_FRACTION[1] // 2
    p, face = surface_points(verts, faces, n_surface, rng)
    near = np.empty((2 * n_surface, 3))
    near[0::2] = p + rng.normal(scale=np.sqrt(VARIANCE), size=p.shape)
    near[1::2] = p + rng.normal(scale=np.sqrt(SECOND_VARIANCE), size=p.shape)
    uniform = rng.uniform(-CUBE_HALF_SIDE, CUBE_HALF_SIDE, size=(n_points - 2 * n_surface, 3))
    source = np.concatenate([np.repeat(face, 2), np.full(len(uniform), -1, np.int64)])
    return np.concatenate([near, uniform]), source


# ----------------------------------------------------------------------------- the files


def _mesh(name: str, verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V,3) float64 verts and (F,3) int64 faces, checked: finite, F >= 1, indices in range."""
    v, f = np.asarray(verts, np.float64), np.asarray(faces, np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or not len(f):
        raise ValueError(f"{name} mesh must be verts (V,3) and faces (F,3) with F >= 1, got {v.shape} and {f.shape}")
    if f.min() < 0 or f.max() >= len(v):
        raise ValueError(f"{name} faces index outside its {len(v)} vertices")
    if not np.isfinite(v).all():
        raise ValueError(f"{name} mesh has non-finite vertices")
    return v, f


def _face_labels(labels: np.ndarray | None, n_faces: int) -> np.ndarray | None:
    if labels is None:
        return None
    labels = np.asarray(labels)
    if labels.shape != (n_faces, N_LABEL_COLUMNS) or not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f"face labels must be ({n_faces},{N_LABEL_COLUMNS}) integers, "
                         f"got {labels.shape} {labels.dtype}")
    return labels.astype(np.int32)


def _labels_of(labels: np.ndarray | None, face: np.ndarray) -> np.ndarray:
    """(N,4) int32: the labels of each face of ``face`` (N,), zeros without labels."""
    if labels is None:
        return np.zeros((len(face), N_LABEL_COLUMNS), np.int32)
    return labels[face]


def _sdf_file(points: np.ndarray, sdf: np.ndarray, sdf_other: np.ndarray, labels: np.ndarray,
              labels_other: np.ndarray, what: str) -> dict[str, np.ndarray]:
    """One npz's arrays, split into pos (sdf > 0) and neg (sdf <= 0) after rounding to float32, so that
    a stored 0 is in neg."""
    xyz, sdf, other = (np.asarray(x, np.float32) for x in (points, sdf, sdf_other))
    if not (np.isfinite(xyz).all() and np.isfinite(sdf).all() and np.isfinite(other).all()):
        raise ValueError(f"{what} samples: non-finite values")  # a reader's torch.cat would fail on them
    pos = sdf > 0
    for side, mask in (("outside (sdf > 0)", pos), ("inside (sdf <= 0)", ~pos)):
        if not mask.any():  # readers draw from both with replacement: an empty one fails there
            raise ValueError(f"none of the {len(sdf)} {what} samples lies {side} of the {what} mesh: it must be "
                             "closed and wound outward (seal an open one with seal_boundary)")
    out = {}
    for name, mask in (("pos", pos), ("neg", ~pos)):
        out[name] = np.ascontiguousarray(np.concatenate([xyz[mask], sdf[mask, None]], axis=1))
        out[f"{name}_other"] = np.ascontiguousarray(other[mask, None])
        out[f"lab_{name}"] = np.ascontiguousarray(labels[mask], dtype=np.int32)
        out[f"lab_{name}_other"] = np.ascontiguousarray(labels_other[mask], dtype=np.int32)
    return {k: out[k] for k in SDF_KEYS}


def sdf_samples(points: np.ndarray, own_verts: np.ndarray, own_faces: np.ndarray,
                other_verts: np.ndarray, other_faces: np.ndarray, own_face_labels: np.ndarray | None = None,
                other_face_labels: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """One mesh's npz arrays (SPEC §0.3's table) for its samples ``points`` (N,3), normalised frame.

    The own and other meshes are given as verts (V,3) and faces (F,3),
    in the same frame. Face labels (F,4) int, the hand's (:func:`obman_gen.hand.face_labels`), are
    given for whichever mesh is the hand, None for the object. Returns ``pos`` / ``neg`` float32
    (·,4) [x, y, z, sdf to own], ``pos_other`` / ``neg_other`` float32 (·,1) sdf to the other mesh, and
    ``lab_pos`` / ``lab_neg`` (labels of the nearest own face) and ``lab_pos_other`` /
    ``lab_neg_other`` (labels of the nearest other face; :func:`canonical_faces` on ties), int32
    (·,4), zeros where that mesh has no labels. Raises ValueError if pos or neg would be empty.
    """
    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or not np.isfinite(points).all():
        raise ValueError(f"points must be finite (N,3), got {points.shape}")
    own_verts, own_faces = _mesh("own", own_verts, own_faces)
    other_verts, other_faces = _mesh("other", other_verts, other_faces)
    own_labels = _face_labels(own_face_labels, len(own_faces))
    other_labels = _face_labels(other_face_labels, len(other_faces))
    sd, near = signed_closest(points, own_verts, own_faces, search=TriangleBVH(own_verts, own_faces))
    sd_other, near_other = signed_closest(points, other_verts, other_faces,
                                          search=TriangleBVH(other_verts, other_faces))
    return _sdf_file(points, sd, sd_other, _labels_of(own_labels, canonical_faces(near, own_faces)),
                     _labels_of(other_labels, canonical_faces(near_other, other_faces)), "own")


def sample_pair(hand_verts: np.ndarray, hand_faces: np.ndarray, hand_face_labels: np.ndarray | None,
                obj_verts: np.ndarray, obj_faces: np.ndarray, rng: np.random.Generator,
                n_points: int = 20000) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict[str, np.ndarray]]:
    """One sample's ``(sdf_hand npz, sdf_obj npz, norm npz)`` arrays from its closed hand mesh
    (verts (V,3) m, faces (F,3), labels (F,4) or None) and object mesh (verts (W,3) m, faces (G,3)),
    both in the caller's frame.

    ``norm`` is ``{'offset': (3,) float32, 'scale': (1,) float32}`` (:func:`sdf_normalisation`). Each
    file holds ``n_points`` samples of its mesh (:func:`sdf_sample_points`; hand first, then object,
    from ``rng``), in normalised coordinates, with :func:`sdf_samples`'s arrays. Each mesh is searched
    once for the samples of both.
    """
    hand_verts, hand_faces = _mesh("hand", hand_verts, hand_faces)
    obj_verts, obj_faces = _mesh("object", obj_verts, obj_faces)
    labels = _face_labels(hand_face_labels, len(hand_faces))
    offset, scale = sdf_normalisation(hand_verts, obj_verts)
    hand_v, obj_v = normalise(hand_verts, offset, scale), normalise(obj_verts, offset, scale)
    hand_p, _ = sdf_sample_points(hand_v, hand_faces, n_points, rng)
    obj_p, _ = sdf_sample_points(obj_v, obj_faces, n_points, rng)
    both = np.concatenate([hand_p, obj_p])
    hand_sd, hand_near = signed_closest(both, hand_v, hand_faces, search=TriangleBVH(hand_v, hand_faces))
    obj_sd, _ = signed_closest(both, obj_v, obj_faces, search=TriangleBVH(obj_v, obj_faces))
    n = len(hand_p)
    zeros = np.zeros((n, N_LABEL_COLUMNS), np.int32)
    near = _labels_of(labels, canonical_faces(hand_near, hand_faces))  # every sample: its nearest hand face's
    hand = _sdf_file(hand_p, hand_sd[:n], obj_sd[:n], near[:n], zeros, "hand")
    obj = _sdf_file(obj_p, obj_sd[n:], hand_sd[n:], zeros, near[n:], "object")
    log.debug("sdf samples: hand %d pos / %d neg, object %d pos / %d neg, scale %.4g",
              len(hand["pos"]), len(hand["neg"]), len(obj["pos"]), len(obj["neg"]), scale)
    return hand, obj, {"offset": offset, "scale": np.array([scale], np.float32)}
