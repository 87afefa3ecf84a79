"""The embedded body: a skinned, segmented, UV-mapped procedural human that holds the hand.

``build_embedded_body(seed)`` builds it (deterministically; a few seconds, so callers
cache it): skeleton (:mod:`.skeleton`) -> implicit skin (:mod:`.shape`, the right
forearm fitted to the hand's wrist stump by :mod:`.wrist`) -> mesh (:mod:`.mesh`) ->
weights (:mod:`.skinning`) -> labels, clothing and face regions (:mod:`.regions`) ->
UVs (:mod:`.uv`). The mesh is one closed genus-0 surface; it has no right hand:
the right forearm ends in a cap hidden inside the mounted hand's wrist stump.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..seeding import derive_rng
from . import rig
from .regions import GARMENTS, Outfit, face_garments, face_labels, face_mask, face_regions, garment_fields, vertex_labels
from .shape import BodyShapeParams, BodySDF
from .skeleton import BODY_PART_LABELS, DESIGN_HAND_LENGTH, GROUND_Y, HEAD_TOP_Y, J, JOINT_NAMES, PARENTS
from .skinning import CHAIN_NAMES, skinning_weights
from .uv import uv_charts
from .wrist import WristProfile, measure_wrist_profile

VERSION = "2.0"  # 2.0: fitted to the 778-vertex embedded hand, shipped as a file


@dataclass
class BodyModel:
    """A posable body. Arrays are float64 metres in the body frame (SMPL's: +y up, facing +z,
    +x the body's left; pelvis joint at the origin; T-pose at rest)."""

    v_template: np.ndarray        # (V,3)
    faces: np.ndarray             # (F,3) int64, outward (counter-clockwise) winding
    joint_names: tuple[str, ...]  # SMPL order, 23 joints (no right hand)
    parents: np.ndarray           # (J,) int64, -1 for the root
    rest_joints: np.ndarray       # (J,3)
    weights: np.ndarray           # (V,J), rows sum to 1
    face_labels: np.ndarray       # (F,) int64 part ids of BODY_PART_LABELS (1..24)
    vt: np.ndarray                # (T,2) texture coordinates
    ft: np.ndarray                # (F,3) int64 indices into vt
    face_region: np.ndarray       # (F,) '<U8': 'skin' | 'clothing'
    face_mask: np.ndarray         # (F,) bool: the facial area (its own UV chart, uv_layout['face'])
    face_garment: np.ndarray      # (F,) '<U8': 'skin' | 'shirt' | 'trousers' | 'shoes'
    uv_layout: dict[str, tuple[float, float, float, float]]  # chart -> (u0, v0, u1, v1)
    hand_mount: np.ndarray        # (4,4): hand-local (wrist-relative) coords -> right-wrist rest frame
    scale: float                  # body size relative to the design body (hand length / 0.186 m)
    extras: dict[str, Any] = field(default_factory=dict)

    # ---- conveniences ------------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def joint_index(self, name: str) -> int:
        return self.joint_names.index(name)

    @property
    def face_uv(self) -> tuple[float, float, float, float]:
        """The face chart's (u0, v0, u1, v1) tile in the texture atlas."""
        return self.uv_layout["face"]

    @property
    def stature(self) -> float:
        """Standing height (m): ground to the top of the head."""
        return float(self.v_template[:, 1].max() - self.v_template[:, 1].min())

    # ---- posing ------------------------------------------------------------------------------
    def pose(self, body_pose: np.ndarray, root_rot: np.ndarray | None = None,
             root_trans: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose the body by LBS.

        Args:
            body_pose: (B,J,3) or (J,3) axis-angle per joint in its parent's frame (zeros: T-pose).
            root_rot: (B,3) axis-angle, root_trans (B,3) m: world = R(root_rot) @ x + root_trans,
                applied after the joint rotations, about the pelvis joint (the origin).

        Returns:
            verts (B,V,3), joints (B,J,3) posed joint positions, transforms (B,J,4,4) joint world
            transforms (rotation relative to rest, translation = posed joint position).
        """
        G = rig.forward_kinematics(self.rest_joints, self.parents, body_pose, root_rot, root_trans)
        verts = rig.skin(self.v_template, self.weights, self.rest_joints, G)
        return verts, G[:, :, :3, 3].copy(), G

    def right_wrist_frame(self, transforms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World frame (R, t) at the right wrist that the hand's local coordinates map through
        (see :func:`.attach.right_wrist_frame`)."""
        from .attach import right_wrist_frame

        return right_wrist_frame(transforms, self.hand_mount)

    def joint_transforms(self, body_pose: np.ndarray, root_rot: np.ndarray | None = None,
                         root_trans: np.ndarray | None = None) -> np.ndarray:
        """(B,J,4,4) joint world transforms only (no skinning; cheap)."""
        return rig.forward_kinematics(self.rest_joints, self.parents, body_pose, root_rot, root_trans)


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


def wrist_profile_of(body: BodyModel) -> WristProfile:
    p = body.extras["wrist_profile"]
    return WristProfile(float(p["x_seam"]), np.asarray(p["centre"]), np.asarray(p["radii"]),
                        None if p.get("lift") is None else np.asarray(p["lift"]))
