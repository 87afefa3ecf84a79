"""The added annotations' pure functions (contacts, keypoint visibility, boxes) and the multi-view
scene move, on synthetic inputs whose answers are known; no rendering here (see
tests/test_annotations_render.py for real renders)."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from obman_gen.dataset.boxes import mask_box, sample_boxes
from obman_gen.dataset.contacts import CONTACT_THRESHOLD_M, contact_maps
from obman_gen.geometry.distance import point_triangle_distance, signed_distance, unsigned_distance, winding_number
from obman_gen.dataset.keypoint_visibility import (
    OCCLUDED_BODY,
    OCCLUDED_OBJECT,
    OUT_OF_FRAME,
    SELF_OCCLUDED,
    SKIN_TOLERANCE_M,
    VISIBLE,
    keypoint_visibility,
    own_skin_depth,
)


def _bumpy_sphere(seed: int = 0) -> trimesh.Trimesh:
    m = trimesh.creation.icosphere(2, radius=0.05)
    rng = np.random.default_rng(seed)
    v = m.vertices * (1 + 0.15 * rng.random((len(m.vertices), 1)))  # star-shaped: still closed, not convex
    return trimesh.Trimesh(v, m.faces, process=False)


def test_unsigned_distance_is_the_brute_force_minimum_over_triangles():
    m = _bumpy_sphere()
    rng = np.random.default_rng(1)
    p = rng.normal(size=(60, 3)) * 0.06
    tri = m.vertices[m.faces]
    P, T = np.repeat(p, len(tri), 0), np.tile(tri, (len(p), 1, 1))
    brute = point_triangle_distance(P, T[:, 0], T[:, 1], T[:, 2]).reshape(len(p), -1).min(1)
    np.testing.assert_allclose(unsigned_distance(p, m.vertices, m.faces), brute, atol=1e-12)
    # and trimesh's exact closest point agrees
    np.testing.assert_allclose(brute, trimesh.proximity.closest_point(m, p)[1], atol=1e-9)


def test_unsigned_distance_exact_with_mixed_triangle_sizes():
    """One large triangle over a fine sphere (the pruning goes by triangle radius class): points
    whose nearest vertex is the sphere's but whose closest surface is the large triangle, a cap's
    fan of long thin triangles, points near and far: still the brute-force minimum."""
    fine = trimesh.creation.icosphere(3, radius=0.03)
    fine.apply_translation([0.06, 0.06, -0.035])
    big = trimesh.Trimesh([[-0.15, -0.1, 0.0], [0.15, -0.1, 0.0], [0.0, 0.2, 0.0]], [[0, 1, 2]], process=False)
    cap = trimesh.creation.cylinder(radius=0.05, height=0.002, sections=24)  # 24 long triangles per face
    cap.apply_translation([0.0, 0.0, 0.08])
    m = trimesh.util.concatenate([fine, big, cap])
    rng = np.random.default_rng(2)
    above = np.array([0.06, 0.06, 0.01]) + rng.uniform(-0.01, 0.01, size=(30, 3)) * [1, 1, 0.3]
    p = np.concatenate([above, rng.normal(size=(60, 3)) * 0.05, rng.normal(size=(20, 3)) * 0.3, m.vertices[:10]])
    tri = m.vertices[m.faces]
    P, T = np.repeat(p, len(tri), 0), np.tile(tri, (len(p), 1, 1))
    brute = point_triangle_distance(P, T[:, 0], T[:, 1], T[:, 2]).reshape(len(p), -1).min(1)
    np.testing.assert_allclose(unsigned_distance(p, m.vertices, m.faces), brute, atol=1e-12)


def test_point_triangle_distance_regions():
    a, b, c = np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]])
    cases = {(0.2, 0.2, 0.5): 0.5, (-1, -1, 0): np.sqrt(2), (2, 0, 0): 1.0, (0.5, -1, 0): 1.0,
             (1, 1, 0): np.sqrt(0.5) / 1, (-1, 0.5, 0): 1.0}
    for q, d in cases.items():
        assert point_triangle_distance(np.array([q], float), a, b, c)[0] == pytest.approx(d)


def test_signed_distance_is_negative_inside_and_exact_at_known_offsets():
    box = trimesh.creation.box((0.1, 0.06, 0.2))
    p = np.array([[0, 0, 0], [0.05 + 0.003, 0, 0], [0.05 - 0.004, 0, 0], [0, 0, 0.1 + 0.02], [0.06, 0.04, 0]])
    d = signed_distance(p, box.vertices, box.faces)
    np.testing.assert_allclose(d, [-0.03, 0.003, -0.004, 0.02, np.hypot(0.01, 0.01)], atol=1e-12)
    rng = np.random.default_rng(2)
    m = _bumpy_sphere(3)
    q = rng.normal(size=(300, 3)) * 0.05
    w = winding_number(q, m.vertices, m.faces)
    assert np.allclose(w, np.round(w), atol=1e-9)  # closed mesh: integer winding numbers
    assert np.array_equal(signed_distance(q, m.vertices, m.faces) < 0, m.contains(q))


def test_contact_maps_threshold_and_orientation():
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    hand = trimesh.creation.icosphere(1, radius=0.02)
    hand_v = hand.vertices + [0.05 + 0.02 + 0.001, 0, 0]  # a ball 1 mm off the box's +x face
    pts = np.array([[0.05, 0, 0], [-0.05, 0, 0]])
    out = contact_maps(hand_v, hand.faces, box.vertices, box.faces, pts)
    assert out["hand_obj_dist"].dtype == np.float32 and out["hand_obj_dist"].shape == (len(hand_v),)
    assert out["hand_obj_dist"].min() == pytest.approx(0.001, abs=1e-6)
    assert np.array_equal(out["hand_contact"], out["hand_obj_dist"] < CONTACT_THRESHOLD_M)
    assert 0 < out["hand_contact"].sum() < len(hand_v)
    # the box face point is ~1 mm from the ball, the far one ~10 cm
    assert out["obj_points_hand_dist"][0] == pytest.approx(0.001, abs=1e-3)
    assert out["obj_points_hand_dist"][1] > 0.1


@pytest.mark.parametrize("gap_m, contact", [(0.0015, True), (0.0025, False)])
def test_contact_threshold_is_two_millimetres(gap_m, contact):
    """A hand vertex 1.5 mm from the object is in contact, one 2.5 mm away is not (the documented 2 mm)."""
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    hand = trimesh.creation.icosphere(1, radius=0.02)
    hand_v = hand.vertices + [0.05 + 0.02 + gap_m, 0, 0]  # the ball's nearest vertex gap_m off the +x face
    out = contact_maps(hand_v, hand.faces, box.vertices, box.faces, np.array([[0.05, 0, 0]]))
    nearest = int(np.argmin(out["hand_obj_dist"]))
    assert out["hand_obj_dist"][nearest] == pytest.approx(gap_m, abs=1e-6)
    assert bool(out["hand_contact"].any()) is contact  # the nearest vertex decides


def _box_at(centre, size) -> tuple[np.ndarray, np.ndarray]:
    b = trimesh.creation.box(size)
    return b.vertices + np.asarray(centre), np.asarray(b.faces)


def test_own_skin_is_the_surface_crossed_nearest_the_keypoint():
    z = 0.6
    finger_v, finger_f = _box_at([0, 0, -z], (0.016, 0.016, 0.016))  # the keypoint's own finger
    other_v, other_f = _box_at([0, 0, -z + 0.05], (0.016, 0.016, 0.016))  # another finger in front of it
    v, f = np.concatenate([finger_v, other_v]), np.concatenate([finger_f, other_f + len(finger_v)])
    # inside its finger; on the finger's front face (a fingertip facing the camera); on its back face
    kp = np.array([[0, 0, -z], [0.001, 0.002, -z + 0.008], [0.001, 0.002, -z - 0.008]])
    np.testing.assert_allclose(own_skin_depth(kp, v, f), [z - 0.008, z - 0.008, z - 0.008], atol=1e-9)
    # with nothing in front, a keypoint on the front face is its own skin
    assert own_skin_depth(np.array([[0, 0, -z + 0.058]]), v, f)[0] == pytest.approx(z - 0.058)


def test_keypoint_visibility_cases():
    h = w = 8
    depth = np.zeros((h, w), np.float32)
    labels = np.zeros((h, w), np.uint8)
    z = 0.6
    hand_v, hand_f = _box_at([0, 0, -z], (0.016, 0.016, 0.016))  # every keypoint inside one finger
    skin = z - 0.008
    # columns: 0 background, 1 own skin, 2 another finger far in front, 3 object in front,
    # 4 forearm far in front, 5 object behind, 6 left-hand label (body) far in front
    depth[0, :7] = [0, skin, z - 0.05, z - 0.004, z - 0.05, z + 0.05, z - 0.05]
    labels[0, :7] = [0, 24, 22, 100, 5, 100, 23]
    uv = np.array([[c + 0.5, 0.5] for c in range(7)] + [[-0.5, 0.5], [8.2, 0.5], [2.5, 9.0]])
    xyz = np.tile([0.0, 0.0, -z], (len(uv), 1))
    got = keypoint_visibility(uv, xyz, depth, labels, "right", hand_v, hand_f)
    assert got.tolist() == [VISIBLE, VISIBLE, SELF_OCCLUDED, OCCLUDED_OBJECT, OCCLUDED_BODY, VISIBLE,
                            OCCLUDED_BODY, OUT_OF_FRAME, OUT_OF_FRAME, OUT_OF_FRAME]
    # the tolerance in front of the own skin (5 mm, written out: the documented value) separates it
    # from self-occlusion; a left hand's labels are 21/23
    assert SKIN_TOLERANCE_M == 0.005
    for off, want in ((-6e-3, SELF_OCCLUDED), (-4e-3, VISIBLE)):
        depth[0, 1] = skin + off
        assert keypoint_visibility(uv[1:2], xyz[1:2], depth, labels, "right", hand_v, hand_f)[0] == want
    assert keypoint_visibility(uv[6:7], xyz[6:7], depth, labels, "left", hand_v, hand_f)[0] == SELF_OCCLUDED
    # behind the camera counts as out of frame
    assert keypoint_visibility(uv[:1], -xyz[:1], depth, labels, "right", hand_v, hand_f)[0] == OUT_OF_FRAME


def test_boxes_are_tight_in_the_edge_convention():
    m = np.zeros((10, 12), bool)
    m[2:5, 3:9] = True
    assert mask_box(m).tolist() == [3, 2, 9, 5]
    assert np.isnan(mask_box(np.zeros((4, 4), bool))).all()
    ho, o = np.zeros((10, 12), np.uint8), np.zeros((10, 12), np.uint8)
    ho[1:3, 1:4], ho[5:7, 6:8], o[4:9, 5:11] = 24, 100, 100
    ho[0, 0] = 21  # the body's left hand is not the grasping right hand
    b = sample_boxes(ho, o, "right")
    assert b["hand_box"].tolist() == [1, 1, 4, 3] and b["obj_box"].tolist() == [6, 5, 8, 7]
    assert b["obj_box_amodal"].tolist() == [5, 4, 11, 9]


def test_rotated_sh_lighting_stays_put_in_the_world():
    from scipy.spatial.transform import Rotation

    from render.lighting import sh_basis
    from render.views import rotate_sh

    rng = np.random.default_rng(4)
    c = rng.normal(size=(9, 3))
    R = Rotation.random(random_state=rng).as_matrix()
    d = rng.normal(size=(50, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    # radiance from world direction d before the move = from R d after it
    np.testing.assert_allclose(sh_basis(d @ R.T) @ rotate_sh(c, R), sh_basis(d) @ c, atol=1e-10)


def test_moved_scene_keeps_world_geometry_and_reproducible_hand_pose(hand_model):
    from scipy.spatial.transform import Rotation

    from obman_gen.scene import LightingSpec, MeshSpec, SceneDescription
    from render.sampling import SampledScene
    from render.views import camera_move, move_scene

    rng = np.random.default_rng(5)
    pose = np.r_[Rotation.random(random_state=rng).as_rotvec(), 0.2 * rng.normal(size=45)]
    trans = np.array([0.01, -0.02, -0.6])
    out = hand_model.forward(pose=pose[None], trans=trans[None])
    verts, kp = out.verts[0], out.keypoints[0]
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rotation.random(random_state=rng).as_matrix(), kp[9] + [0.03, 0, 0]
    obj_cam = box.vertices @ T[:3, :3].T + T[:3, 3]
    scene = SceneDescription(meshes=[MeshSpec("hand", "hand", verts, hand_model.faces, []),
                                     MeshSpec("object", "object", obj_cam, box.faces, [])],
                             lighting=LightingSpec(sh_coeffs=rng.normal(size=(9, 3))))
    ann = {"hand_pose_cam": pose, "hand_trans_cam": trans, "z": 0.6, "hand_global_rot": pose[:3], "body_meta": {}}
    s0 = SampledScene(scene=scene, hand_verts=verts, hand_keypoints=kp, obj_transform=T, annotations=ann)
    M = camera_move(rng, kp[9], (0.5, 0.8))
    s1 = move_scene(s0, M, hand_model.rest_joints[0])
    a = s1.annotations
    moved = hand_model.forward(pose=a["hand_pose_cam"][None], trans=a["hand_trans_cam"][None])
    np.testing.assert_allclose(moved.verts[0], s1.hand_verts, atol=1e-9)  # the pose still gives the verts
    np.testing.assert_allclose(s1.hand_keypoints[9, :2], 0, atol=1e-12)  # the root on the optical axis
    assert 0.5 <= a["z"] == -s1.hand_keypoints[9, 2] <= 0.8
    for s in (s0, s1):  # world (object frame) coordinates are the same in both views
        Wi = np.linalg.inv(s.obj_transform)
        np.testing.assert_allclose(s.hand_verts @ Wi[:3, :3].T + Wi[:3, 3],
                                   s0.hand_verts @ np.linalg.inv(T)[:3, :3].T + np.linalg.inv(T)[:3, 3], atol=1e-12)
        np.testing.assert_allclose(s.scene.meshes[1].vertices @ Wi[:3, :3].T + Wi[:3, 3], box.vertices, atol=1e-12)


def test_views_per_scene_must_divide_the_shard_and_single_view_plans_are_unchanged():
    from obman_gen.config import load_config
    from obman_gen.errors import UserError
    from obman_gen.dataset.plan import make_plan, plan_from_config, plan_hash

    with pytest.raises((UserError, ValueError), match="views_per_scene"):
        load_config(None, ["render.views_per_scene=3", "render.shard_size=20"])
    cfg = load_config(None, ["render.n_train=8", "render.shard_size=4"])
    assert plan_hash(plan_from_config(cfg)) == plan_hash(make_plan({"train": 8, "val": 20, "test": 20}, 4, 0))
    assert "views_per_scene" not in plan_from_config(cfg)
    cfg4 = load_config(None, ["render.n_train=8", "render.shard_size=4", "render.views_per_scene=4"])
    assert plan_from_config(cfg4)["views_per_scene"] == 4


def test_sign_is_right_just_off_the_surface_of_vertices_edges_and_faces():
    """Points 0.1 mm in and out along the surface normal, at face centres, edge midpoints and
    vertices (where the pseudonormal decides), agree with their side and the winding number."""
    m = _bumpy_sphere(7)
    e = m.edges_unique
    sites = np.concatenate([m.triangles_center, m.vertices[e].mean(1), m.vertices])
    normals = np.concatenate([m.face_normals, m.vertex_normals[e].mean(1), m.vertex_normals])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    for off in (1e-4, -1e-4):
        p = sites + off * normals
        d = signed_distance(p, m.vertices, m.faces)
        assert np.all(np.sign(d) == np.sign(off))
        assert np.all((winding_number(p[::25], m.vertices, m.faces) > 0.5) == (off < 0))
