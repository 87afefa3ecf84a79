"""The embedded default hand: schema, mesh validity, rig, shape and pose spaces, UVs.

Every property is checked on the shipped file (what users load) and on a fresh build by the
generator (what ``obman-gen hand --rebuild`` would ship), which need not be byte-identical."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from obman_gen.hand.embedded import build_embedded_hand, dofs_from_pose, pose_from_dofs
from obman_gen.hand.embedded.checks import self_intersections, uv_overlap_fraction
from obman_gen.hand.embedded.collisions import CollisionModel
from obman_gen.hand.embedded.pose_space import sample_postures
from obman_gen.hand.embedded.postures import canonical_postures
from obman_gen.hand.embedded.skeleton import FINGER_JOINTS, build_skeleton
from obman_gen.hand.embedded.surface import HandSDF
from obman_gen.hand.lbs import lbs
from obman_gen.hand.schema import EXTRA_KEYS, JOINT_NAMES, OPTIONAL_KEYS, PARENTS, REQUIRED_KEYS

pytestmark = pytest.mark.slow

LONG = ("index", "middle", "ring", "pinky")


@pytest.fixture(scope="module")
def rebuilt() -> dict:
    return build_embedded_hand(seed=0)


@pytest.fixture(scope="module")
def shipped() -> dict:
    """The shipped right hand, in the generator's array conventions (dense regressor, int64)."""
    from obman_gen.assets import embedded_hand_file
    from obman_gen.hand.mano_pkl import parents_from_kintree, read_mano_pkl

    d = read_mano_pkl(embedded_hand_file("right"))
    d["J_regressor"] = d["J_regressor"].toarray()
    d["f"] = d["f"].astype(np.int64)
    d["kintree_table"] = np.stack([parents_from_kintree(d["kintree_table"]), np.arange(16)])
    return d


@pytest.fixture(scope="module", params=["shipped", "rebuilt"])
def hand(request) -> dict:
    return request.getfixturevalue(request.param)


def pose_hand(m: dict, pose45: np.ndarray, betas: np.ndarray | None = None):
    """Vertices (B,V,3) and joints (B,16,3) for finger poses (B,45)."""
    pose45 = np.atleast_2d(pose45)
    B = len(pose45)
    betas = np.zeros((B, 10)) if betas is None else np.atleast_2d(betas)
    pose = np.concatenate([np.zeros((B, 3)), pose45], axis=1)
    v, j, _ = lbs(m["v_template"], m["shapedirs"], m["posedirs"], m["J_regressor"], m["weights"],
                  m["kintree_table"][0], pose, betas)
    return v, j


def posture(m: dict, name: str) -> np.ndarray:
    return pose_from_dofs(m["obman_gen"]["postures"][name], m["joint_axes"])


# -- schema --------------------------------------------------------------------------------------
def test_schema_keys_and_shapes(hand):
    assert set(hand) == set(REQUIRED_KEYS) | set(OPTIONAL_KEYS) | set(EXTRA_KEYS)
    V = hand["v_template"].shape[0]
    for key, shape in REQUIRED_KEYS.items():
        arr = np.asarray(hand[key])
        want = tuple(V if s == "V" else s for s in shape)
        assert arr.ndim == len(want), key
        assert all(w is None or a == w for a, w in zip(arr.shape, want)), (key, arr.shape, want)
    for key in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "hands_components",
                "hands_mean", "hands_coeffs", "J", "vt", "joint_axes", "joint_limits"):
        assert hand[key].dtype == np.float64, key
    assert hand["f"].dtype == np.int64 and hand["kintree_table"].dtype == np.int64
    np.testing.assert_array_equal(hand["kintree_table"][0], PARENTS)
    np.testing.assert_array_equal(hand["kintree_table"][1], np.arange(16))
    assert hand["bs_style"] == "lbs" and hand["bs_type"] == "lrotmin"
    assert tuple(hand["joint_names"]) == JOINT_NAMES
    assert hand["J"].shape == (16, 3) and hand["joint_axes"].shape == (16, 3, 3)
    assert hand["joint_limits"].shape == (16, 3, 2)
    assert 1500 <= hand["hands_coeffs"].shape[0] <= 3000 and hand["hands_coeffs"].shape[1] == 45
    assert hand["ft"].shape == hand["f"].shape
    assert set(hand["tip_vertex_ids"]) == {"thumb", "index", "middle", "ring", "pinky"}
    meta = hand["obman_gen"]
    assert meta["generator"] == "obman_gen.hand.embedded" and meta["seed"] == 0 and meta["version"]


