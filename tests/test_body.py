"""The embedded body: mesh, rig, labels, UVs, hand mounting, fitting to a wrist frame, camera test."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from obman_gen.body import (BODY_PART_LABELS, JOINT_NAMES, RANGES, arm_clear, attach_hand, build_embedded_body,
                            covers_camera, fit_body_to_wrist, hand_wrist_frame, right_wrist_frame, sample_body_pose)
from obman_gen.body.model import wrist_profile_of
from obman_gen.body.poses import set_arm
from obman_gen.body.regions import Outfit
from obman_gen.body.shape import BodyShapeParams
from obman_gen.body.skinning import WRIST_RIGID
from obman_gen.body.wrist import _section_segments, polar_radii

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def body():
    """The shipped body (what every render uses), not a fresh build: the generator is deterministic
    but not stable to the hand's last bits (built from the loaded hand, whose rest joints differ from
    those of the freshly generated hand by < 3e-17 m, its vertices move by up to 24 mm and its faces
    change; from the generated hand it reproduces the shipped file exactly)."""
    from obman_gen.body.body_file import embedded_body

    return embedded_body()


def _random_frames(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for i in range(n):
        yield Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix(), rng.normal(0, 0.2, 3) + [0, 0, -0.6]


# -- build ---------------------------------------------------------------------------------------
def test_deterministic(hand_model):
    """The generator (`obman-gen hand --rebuild`) gives the same body twice from the same hand."""
    a = build_embedded_body(seed=0, hand=hand_model)
    b = build_embedded_body(seed=0, hand=hand_model)
    for key in ("v_template", "faces", "weights", "face_labels", "vt", "ft", "face_region", "face_mask",
                "face_garment", "rest_joints"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_mesh_closed_genus0(body):
    mesh = trimesh.Trimesh(body.v_template, body.faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.euler_number == 2 and len(mesh.split(only_watertight=False)) == 1
    assert 0.05 < mesh.volume < 0.09  # m^3: a ~65-75 kg adult
    assert 10_000 <= len(body.faces) <= 30_000
    assert body.faces.dtype == np.int64 and body.v_template.dtype == np.float64


def test_shapes_and_skeleton(body):
    V, F, J = len(body.v_template), len(body.faces), len(JOINT_NAMES)
    assert body.joint_names == JOINT_NAMES and J == 23
    for name in ("pelvis", "spine1", "spine2", "spine3", "neck", "head", "left_collar", "right_collar",
                 "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
                 "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle"):
        assert name in body.joint_names
    assert body.parents[0] == -1 and np.all(body.parents[1:] < np.arange(1, J))
    assert body.rest_joints.shape == (J, 3) and body.weights.shape == (V, J)
    assert body.face_labels.shape == (F,) and body.ft.shape == (F, 3)
    assert body.face_region.shape == (F,) and body.face_mask.shape == (F,)
    assert body.vt.ndim == 2 and body.vt.shape[1] == 2


def test_weights_partition_of_unity(body):
    assert np.all(body.weights >= 0)
    np.testing.assert_allclose(body.weights.sum(axis=1), 1.0, atol=1e-12)
    # Every joint moves some skin.
    assert np.all(body.weights.max(axis=0) > 0.5)


def test_labels(body):
    labels = set(np.unique(body.face_labels).tolist())
    assert labels <= set(range(1, 25))
    assert labels == set(range(1, 25)) - {BODY_PART_LABELS["rightHand"], BODY_PART_LABELS["rightHandIndex1"]}
    assert BODY_PART_LABELS["leftHand"] == 21 and BODY_PART_LABELS["leftHandIndex1"] == 23
    assert BODY_PART_LABELS["rightHand"] == 22 and BODY_PART_LABELS["rightHandIndex1"] == 24
    assert sorted(BODY_PART_LABELS.values()) == list(range(1, 25))
    # Parts sit where they belong (rest pose): head on top, left hand at +x, feet at the bottom.
    c = body.v_template[body.faces].mean(axis=1)
    top = c[body.face_labels == BODY_PART_LABELS["head"]][:, 1].mean()
    assert top > c[:, 1].max() - 0.2
    assert c[body.face_labels == BODY_PART_LABELS["leftHandIndex1"]][:, 0].min() > 0.7 * body.scale
    assert c[body.face_labels == BODY_PART_LABELS["rightForeArm"]][:, 0].max() < -0.4 * body.scale
    assert c[body.face_labels == BODY_PART_LABELS["leftFoot"]][:, 1].max() < -0.7 * body.scale


def test_regions_and_uvs(body):
    assert set(np.unique(body.face_region)) == {"skin", "clothing"}
    assert set(np.unique(body.face_garment)) == {"skin", "shirt", "trousers", "shoes"}
    np.testing.assert_array_equal(body.face_region == "skin", body.face_garment == "skin")
    assert body.face_mask.sum() > 50
    assert np.all(body.face_region[body.face_mask] == "skin")
    assert np.all(body.face_labels[body.face_mask] == BODY_PART_LABELS["head"])
    assert np.all((body.vt >= 0) & (body.vt <= 1))
    # Each face's UVs lie in its chart's tile; tiles are disjoint; the face chart holds the face.
    from obman_gen.body.uv import face_chart_names

    charts = face_chart_names(body.face_labels, body.face_mask)
    uv = body.vt[body.ft]
    for name, (u0, v0, u1, v1) in body.uv_layout.items():
        sel = charts == name
        assert sel.any(), name
        assert np.all((uv[sel, :, 0] >= u0 - 1e-9) & (uv[sel, :, 0] <= u1 + 1e-9)), name
        assert np.all((uv[sel, :, 1] >= v0 - 1e-9) & (uv[sel, :, 1] <= v1 + 1e-9)), name
    assert body.face_uv == body.uv_layout["face"]
    rects = list(body.uv_layout.values())
    for i, a in enumerate(rects):
        for b in rects[i + 1:]:
            assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1]


def test_proportions(body, hand_model):
    hand_len = body.extras["hand_length_m"]
    assert 0.17 < hand_len < 0.20
    assert 1.68 <= body.stature <= 1.78
    assert 0.100 <= hand_len / body.stature <= 0.116
    J = body.rest_joints
    arm = np.linalg.norm(J[JOINT_NAMES.index("right_wrist")] - J[JOINT_NAMES.index("right_shoulder")])
    assert 2.5 <= arm / hand_len <= 3.0
    forearm = np.linalg.norm(J[JOINT_NAMES.index("right_wrist")] - J[JOINT_NAMES.index("right_elbow")])
    assert 1.2 <= forearm / hand_len <= 1.5
    ground = body.v_template[:, 1].min()
    hip = J[JOINT_NAMES.index("right_hip")][1] - ground
    assert 0.48 <= hip / body.stature <= 0.56
    head = body.v_template[:, 1].max() - J[JOINT_NAMES.index("head")][1]
    assert 0.09 <= head / body.stature <= 0.12
    span = np.ptp(body.v_template[:, 0]) + hand_len  # the right hand is mounted, not in the mesh
    assert 0.95 <= span / body.stature <= 1.08


# -- rig -----------------------------------------------------------------------------------------
def test_pose_zero_is_template(body):
    verts, joints, G = body.pose(np.zeros((2, body.n_joints, 3)))
    np.testing.assert_allclose(verts[1], body.v_template, atol=1e-12)
    np.testing.assert_allclose(joints[0], body.rest_joints, atol=1e-12)
    np.testing.assert_allclose(G[0, :, :3, :3], np.broadcast_to(np.eye(3), (body.n_joints, 3, 3)), atol=1e-12)


def test_root_transform_is_rigid(body):
    rng = np.random.default_rng(3)
    pose = sample_body_pose(rng)
    rr, rt = Rotation.random(random_state=4).as_rotvec(), np.array([0.3, -0.2, 1.0])
    v0, j0, _ = body.pose(pose)
    v1, j1, _ = body.pose(pose[None], rr[None], rt[None])
    R = Rotation.from_rotvec(rr).as_matrix()
    np.testing.assert_allclose(v1[0], v0[0] @ R.T + rt, atol=1e-12)
    np.testing.assert_allclose(j1[0], j0[0] @ R.T + rt, atol=1e-12)


def test_sample_body_pose_ranges(body):
    rng = np.random.default_rng(0)
    poses = np.stack([sample_body_pose(rng) for _ in range(200)])
    assert poses.shape == (200, body.n_joints, 3)
    assert np.all(poses[:, 0] == 0)
    ang = np.degrees(np.linalg.norm(poses, axis=-1))
    assert ang[:, JOINT_NAMES.index("right_elbow")].max() <= RANGES["elbow_flexion"][1] + 40  # + half pronation
    assert ang[:, JOINT_NAMES.index("spine2")].max() < 25
    np.testing.assert_array_equal(sample_body_pose(np.random.default_rng(5)), sample_body_pose(np.random.default_rng(5)))
    clear = np.mean([arm_clear(body, body.joint_transforms(p)[0]) for p in poses])
    assert clear > 0.6


def test_seam_is_rigid_with_the_hand(body):
    """The forearm skin near the seam follows the right wrist frame exactly in any pose."""
    W = body.rest_joints[JOINT_NAMES.index("right_wrist")]
    local = body.v_template - W
    x_seam = wrist_profile_of(body).x_seam
    near = (local[:, 0] < x_seam + 0.003) & (np.linalg.norm(local[:, 1:], axis=1) < 0.05) & (local[:, 0] > -0.02)
    assert near.sum() > 30
    assert x_seam + 0.003 < WRIST_RIGID * body.scale
    np.testing.assert_allclose(body.weights[near, JOINT_NAMES.index("right_wrist")], 1.0, atol=1e-12)
    rng = np.random.default_rng(1)
    for _ in range(3):
        verts, _, G = body.pose(sample_body_pose(rng))
        R, t = right_wrist_frame(G[0])
        np.testing.assert_allclose(verts[0, near], local[near] @ R.T + t, atol=1e-12)


def test_seam_matches_the_hand_section(body, hand_model):
    """At rest the forearm's section at the seam plane is the hand's, just inside it (< ~1 mm);
    2 mm toward the elbow the forearm is outside the hand (it hides the hand's rounded cut),
    2 mm toward the palm inside it (the hand hides the forearm's cap): the silhouettes cross
    at the seam, so there is no gap."""
    W = body.rest_joints[JOINT_NAMES.index("right_wrist")]
    prof = wrist_profile_of(body)
    hand = trimesh.Trimesh(hand_model.v_template - hand_model.rest_joints[0], hand_model.faces, process=False)
    arm = trimesh.Trimesh(body.v_template - W, body.faces, process=False)

    def gap(dx):
        sh, sa = _section_segments(hand, prof.x_seam + dx), _section_segments(arm, prof.x_seam + dx)
        sa = sa[np.linalg.norm(sa.mean(axis=1) - prof.centre, axis=1) < 0.05]  # the forearm's only
        return polar_radii(sa, prof.centre, 72) - polar_radii(sh, prof.centre, 72)

    d = gap(0.0)
    assert -0.0015 < d.min() and d.max() < 0.0001
    assert gap(0.002).min() > 0.0
    assert gap(-0.002).max() < 0.0


# -- hand mounting and fitting ------------------------------------------------------------------
def test_fit_body_to_wrist_exact(body):
    rng = np.random.default_rng(7)
    for i, (Rw, tw) in enumerate(_random_frames(6)):
        up = [0.0, 1.0, 0.0] if i % 2 else None
        pose, rr, rt = fit_body_to_wrist(body, Rw, tw, rng, up_hint=up)
        assert pose.shape == (body.n_joints, 3) and rr.shape == (3,) and rt.shape == (3,)
        verts, joints, G = body.pose(pose, rr, rt)
        R, t = right_wrist_frame(G[0])
        np.testing.assert_allclose(R, Rw, atol=1e-10)
        np.testing.assert_allclose(t, tw, atol=1e-10)
        np.testing.assert_allclose(joints[0, JOINT_NAMES.index("right_wrist")], tw, atol=1e-10)
        # The forearm leaves the hand along the hand frame's +x (within the wrist's limits).
        elbow = Rw.T @ (joints[0, JOINT_NAMES.index("right_elbow")] - tw)
        angle = np.degrees(np.arccos(elbow[0] / np.linalg.norm(elbow)))
        assert angle < 55.0
        assert arm_clear(body, G[0])


def test_fit_with_base_pose_and_camera(body):
    rng = np.random.default_rng(2)
    base = np.zeros((body.n_joints, 3))
    set_arm(base, "right", dict(collar_elevation=0, collar_protraction=0, shoulder_elevation=30, shoulder_plane=40,
                                shoulder_axial=0, elbow_flexion=90, pronation=0, wrist_flexion=0, wrist_deviation=0))
    Rw, tw = next(_random_frames(1, seed=9))
    pose, rr, rt = fit_body_to_wrist(body, Rw, tw, rng, base_pose=base)
    np.testing.assert_array_equal(pose, base)
    R, t = body.right_wrist_frame(body.joint_transforms(pose, rr, rt)[0])
    np.testing.assert_allclose(R, Rw, atol=1e-10)
    np.testing.assert_allclose(t, tw, atol=1e-10)
    # With the hand 45 cm in front of the camera, draws that reach the camera are rejected.
    for Rw, tw in _random_frames(4, seed=11):
        tw = np.array([0.0, 0.0, -0.45])
        pose, rr, rt = fit_body_to_wrist(body, Rw, tw, rng, avoid_camera=True)
        assert not covers_camera(body.pose(pose, rr, rt)[0][0])


def test_attach_hand(body, hand_model):
    rng = np.random.default_rng(4)
    pose, rr, rt = fit_body_to_wrist(body, *next(_random_frames(1, seed=5)), rng)
    verts, _, G = body.pose(pose, rr, rt)
    R, t = right_wrist_frame(G[0])
    fingers = hand_model.hands_mean + 0.3 * rng.normal(size=45) @ hand_model.hands_components
    hand_pose = np.concatenate([[0.4, -1.0, 0.2], fingers])  # its global rotation is replaced
    out = attach_hand(hand_model, hand_pose, R, t)
    local = hand_model.forward(pose=np.concatenate([np.zeros(3), fingers])[None])
    expect = (local.verts[0] - local.joints[0, 0]) @ R.T + t
    np.testing.assert_allclose(out.verts[0], expect, atol=1e-10)
    Rh, th = hand_wrist_frame(out)
    np.testing.assert_allclose(Rh, R, atol=1e-10)
    np.testing.assert_allclose(th, t, atol=1e-10)
    # The hand's stump lands where the body's rest geometry put it (to 0.5 mm: the embedded
    # hand's thumb chain weights reach a little into the stump's thenar side).
    stump = np.flatnonzero(hand_model.v_template[:, 0] > 0.01)
    np.testing.assert_allclose(out.verts[0, stump], (hand_model.v_template[stump] - hand_model.rest_joints[0]) @ R.T + t,
                               atol=5e-4)


# -- camera --------------------------------------------------------------------------------------
def test_covers_camera():
    far = np.array([[0.0, 0.0, -1.0], [0.2, 0.1, -0.8], [0.0, -0.3, -2.0]])
    assert covers_camera(far) is False
    assert covers_camera(far, near=0.9) is True
    assert covers_camera(np.vstack([far, [0.0, 0.5, -0.05]])) is True   # inside the near distance
    assert covers_camera(np.vstack([far, [3.0, 0.0, 0.5]])) is True     # behind the camera
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0)).vertices       # encloses the camera
    assert covers_camera(box) is True
    batch = np.stack([far, far + [0, 0, 0.95]])
    np.testing.assert_array_equal(covers_camera(batch), [False, True])


def test_shape_and_outfit_sampling():
    rng = np.random.default_rng(0)
    p, o = BodyShapeParams.sample(rng, 1.0), Outfit.sample(rng)
    assert 0.9 <= p.girth <= 1.15 and 0.94 <= p.shoulders <= 1.06
    assert o.sleeve > 0 and o.trousers > 0


# -- garment edges in the colour atlas --------------------------------------------------------------
def _sleeve_edge_rows(body, raster, alpha_img, chart, size):
    """Per texel column of an upper-arm chart: the (sub-texel) row where shirt coverage crosses 0.5,
    scanning from the elbow end (skin) towards the shoulder (sleeve)."""
    u0, v0, u1, v1 = body.uv_layout[chart]
    c0, c1, r0, r1 = int(np.ceil(u0 * size)), int(u1 * size), int(np.ceil((1 - v1) * size)), int((1 - v0) * size)
    m, al = raster.mask[r0:r1, c0:c1], alpha_img[r0:r1, c0:c1]
    rows = []
    full = np.flatnonzero(m.sum(axis=0) >= 0.8 * m.shape[0])  # not the seam's partial columns
    for j in full[2:-2]:  # nor the two beside them, whose texels see the faces across the UV cut
        k = np.flatnonzero(m[:, j] & (al[:, j] > 0.5))
        assert len(k), "no sleeve in a full column"
        i = k[0]
        prev = al[i - 1, j] if i > 0 and m[i - 1, j] else 0.0
        rows.append(i - (al[i, j] - 0.5) / max(al[i, j] - prev, 1e-6))
    return np.array(rows)


def test_garment_edges_cross_faces(body):
    """The atlas paints garments from smooth per-vertex fields: a sleeve ends on a clean line
    through the triangles, not along their edges (per-face garments give a saw-tooth)."""
    from obman_gen.body.regions import GARMENTS, vertex_garments
    from obman_gen.textures.body_atlas import BodyAtlas

    fields = body.extras["garment_fields"]
    assert fields.shape == (len(body.v_template), len(GARMENTS))
    # the per-face garments (materials' BSDF) are the majority of the corners' topmost garments
    g = vertex_garments(fields)[body.faces]
    names = np.array(["skin", *GARMENTS])
    top = np.array([np.bincount(row, minlength=4).argmax() for row in g])
    np.testing.assert_array_equal(names[top], body.face_garment)

    size = 512
    atlas = BodyAtlas(body.vt, body.ft, body.faces, fields, size=size)
    r = atlas.raster
    shirt = atlas.alpha[0][r.rows, r.cols]
    lo, hi = np.full(len(body.faces), 2.0), np.full(len(body.faces), -1.0)
    np.minimum.at(lo, r.face, shirt)
    np.maximum.at(hi, r.face, shirt)
    assert ((lo < 0.01) & (hi > 0.99)).sum() >= 30  # faces partly shirt, partly skin

    per_face = np.zeros(r.shape, np.float32)
    per_face[r.rows, r.cols] = body.face_garment[r.face] == "shirt"
    for chart in ("left_upper_arm", "right_upper_arm"):
        smooth = _sleeve_edge_rows(body, r, atlas.alpha[0], chart, size)
        jagged = _sleeve_edge_rows(body, r, per_face, chart, size)
        assert len(smooth) > 50
        assert np.abs(np.diff(smooth)).max() < 1.0, chart  # a straight ring around the arm
        assert np.ptp(smooth) < 2.0, chart
        assert np.abs(np.diff(jagged)).max() > 3.0, chart  # what the test tells apart

    # painting: skin (linear in, sRGB out) where nothing covers, the fabric where the shirt does
    fab = np.zeros((64, 64, 3), np.uint8)
    fab[..., 2] = 255
    img = atlas.paint((0.5, 0.25, 0.1), [fab, None, None])
    assert img.shape == (size, size, 3) and img.dtype == np.uint8
    px = img[r.rows, r.cols].astype(int)
    skin_srgb = np.round(255 * np.array([0.7354, 0.5371, 0.3497])).astype(int)
    np.testing.assert_allclose(px[shirt == 0], np.broadcast_to(skin_srgb, px[shirt == 0].shape), atol=2)
    np.testing.assert_array_equal(px[shirt == 1], np.broadcast_to([0, 0, 255], px[shirt == 1].shape))
