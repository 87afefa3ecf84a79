"""Build the embedded body (deterministically; a few seconds, a maintainer's step: the result is
shipped, see :mod:`obman_gen.assets`).

skeleton (:mod:`.skeleton`) -> implicit skin (:mod:`.shape`, the right forearm fitted to the
hand's wrist stump by :mod:`.wrist`) -> mesh (:mod:`.mesh`) -> weights (:mod:`.skinning`) ->
labels, clothing and face regions (:mod:`.regions`) -> UVs (:mod:`.uv`).
"""
from __future__ import annotations

import time

import numpy as np

from ..seeding import derive_rng
from .model import BodyModel
from .regions import GARMENTS, Outfit, face_garments, face_labels, face_mask, face_regions, garment_fields, vertex_labels
from .shape import BodyShapeParams, BodySDF
from .skeleton import BODY_PART_LABELS, DESIGN_HAND_LENGTH, GROUND_Y, HEAD_TOP_Y, J, JOINT_NAMES, PARENTS
from .skinning import CHAIN_NAMES, skinning_weights
from .uv import uv_charts
from .wrist import measure_wrist_profile

VERSION = "2.0"  # 2.0: fitted to the 778-vertex embedded hand, shipped as a file


def _sizing(joints: np.ndarray, s: float, detail: float = 1.0):
    """Target edge length (m) at points: fine on the face, the hands and the right wrist seam;
    ``detail`` divides every length."""
    W_r, W_l = joints[J["right_wrist"]], joints[J["left_wrist"]]
    zones = [  # (centre, radius, edge length)
        (W_r + s * np.array([0.012, 0.0, 0.0]), 0.035 * s, 0.0045 * s),
        (W_r + s * np.array([0.10, 0.0, 0.0]), 0.07 * s, 0.010 * s),
        (W_l + s * np.array([0.07, -0.005, 0.0]), 0.085 * s, 0.0075 * s),
        (s * np.array([0.0, 0.625, 0.06]), 0.07 * s, 0.0075 * s),
        (s * np.array([0.0, 0.66, -0.01]), 0.11 * s, 0.012 * s),
        (joints[J["left_foot"]], 0.09 * s, 0.016 * s),
        (joints[J["right_foot"]], 0.09 * s, 0.016 * s),
    ]
    zones = [(c, r, e / detail) for c, r, e in zones]
    base = 0.026 * s / detail
    grade = 0.2

    def h(p: np.ndarray) -> np.ndarray:
        out = np.full(len(p), base)
        for c, r, e in zones:
            d = np.linalg.norm(p - c, axis=1)
            out = np.minimum(out, e + grade * np.maximum(d - r, 0.0))
        return out

    return h


def hand_length(hand) -> float:
    """Wrist joint to the middle fingertip (m) of a HandModel at rest."""
    tip = hand.v_template[hand.tip_vertex_ids["middle"]]
    return float(np.linalg.norm(tip - hand.rest_joints[0]))


def build_embedded_body(seed: int = 0, hand=None, spacing: float = 0.006, detail: float = 1.0) -> BodyModel:
    """Build the embedded body for the right hand ``hand`` (default: the embedded hand).

    ``seed`` 0 gives the canonical body (design proportions, short sleeves, trousers,
    shoes); other seeds draw girth, shoulder and hip breadth and the outfit from
    ``derive_rng(seed, "embedded_body")``. The body's size always follows the hand's
    length (stature ~ hand length / 0.108).

    Args:
        hand: the right ``HandModel`` to fit the wrist to (its frame: wrist joint at
            ``rest_joints[0]``, forearm along +x, palm -y, thumb +z).
        spacing: marching-cubes grid step (m, at the design scale).
        detail: mesh density multiplier (1: ~19K faces; 0.5: ~5K, for quick tests).
    """
    t0 = time.perf_counter()
    if hand is None:
        from ..hand.model import load_hand_model

        hand = load_hand_model("right")
    scale = hand_length(hand) / DESIGN_HAND_LENGTH
    if seed:
        rng = derive_rng(seed, "embedded_body")
        params, outfit = BodyShapeParams.sample(rng, scale), Outfit.sample(rng)
    else:
        params, outfit = BodyShapeParams(scale=scale), Outfit()
    from .mesh import extract_mesh  # marching cubes: a build's, not a render worker's import

    wrist = measure_wrist_profile(hand.v_template - hand.rest_joints[0], hand.faces)
    field_ = BodySDF(params, wrist)
    joints = field_.joints
    mesh = extract_mesh(field_, _sizing(joints, scale, detail), spacing=spacing * scale,
                        decimate_faces=int(20000 * min(max(detail, 0.7), 1.0) ** 2))
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    f = np.ascontiguousarray(mesh.faces, dtype=np.int64)

    nearest = field_.nearest_primitive(v)
    v_joint = field_.primitive_joints()[nearest]
    v_label = field_.primitive_labels()[nearest]
    weights, chain, arc = skinning_weights(v, f, joints, v_joint, scale)
    labels = face_labels(weights, f, v_label, v_joint)
    mask = face_mask(v, f, labels, scale)
    fields = garment_fields(v, chain, arc, joints, outfit, CHAIN_NAMES, scale)
    garment = face_garments(v, f, chain, arc, joints, outfit, CHAIN_NAMES, scale, fields=fields)
    region = face_regions(garment)
    vt, ft, layout = uv_charts(v, f, labels, mask, joints)
    return BodyModel(
        v_template=v, faces=f, joint_names=JOINT_NAMES, parents=PARENTS.copy(), rest_joints=joints.copy(),
        weights=weights, face_labels=labels, vt=vt, ft=ft, face_region=region, face_mask=mask, face_garment=garment, uv_layout=layout,
        hand_mount=np.eye(4), scale=float(scale),
        extras={
            "generator": "obman_gen.body", "version": VERSION, "seed": int(seed),
            "units": "m", "frame": "SMPL: +y up, facing +z, +x = body's left; pelvis joint at origin; T-pose",
            "part_labels": dict(BODY_PART_LABELS),
            "vertex_labels": vertex_labels(weights, v_label, v_joint),
            "vertex_chain": chain, "vertex_arc": arc, "chains": CHAIN_NAMES,
            # (V,3) signed per-vertex coverage (m) of each garment of "garments" (regions.garment_fields)
            "garment_fields": fields, "garments": GARMENTS,
            "wrist_profile": {"x_seam": wrist.x_seam, "centre": wrist.centre, "radii": wrist.radii,
                              "lift": wrist.lift},
            "shape_params": vars(params).copy(), "outfit": vars(outfit).copy(),
            "ground_y": GROUND_Y * scale, "head_top_y": HEAD_TOP_Y * scale,
            "hand_length_m": hand_length(hand), "detail": float(detail),
            "build_seconds": time.perf_counter() - t0,
        },
    )