def test_resolution_like_mano(hand):
    """MANO's vertex count exactly (tools hard-code 778); closed, so F = 2V - 4."""
    V, F = len(hand["v_template"]), len(hand["f"])
    assert V == 778 and F == 2 * V - 4


def test_fingertips_at_mano_vertex_ids(hand):
    """manopth's tip ids are our fingertip keypoints; the ids of manopth's left hand, smplx and
    ObMan lie on the same fingertip (on its distal phalanx), all within 3 mm of each other."""
    from obman_gen.hand.embedded.mano_order import CONVENTIONS
    from obman_gen.hand.schema import MANO_TIP_IDS_MANOPTH

    v, dom = hand["v_template"], hand["weights"].argmax(1)
    assert hand["tip_vertex_ids"] == MANO_TIP_IDS_MANOPTH
    for a in CONVENTIONS:
        for b in CONVENTIONS:
            for finger in a:
                assert np.linalg.norm(v[a[finger]] - v[b[finger]]) <= 0.003, (finger, a[finger], b[finger])
                assert dom[a[finger]] == FINGER_JOINTS[finger][2], (finger, a[finger])


# -- mesh ----------------------------------------------------------------------------------------
def test_mesh_is_closed_manifold(hand):
    mesh = trimesh.Trimesh(hand["v_template"], hand["f"], process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0  # outward (counter-clockwise) winding
    assert len(mesh.split(only_watertight=False)) == 1
    assert mesh.euler_number == 2
    # Sanity of the volume: an adult hand + wrist stump is ~300-450 cm^3.
    assert 2.5e-4 < mesh.volume < 5e-4


def test_no_self_intersections_at_rest(hand):
    assert len(self_intersections(hand["v_template"], hand["f"])) == 0


def test_self_intersection_check_detects_overlap(hand):
    v = hand["v_template"].copy()
    tips = hand["tip_vertex_ids"]
    # Push the index tip through the middle finger.
    idx = np.flatnonzero(hand["weights"].argmax(1) == FINGER_JOINTS["index"][2])
    v[idx] += hand["v_template"][tips["middle"]] - hand["v_template"][tips["index"]] + [0.012, 0.0, 0.0]
    assert len(self_intersections(v, hand["f"])) > 0


def test_layout_and_proportions(hand):
    v, J = hand["v_template"], hand["J"]
    tips = {k: v[i] for k, i in hand["tip_vertex_ids"].items()}
    np.testing.assert_allclose(J[0], 0.0, atol=1e-12)
    length = np.linalg.norm(tips["middle"] - J[0])
    assert 0.18 <= length <= 0.19
    assert tips["middle"][0] < -0.17                                  # fingers along -x
    assert J[JOINT_NAMES.index("index1"), 2] > 0 > J[JOINT_NAMES.index("pinky1"), 2]  # index +z, pinky -z
    assert tips["thumb"][2] > 0.05                                    # thumb on the +z side
    assert 0.08 <= hand["obman_gen"]["palm_width_m"] <= 0.09
    # Finger lengths (MCP to tip): middle > ring ~ index > pinky.
    flen = {f: np.linalg.norm(tips[f] - J[FINGER_JOINTS[f][0]]) for f in LONG}
    assert flen["middle"] > flen["ring"] > flen["pinky"] and flen["middle"] > flen["index"] > flen["pinky"]
    assert abs(flen["index"] - flen["ring"]) < 0.006
    # Dorsum +y: the nail side of each distal phalanx is above its joint; the palm below.
    dom = hand["weights"].argmax(1)
    for f in LONG:
        j3 = FINGER_JOINTS[f][2]
        assert v[dom == j3, 1].max() - J[j3, 1] > v[dom == j3, 1].min() - J[j3, 1] + 0.01
    # The thumb points forward and outward, 30-60 degrees from the index finger (anatomical range).
    t_dir = tips["thumb"] - J[FINGER_JOINTS["thumb"][0]]
    i_dir = tips["index"] - J[FINGER_JOINTS["index"][0]]
    ang = np.degrees(np.arccos(t_dir @ i_dir / np.linalg.norm(t_dir) / np.linalg.norm(i_dir)))
    assert 30 <= ang <= 60


def test_fingers_are_separate_at_rest(hand):
    """A visible gap between neighbouring fingers along their middle phalanges."""
    v, dom = hand["v_template"], hand["weights"].argmax(1)
    order = ("index", "middle", "ring", "pinky")
    for a, b in zip(order[:-1], order[1:]):
        pa, pb = v[dom == FINGER_JOINTS[a][1]], v[dom == FINGER_JOINTS[b][1]]
        gap = np.min(np.linalg.norm(pa[:, None] - pb[None], axis=2))
        assert gap > 0.002, (a, b, gap)


def test_tip_vertex_ids(hand):
    v, dom = hand["v_template"], hand["weights"].argmax(1)
    skel = build_skeleton()
    for f, i in hand["tip_vertex_ids"].items():
        j3 = FINGER_JOINTS[f][2]
        assert dom[i] == j3
        along = (v[i] - skel.J[j3]) @ skel.direction[j3]
        assert along > 0.9 * skel.length[j3]


# -- rig -----------------------------------------------------------------------------------------
def test_skinning_weights(hand):
    W = hand["weights"]
    assert W.min() >= 0
    np.testing.assert_allclose(W.sum(1), 1.0, atol=1e-9)
    counts = np.bincount(W.argmax(1), minlength=16)
    assert counts.min() >= 12, counts
    # Mostly rigid parts: most vertices are (almost) fully bound to one joint.
    assert np.mean(W.max(1) > 0.9) > 0.6


def test_dominant_joint_is_the_bone_it_drives(hand):
    """Vertices dominated by joint j lie along the bone from joint j to its child / the tip."""
    v, dom = hand["v_template"], hand["weights"].argmax(1)
    skel = build_skeleton()
    for j in range(1, 16):
        rel = v[dom == j] - skel.J[j]
        t = rel @ skel.direction[j] / skel.length[j]
        assert t.min() > -0.45 and t.max() < 1.3, (JOINT_NAMES[j], t.min(), t.max())
        assert np.median(t) > 0.2


def test_joint_regressor(hand):
    R, v = hand["J_regressor"], hand["v_template"]
    assert R.min() >= 0
    np.testing.assert_allclose(R.sum(1), 1.0, atol=1e-9)
    np.testing.assert_allclose(R @ v, hand["J"], atol=1e-6)
    for j in range(16):
        support = v[R[j] > 1e-6]
        assert len(support) >= 6, (JOINT_NAMES[j], len(support))
        # A ring around the joint: near it, and surrounding it (joint inside the support's hull).
        assert np.linalg.norm(support - hand["J"][j], axis=1).max() < (0.04 if j == 0 else 0.03)
        assert np.all(support.min(0) < hand["J"][j] + 1e-9) or j == 0


def test_joints_stay_inside_under_shape_changes(hand):
    rng = np.random.default_rng(0)
    betas = np.concatenate([3 * np.eye(10), -3 * np.eye(10), rng.normal(size=(5, 10))])
    for b in betas:
        v = hand["v_template"] + hand["shapedirs"] @ b
        J = hand["J_regressor"] @ v
        mesh = trimesh.Trimesh(v, hand["f"], process=False)
        # The wrist sits on the stump's axis; every other joint must be inside the skin.
        assert mesh.contains(J[1:]).all(), b


def test_posedirs_are_zero(hand):
    assert not hand["posedirs"].any()


# -- shape space ---------------------------------------------------------------------------------
def test_shape_space_is_linear_and_centred(hand):
    v0, _ = pose_hand(hand, np.zeros(45))
    np.testing.assert_allclose(v0[0], hand["v_template"], atol=1e-12)
    b = np.random.default_rng(1).normal(size=10)
    v1, j1 = pose_hand(hand, np.zeros((1, 45)), b)
    v2, j2 = pose_hand(hand, np.zeros((1, 45)), 2 * b)
    np.testing.assert_allclose(v2 - v0, 2 * (v1 - v0), atol=1e-12)
    np.testing.assert_allclose(j2 - hand["J"], 2 * (j1 - hand["J"]), atol=1e-12)


def test_size_component_scales_hand_length(hand):
    tip = hand["tip_vertex_ids"]["middle"]

    def length(b0):
        v, j = pose_hand(hand, np.zeros(45), np.r_[b0, np.zeros(9)])
        return np.linalg.norm(v[0, tip] - j[0, 0])

    l0, lp, lm = length(0.0), length(1.0), length(-1.0)
    assert lp > l0 * 1.03 and lm < l0 * 0.97
    assert 0.9 * (lp - l0) < (l0 - lm) < 1.1 * (lp - l0)


def test_every_shape_component_moves_the_skin(hand):
    rms = np.sqrt(np.mean(np.sum(hand["shapedirs"] ** 2, axis=1), axis=0))
    assert np.all(rms > 5e-4), rms  # each sigma moves the skin by more than half a millimetre
    assert rms[0] == rms.max()      # size first


@pytest.mark.parametrize("k", range(10))
def test_extreme_shapes_are_valid(hand, k):
    for s in (-3.0, 3.0):
        b = np.zeros(10)
        b[k] = s
        v = hand["v_template"] + hand["shapedirs"] @ b
        mesh = trimesh.Trimesh(v, hand["f"], process=False)
        assert mesh.volume > 0
        assert len(self_intersections(v, hand["f"])) == 0, (k, s)


def test_random_shapes_are_plausible(hand):
    rng = np.random.default_rng(2)
    tip = hand["tip_vertex_ids"]["middle"]
    for b in rng.normal(size=(8, 10)):
        v = hand["v_template"] + hand["shapedirs"] @ b
        J = hand["J_regressor"] @ v
        assert len(self_intersections(v, hand["f"])) == 0
        assert 0.14 < np.linalg.norm(v[tip] - J[0]) < 0.23


# -- pose space ----------------------------------------------------------------------------------
def test_pca_basis(hand):
    C = hand["hands_components"]
    np.testing.assert_allclose(C @ C.T, np.eye(45), atol=1e-10)
    var = hand["hands_coeffs"].var(0)
    assert np.all(np.diff(var) <= 1e-12)
    assert var[:10].sum() / var.sum() > 0.8  # a low-dimensional posture space, as MANO's


def test_pca_coefficients_round_trip(hand):
    C, mean, coeffs = hand["hands_components"], hand["hands_mean"], hand["hands_coeffs"]
    poses = mean + coeffs @ C
    np.testing.assert_allclose((poses - mean) @ C.T, coeffs, atol=1e-10)
    np.testing.assert_allclose(coeffs.mean(0), 0.0, atol=1e-10)


def test_sampled_postures_respect_limits_and_collisions(hand):
    poses = hand["hands_mean"] + hand["hands_coeffs"] @ hand["hands_components"]
    dofs = dofs_from_pose(poses, hand["joint_axes"])
    lim = hand["joint_limits"][1:]
    assert np.all(dofs >= lim[..., 0] - 1e-6) and np.all(dofs <= lim[..., 1] + 1e-6)
    skel = build_skeleton()
    collision = CollisionModel(skel, HandSDF(skel).palm_sdf)
    assert collision.valid(dofs).all()


def test_limits_contain_mean_posture(hand):
    d = dofs_from_pose(hand["hands_mean"], hand["joint_axes"])
    lim = hand["joint_limits"][1:]
    assert np.all(d >= lim[..., 0] - 0.05) and np.all(d <= lim[..., 1] + 0.05)
    # The mean posture is a relaxed, slightly flexed hand.
    assert 0.1 < d[[j - 1 for f in LONG for j in FINGER_JOINTS[f]], 0].mean() < 1.2


def test_joint_limits_are_anatomical(hand):
    lim = hand["joint_limits"]
    np.testing.assert_allclose(lim[0], [[-np.pi, np.pi]] * 3)
    for f in LONG:
        j1, j2, j3 = FINGER_JOINTS[f]
        assert lim[j1, 0, 0] < 0 < 1.4 < lim[j1, 0, 1]        # MCP: some hyperextension, ~90 deg flexion
        assert lim[j1, 1, 0] < -0.2 and lim[j1, 1, 1] > 0.2   # MCP abduction
        assert lim[j2, 0, 1] > 1.6 and lim[j3, 0, 1] > 1.1    # PIP, DIP flexion
        for j in (j2, j3):
            assert np.all(np.abs(lim[j, 1:]) <= 0.05)          # hinges
    assert np.all(lim[..., 0] < lim[..., 1])


def test_joint_axes_frames(hand):
    A = hand["joint_axes"]
    np.testing.assert_allclose(A @ np.swapaxes(A, 1, 2), np.broadcast_to(np.eye(3), A.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(A), 1.0, atol=1e-12)
    skel = build_skeleton()
    for j in range(1, 16):  # twist axis = bone direction
        np.testing.assert_allclose(A[j, 2], skel.direction[j], atol=1e-12)


def test_pose_from_dofs_conventions(hand):
    A = hand["joint_axes"]
    tip = hand["tip_vertex_ids"]
    for f in LONG:
        j1 = FINGER_JOINTS[f][0]
        rest = hand["v_template"][tip[f]]
        for dof, check in ((0, lambda p: p[1] < rest[1] - 0.03),   # flexion curls toward the palm (-y)
                           (1, lambda p: p[2] > rest[2] + 0.01)):  # abduction swings toward the thumb (+z)
            d = np.zeros((1, 15, 3))
            d[0, j1 - 1, dof] = 0.6
            v, _ = pose_hand(hand, pose_from_dofs(d, A))
            assert check(v[0, tip[f]]), (f, dof)
    # Composition order R = R_flex @ R_abd @ R_twist about the rest axes.
    from scipy.spatial.transform import Rotation
    ang = np.array([0.7, -0.2, 0.3])
    d = np.zeros((15, 3))
    d[0] = ang
    f_, a_, t_ = A[1]
    R = (Rotation.from_rotvec(ang[0] * f_) * Rotation.from_rotvec(ang[1] * a_) * Rotation.from_rotvec(ang[2] * t_))
    np.testing.assert_allclose(pose_from_dofs(d, A)[:3], R.as_rotvec(), atol=1e-12)
    # Round trip within limits.
    rng = np.random.default_rng(3)
    lim = hand["joint_limits"][1:]
    dofs = rng.uniform(lim[..., 0], lim[..., 1], size=(20, 15, 3))
    np.testing.assert_allclose(dofs_from_pose(pose_from_dofs(dofs, A), A), dofs, atol=1e-9)


#: MANO part of each finger's distal phalanx.
DISTAL = {"index": 3, "middle": 6, "pinky": 9, "ring": 12, "thumb": 15}


def distal_gap(m: dict, v: np.ndarray, a: str, b: str) -> float:
    """Closest distance (m) between the skin of fingers a's and b's distal phalanges in posed vertices v (V,3).

    The pads' contact, not the fingertip vertices': which vertex is "the tip" moves by an edge
    length (5-7 mm) between builds of the surface, the contact does not."""
    part = m["weights"].argmax(1)
    A, B = v[part == DISTAL[a]], v[part == DISTAL[b]]
    return float(np.linalg.norm(A[:, None] - B[None], axis=2).min())


def test_pinch_brings_thumb_to_index(hand):
    d = hand["obman_gen"]["postures"]["pinch"]
    lim = hand["joint_limits"][1:]
    assert np.all(d >= lim[..., 0] - 1e-9) and np.all(d <= lim[..., 1] + 1e-9)
    v, _ = pose_hand(hand, posture(hand, "pinch"))
    assert distal_gap(hand, v[0], "thumb", "index") < 0.005  # the pads touch (1.8-3.7 mm measured)
    tips = hand["tip_vertex_ids"]
    assert np.linalg.norm(v[0, tips["thumb"]] - v[0, tips["index"]]) < 0.025
    v0 = hand["v_template"]
    assert distal_gap(hand, v0, "thumb", "index") > 0.04  # and they start far apart
    assert np.linalg.norm(v0[tips["thumb"]] - v0[tips["index"]]) > 0.06


def test_thumb_reaches_middle_finger(hand):
    v, _ = pose_hand(hand, posture(hand, "pinch_middle"))
    assert distal_gap(hand, v[0], "thumb", "middle") < 0.005
    v, _ = pose_hand(hand, posture(hand, "tripod"))  # thumb pad between index and middle pads
    assert distal_gap(hand, v[0], "thumb", "index") < 0.005
    assert distal_gap(hand, v[0], "thumb", "middle") < 0.02
    flat, _ = pose_hand(hand, posture(hand, "flat"))
    assert distal_gap(hand, flat[0], "thumb", "middle") > 0.04


def test_fist_closes_fingers_onto_palm(hand):
    tips = [hand["tip_vertex_ids"][f] for f in LONG]
    palm = hand["v_template"][(hand["weights"].argmax(1) == 0) & (hand["v_template"][:, 1] < -0.005)].mean(0)
    flat, _ = pose_hand(hand, posture(hand, "flat"))
    fist, _ = pose_hand(hand, posture(hand, "fist"))
    d_flat = np.linalg.norm(flat[0, tips] - palm, axis=1)
    d_fist = np.linalg.norm(fist[0, tips] - palm, axis=1)
    assert np.all(d_fist < 0.5 * d_flat) and np.all(d_fist < 0.06)


def test_posture_sampling_depends_on_seed_only_through_the_rng():
    skel = build_skeleton()
    field = HandSDF(skel)
    collision = CollisionModel(skel, field.palm_sdf)
    postures = canonical_postures(skel, collision)
    a, _ = sample_postures(skel, postures, collision, 64, seed=5)
    b, _ = sample_postures(skel, postures, collision, 64, seed=5)
    c, _ = sample_postures(skel, postures, collision, 64, seed=6)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


# -- UVs -----------------------------------------------------------------------------------------
def test_uv_charts(hand):
    vt, ft, f = hand["vt"], hand["ft"], hand["f"]
    assert vt.min() >= 0 and vt.max() <= 1
    assert ft.min() >= 0 and ft.max() < len(vt)
    tri = vt[ft]
    area = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(area > 0)  # counter-clockwise in UV, as in 3D: no flipped texels
    assert uv_overlap_fraction(vt, ft) < 0.01
    # Seams duplicate UVs, never vertices; each vertex has one or two UVs.
    assert len(vt) > len(hand["v_template"])
    pairs = np.unique(np.stack([f.ravel(), ft.ravel()], 1), axis=0)
    assert np.bincount(pairs[:, 0]).max() <= 3
    # Two charts: dorsum in u < 0.5, palm in u > 0.5; nails (dorsal) in the dorsal chart.
    u = tri[:, :, 0].mean(1)
    dorsal = u < 0.5
    assert np.all((tri[:, :, 0] < 0.5) == dorsal[:, None])
    lay = hand["obman_gen"]["uv_layout"]
    assert all(0 < uv[0] < 0.5 for uv in lay["nails"].values())
    n3 = trimesh.Trimesh(hand["v_template"], f, process=False).face_normals
    assert n3[dorsal, 1].mean() > 0.3 and n3[~dorsal, 1].mean() < -0.3
    # Texel density: area ratios per face close to each other (no strongly squashed regions).
    t3 = hand["v_template"][f]
    a3 = 0.5 * np.linalg.norm(np.cross(t3[:, 1] - t3[:, 0], t3[:, 2] - t3[:, 0]), axis=1)
    ratio = area / a3 / np.median(area / a3)
    assert np.mean((ratio > 0.5) & (ratio < 2.0)) > 0.95


# -- determinism ---------------------------------------------------------------------------------
def test_build_is_deterministic(rebuilt):
    """On one machine the generator repeats itself (across CPUs it need not: hence shipped files)."""
    hand, again = rebuilt, build_embedded_hand(seed=0)
    for key, val in hand.items():
        if isinstance(val, np.ndarray):
            np.testing.assert_array_equal(val, again[key], err_msg=key)
    assert hand["tip_vertex_ids"] == again["tip_vertex_ids"]
    for k, d in hand["obman_gen"]["postures"].items():
        np.testing.assert_array_equal(d, again["obman_gen"]["postures"][k])
