"""Assemble the embedded default hand as a MANO-schema model dict.

Pipeline: skeleton -> skin SDF -> mesh -> skinning weights -> shape space ->
joint regressor -> canonical postures -> sampled postures -> PCA -> UVs.
Everything but the posture sampling is independent of ``seed``; the sampling
draws from ``derive_rng(seed, "embedded_hand", "postures")``.
"""
from __future__ import annotations

import numpy as np

from obman_gen.geometry.meshing import project_onto

from ..schema import JOINT_NAMES, N_JOINTS
from .kinematics import pose_from_dofs
from .mano_order import N_MANO_VERTS, mano_permutation, n_tip_neighbours, refine_tips, reorder_vertices
from .collisions import CollisionModel
from .pose_space import fit_pca, sample_postures
from .postures import canonical_postures
from .regressor import joint_regressor
from .shape_space import SHAPE_COMPONENTS, shape_space
from .skeleton import FINGER_JOINTS, HandParams, build_skeleton, kintree_table
from .skinning import check_tip_parts, skinning_weights
from .surface import HandSDF, extract_mesh
from .uv import uv_charts

VERSION = "2.0"  # 2.0: exactly 778 vertices, fingertips at MANO's vertex ids
N_POSTURES = 2000
TARGET_FACES = 1500  # remeshing lands a little below 778 vertices; edge splits make it exact


def palm_width(verts: np.ndarray, weights: np.ndarray, skel) -> float:
    """Breadth (m, along z) of the skin across the MCP heads, thumb parts excluded."""
    x0 = 0.5 * (skel.J[JOINT_NAMES.index("index1"), 0] + skel.J[JOINT_NAMES.index("pinky1"), 0])
    thumb = [JOINT_NAMES.index(n) for n in ("thumb1", "thumb2", "thumb3")]
    sel = (np.abs(verts[:, 0] - x0) < 0.004) & ~np.isin(weights.argmax(axis=1), thumb)
    return float(np.ptp(verts[sel, 2]))


def build_embedded_hand(seed: int = 0) -> dict:
    """Build the embedded right hand (MANO schema + the extras of ``schema.EXTRA_KEYS``).

    Frame: metres, wrist joint at the origin, fingers along -x, dorsum +y, thumb +z.
    Exactly 778 vertices in an order MANO tools read (see :mod:`.mano_order`).

    Returns:
        dict with ``v_template`` (V,3), ``f`` (F,3) int64, ``kintree_table`` (2,16) int64,
        ``J`` (16,3), ``J_regressor`` (16,V), ``weights`` (V,16), ``shapedirs`` (V,3,10),
        ``posedirs`` (V,3,135) (zeros: no pose correctives), ``hands_components`` (45,45),
        ``hands_mean`` (45,), ``hands_coeffs`` (N,45), ``bs_style`` 'lbs', ``bs_type``
        'lrotmin', and ``vt``, ``ft``, ``joint_names``, ``tip_vertex_ids``, ``joint_axes``
        (16,3,3), ``joint_limits`` (16,3,2), ``obman_gen`` (provenance and parameters).
    """
    params = HandParams()
    skel = build_skeleton(params)
    field = HandSDF(skel)
    mesh = extract_mesh(field, target_faces=TARGET_FACES, n_vertices=N_MANO_VERTS - n_tip_neighbours())
    tip_points = {name: skel.tip(name) for name in FINGER_JOINTS}
    v, f, tips = refine_tips(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64),
                       tip_points, lambda p: project_onto(field, p))
    v = np.ascontiguousarray(v, dtype=np.float64)
    f = np.ascontiguousarray(f, dtype=np.int64)

    weights, coords = skinning_weights(skel, v, f, field.part_distances(v))
    shapedirs, joint_dirs = shape_space(skel, v, weights)
    J_regressor = joint_regressor(skel, v, coords, shapedirs, joint_dirs)

    collision = CollisionModel(skel, field.palm_sdf)
    postures = canonical_postures(skel, collision)
    dofs, _ = sample_postures(skel, postures, collision, N_POSTURES, seed)
    mean, components, coeffs = fit_pca(pose_from_dofs(dofs, skel.joint_axes))

    vt, ft, uv_layout = uv_charts(skel, v, f, weights)
    check_tip_parts(tips, weights)
    middle_tip = v[tips["middle"]]

    model = {
        "v_template": v,
        "f": f,
        "kintree_table": kintree_table(),
        "J": skel.J.copy(),
        "J_regressor": J_regressor,
        "weights": weights,
        "shapedirs": shapedirs,
        "posedirs": np.zeros((len(v), 3, 9 * (N_JOINTS - 1))),
        "hands_components": components,
        "hands_mean": mean,
        "hands_coeffs": coeffs,
        "bs_style": "lbs",
        "bs_type": "lrotmin",
        "vt": vt,
        "ft": ft,
        "joint_names": tuple(JOINT_NAMES),
        "tip_vertex_ids": tips,
        "joint_axes": skel.joint_axes.copy(),
        "joint_limits": skel.joint_limits.copy(),
        "obman_gen": {
            "generator": "obman_gen.hand.embedded",
            "version": VERSION,
            "seed": int(seed),
            "hand": "right",
            "units": "m",
            "frame": "wrist joint at origin; fingers -x, dorsum +y, thumb +z",
            "hand_length_m": float(np.linalg.norm(middle_tip - skel.J[0])),
            "palm_width_m": palm_width(v, weights, skel),
            "shape_components": [name for name, _ in SHAPE_COMPONENTS],
            "pose_dofs": "angles (15,3) about joint_axes rows [flexion, abduction, twist]; "
                         "R = R_flex @ R_abd @ R_twist (see kinematics.pose_from_dofs)",
            "posedirs": "zeros (no pose-corrective blend shapes)",
            "n_postures": int(len(coeffs)),
            "postures": {k: np.asarray(d, dtype=np.float64) for k, d in postures.items()},
            "uv_layout": uv_layout,
            "params": params.summary(),
            "vertex_order": "MANO-compatible: fingertips at manopth's ids, neighbours at smplx's and ObMan's",
        },
    }
    return reorder_vertices(model, mano_permutation(v, tips, weights.argmax(axis=1)))
