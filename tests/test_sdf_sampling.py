"""gSDF/AlignSDF's per-sample SDF samples (obman_gen.geometry.sdf_sampling), the seal of an open
wrist (meshing.seal_boundary), the one-query signed distance (distance.signed_closest) and the hand's
face labels (obman_gen.hand.face_labels), checked against independent answers: trimesh's signed
distance, brute force over every triangle, closed-form volumes and variances, and the hand's own
fingertips."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from obman_gen.geometry.distance import (
    TriangleSearch,
    closest_points,
    point_triangle_distance,
    signed_closest,
    signed_distance,
)
from obman_gen.geometry.meshing import seal_boundary
from obman_gen.geometry.sdf_sampling import (
    BUFFER,
    SDF_KEYS,
    SECOND_VARIANCE,
    VARIANCE,
    TriangleBVH,
    normalise,
    sample_pair,
    sdf_normalisation,
    sdf_sample_points,
    sdf_samples,
    surface_points,
)
from obman_gen.hand import load_hand_model
from obman_gen.hand.face_labels import PALM_CONTACT, face_labels, joint_finger_part, seal_faces
from obman_gen.hand.postures import posture_pose

N = 20000


@pytest.fixture(scope="module")
def hand_model():
    return load_hand_model("right")


@pytest.fixture(scope="module")
def scene(hand_model):
    """A posed embedded hand (metres) and a cylinder (long thin side triangles, as revolved objects
    have) pressed a little into its palm, with the hand's face labels."""
    hv = hand_model.forward(pose=posture_pose(hand_model, "power")).verts[0]
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.12, sections=48)
    palm = hv[hand_model.part_labels == 0].mean(axis=0)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    ov = cyl.vertices + palm - [0.0, 0.03, 0.0]
    assert signed_distance(hv, ov, cyl.faces).min() < 0  # they touch
    return hv, hand_model.faces, face_labels(hand_model), ov, np.asarray(cyl.faces)


@pytest.fixture(scope="module")
def pair(scene):
    hv, hf, labels, ov, of = scene
    return sample_pair(hv, hf, labels, ov, of, np.random.default_rng(26), n_points=N)


def _brute(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(P,F) exact distance of every point to every triangle."""
    tri = verts[faces]
    P = np.repeat(points, len(faces), axis=0)
    T = np.tile(tri, (len(points), 1, 1))
    return point_triangle_distance(P, T[:, 0], T[:, 1], T[:, 2]).reshape(len(points), -1)


def _open_cylinder(n: int = 24, rings: int = 4, r: float = 0.02, h: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """A tube open at both ends, wound outward: (n*rings,3) vertices, faces."""
    a = 2 * np.pi * np.arange(n) / n
    v = np.array([[r * np.cos(t), r * np.sin(t), z] for z in np.linspace(0, h, rings) for t in a])
    f = []
    for k in range(rings - 1):
        for i in range(n):
            p, q = k * n + i, k * n + (i + 1) % n
            f += [[p, q, q + n], [p, q + n, p + n]]
    return v, np.array(f)


# ----------------------------------------------------------------------------- signed_closest


def test_signed_closest_is_signed_distance_with_its_closest_face(scene):
    hv, hf, _, ov, of = scene
    p = np.random.default_rng(0).normal(size=(3000, 3)) * 0.04 + hv.mean(axis=0)
    sd, c = signed_closest(p, hv, hf)
    np.testing.assert_array_equal(sd, signed_distance(p, hv, hf))
    ref = closest_points(p, hv, hf)
    np.testing.assert_array_equal(c.distance, ref.distance)
    np.testing.assert_array_equal(np.abs(sd), c.distance)
    # the face it names is at that distance
    tri = hv[hf[c.face]]
    np.testing.assert_allclose(point_triangle_distance(p, tri[:, 0], tri[:, 1], tri[:, 2]), c.distance, atol=1e-15)
    # a search built once gives the same answer
    sd2, c2 = signed_closest(p, hv, hf, search=TriangleSearch(hv, hf))
    np.testing.assert_array_equal(sd2, sd)


# ----------------------------------------------------------------------------- the BVH search


@pytest.mark.parametrize("which", ["hand", "cylinder", "degenerate", "one triangle"])
def test_bvh_gives_triangle_search_distances_and_a_face_at_that_distance(scene, which):
    hv, hf, _, ov, of = scene
    rng = np.random.default_rng(1)
    if which == "hand":
        v, f = hv, hf
    elif which == "cylinder":
        v, f = ov, of
    elif which == "degenerate":  # a collinear triangle, a point triangle and a repeated vertex
        box = trimesh.creation.box(extents=[0.05, 0.03, 0.02])
        v = np.r_[box.vertices, [[0, 0, 0], [0.01, 0.01, 0.01], [0.02, 0.02, 0.02], [0.05, 0, 0]]]
        f = np.r_[box.faces, [[8, 9, 10], [11, 11, 11], [0, 0, 1]]]
    else:
        v, f = np.array([[0, 0, 0], [0.03, 0, 0], [0, 0.02, 0.01]]), np.array([[0, 1, 2]])
    centre = v.mean(axis=0)
    p = np.concatenate([v[rng.integers(0, len(v), 4000)] + rng.normal(size=(4000, 3)) * 0.004,  # near
                        centre + rng.normal(size=(4000, 3)) * 0.1,  # far
                        centre + rng.uniform(-0.3, 0.3, size=(500, 3))])
    got, ref = TriangleBVH(v, f).closest(p), TriangleSearch(v, f).closest(p)
    np.testing.assert_allclose(got.distance, ref.distance, rtol=1e-12, atol=1e-15)
    tri = v[f[got.face]]
    np.testing.assert_allclose(point_triangle_distance(p, tri[:, 0], tri[:, 1], tri[:, 2]), got.distance, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(p - got.point, axis=1), got.distance, atol=1e-15)
    # and the sign through it is the one signed distance's
    np.testing.assert_array_equal(np.sign(signed_closest(p, v, f, search=TriangleBVH(v, f))[0]),
                                  np.sign(signed_distance(p, v, f)))


def test_bvh_against_brute_force_on_points_spread_through_the_cube(scene):
    hv, hf, _, _, _ = scene
    p = np.random.default_rng(2).uniform(-0.25, 0.25, size=(300, 3)) + hv.mean(axis=0)
    np.testing.assert_allclose(TriangleBVH(hv, hf).closest(p).distance, _brute(p, hv, hf).min(axis=1),
                               rtol=1e-12, atol=1e-15)


# ----------------------------------------------------------------------------- seal_boundary


def test_seal_closes_an_open_tube_outward_with_no_new_vertex():
    v, f = _open_cylinder()
    open_mesh = trimesh.Trimesh(v, f, process=False)
    assert not open_mesh.is_watertight
    sealed = seal_boundary(v, f)
    assert len(sealed) == len(f) + 2 * (24 - 2)  # two 24-vertex loops, 22 fan triangles each
    np.testing.assert_array_equal(sealed[:len(f)], f)  # the mesh's own faces first, untouched
    m = trimesh.Trimesh(v, sealed, process=False)
    assert m.is_watertight and m.is_winding_consistent and m.euler_number == 2
    assert len(m.vertices) == len(v) and len(sealed) == 2 * len(v) - 4
    # outward: the volume is the inscribed prism's, positive
    prism = 0.5 * 24 * 0.02 ** 2 * np.sin(2 * np.pi / 24) * 0.05
    assert m.volume == pytest.approx(prism, rel=1e-9)
    # and the signed distance now says inside on the axis, outside beyond the caps
    sd = signed_distance(np.array([[0, 0, 0.025], [0, 0, -0.01], [0, 0, 0.06]]), v, sealed)
    assert sd[0] < 0 < sd[1] and sd[2] > 0


def test_seal_follows_the_mesh_winding_and_closes_a_cup():
    v, f = _open_cylinder()
    bottom = seal_boundary(v, f)[len(f):len(f) + 22]  # the first loop: the z=0 ring (smallest ids)
    cup = np.concatenate([f, bottom])
    sealed = seal_boundary(v, cup)
    assert len(sealed) == len(cup) + 22
    assert trimesh.Trimesh(v, sealed, process=False).volume > 0
    inverted = seal_boundary(v, f[:, ::-1])  # an inward mesh is sealed inward
    m = trimesh.Trimesh(v, inverted, process=False)
    assert m.is_watertight and m.is_winding_consistent and m.volume < 0


def test_seal_leaves_a_closed_mesh_and_the_embedded_hand_unchanged(hand_model):
    box = trimesh.creation.box()
    np.testing.assert_array_equal(seal_boundary(box.vertices, box.faces), box.faces)
    v, f = hand_model.v_template, hand_model.faces
    assert len(f) == 1552 == 2 * len(v) - 4
    np.testing.assert_array_equal(seal_boundary(v, f), f)


def test_seal_restores_an_opened_hand_wrist(hand_model):
    """The MANO case: the hand with its wrist cap cut away has one boundary ring; sealing it gives a
    closed genus-0 mesh on the same vertices (the cap's two inner ones are gone with it), F = 2V - 4,
    and the same volume (the cap is flat)."""
    v, f = hand_model.v_template, hand_model.faces
    cap = seal_faces(hand_model, f)
    opened = f[~cap]
    used = len(np.unique(opened))
    sealed = seal_boundary(v, opened)
    m = trimesh.Trimesh(v, sealed, process=False)
    assert m.is_watertight and m.is_winding_consistent and m.euler_number == 2
    assert len(np.unique(sealed)) == used and len(sealed) == 2 * used - 4
    assert m.volume == pytest.approx(trimesh.Trimesh(v, f, process=False).volume, rel=1e-3)


def test_seal_refuses_a_pinched_boundary():
    # two triangles sharing only a vertex: that vertex starts two boundary edges
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
    with pytest.raises(ValueError, match="pinched"):
        seal_boundary(v, np.array([[0, 1, 2], [0, 3, 4]]))


# ----------------------------------------------------------------------------- normalisation


def test_normalisation_puts_the_pair_in_the_unit_sphere_with_a_3_percent_margin(scene, pair):
    hv, _, _, ov, _ = scene
    offset, scale = sdf_normalisation(hv, ov)
    assert offset.dtype == np.float32 and offset.shape == (3,) and isinstance(scale, float)
    both = np.concatenate([hv, ov])
    np.testing.assert_allclose(-offset, (both.min(axis=0) + both.max(axis=0)) / 2, atol=1e-7)
    r = np.linalg.norm(normalise(both, offset, scale), axis=1)
    assert r.max() == pytest.approx(1 / BUFFER, rel=1e-6)  # float32's rounding of offset and scale
    norm = pair[2]
    assert set(norm) == {"offset", "scale"}
    assert norm["offset"].dtype == np.float32 and norm["offset"].shape == (3,)
    assert norm["scale"].dtype == np.float32 and norm["scale"].shape == (1,)
    np.testing.assert_array_equal(norm["offset"], offset)
    assert float(norm["scale"][0]) == scale


# ----------------------------------------------------------------------------- sampling


def test_sample_positions_follow_deepsdf_proportions_and_variances():
    """On the plane z = 0 (two triangles of areas 1 : 3), a surface sample's z is its perturbation:
    its variance is the shell's. 18800 near-surface rows of 20000, 1200 uniform in [-1,1]^3."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [2, 0, 0], [3, 0, 0], [2, 6, 0]], float)
    f = np.array([[0, 1, 2], [3, 4, 5]])  # areas 1 and 3
    p, src = sdf_sample_points(v, f, N, np.random.default_rng(5))
    assert p.shape == (N, 3) and src.shape == (N,) and src.dtype == np.int64
    near, uni = p[:18800], p[18800:]
    assert (src[:18800] >= 0).all() and (src[18800:] == -1).all()
    np.testing.assert_array_equal(src[0:18800:2], src[1:18800:2])  # pairs share a surface point
    assert np.mean(src[:18800] == 1) == pytest.approx(0.75, abs=0.015)  # area-weighted
    # variance estimates of 9400 normals have a relative sd of sqrt(2/9400) = 1.5 %
    assert np.mean(near[0::2, 2] ** 2) == pytest.approx(VARIANCE, rel=0.05)
    assert np.mean(near[1::2, 2] ** 2) == pytest.approx(SECOND_VARIANCE, rel=0.05)
    assert abs(near[:, 2].mean()) < 4 * np.sqrt(VARIANCE / 18800)
    assert (np.abs(uni) <= 1).all() and uni.shape == (1200, 3)
    assert np.mean(uni ** 2) == pytest.approx(1 / 3, rel=0.05)
    # the points themselves are on the triangles, uniformly: their mean is each triangle's centroid
    s, face = surface_points(v, f, 20000, np.random.default_rng(6))
    assert np.abs(s[:, 2]).max() == 0
    t = v[f[face]]
    np.testing.assert_allclose(point_triangle_distance(s, t[:, 0], t[:, 1], t[:, 2]), 0, atol=1e-12)
    for k in range(2):
        np.testing.assert_allclose(s[face == k].mean(axis=0), v[f[k]].mean(axis=0), atol=0.03 * (k + 1))


def test_the_two_shells_spread_as_their_variances_in_a_real_file(pair):
    """|sdf| of the hand's near-surface samples: a Gaussian shell of variance σ² about a smooth surface
    gives E[sdf²] ≈ σ² where the surface is locally flat. Mixed shells: between the two."""
    hand = pair[0]
    sdf = np.concatenate([hand["pos"][:, 3], hand["neg"][:, 3]])
    assert len(sdf) == N
    ms = np.mean(np.sort(sdf ** 2)[: int(0.9 * N)])  # trims the far uniform rows and the fingers' far sides
    assert SECOND_VARIANCE / 2 < ms < VARIANCE


# ----------------------------------------------------------------------------- the files


def test_files_hold_the_spec_keys_shapes_and_dtypes(pair):
    for npz in pair[:2]:
        assert tuple(npz) == SDF_KEYS
        P, Q = len(npz["pos"]), len(npz["neg"])
        assert P > 0 and Q > 0 and P + Q == N
        for k, shape, dtype in (("pos", (P, 4), np.float32), ("neg", (Q, 4), np.float32),
                                ("pos_other", (P, 1), np.float32), ("neg_other", (Q, 1), np.float32),
                                ("lab_pos", (P, 4), np.int32), ("lab_neg", (Q, 4), np.int32),
                                ("lab_pos_other", (P, 4), np.int32), ("lab_neg_other", (Q, 4), np.int32)):
            assert npz[k].shape == shape and npz[k].dtype == dtype, k
            assert npz[k].flags.c_contiguous
            if dtype == np.float32:
                assert np.isfinite(npz[k]).all()
        assert (npz["pos"][:, 3] > 0).all() and (npz["neg"][:, 3] <= 0).all()


def test_signs_and_magnitudes_match_trimesh_within_a_tenth_of_a_millimetre(scene, pair):
    """Mapped back to metres (p = p_norm / scale - offset, sdf = sdf_norm / scale), the own and the
    cross sdf of samples within 1 cm of that surface equal trimesh's signed distance (positive
    inside there, so negated) to 0.1 mm."""
    hv, hf, _, ov, of = scene
    hand, obj, norm = pair
    scale, offset = float(norm["scale"][0]), norm["offset"].astype(np.float64)
    meshes = {"hand": trimesh.Trimesh(hv, hf, process=False), "obj": trimesh.Trimesh(ov, of, process=False)}
    rng = np.random.default_rng(7)
    for npz, own, other in ((hand, "hand", "obj"), (obj, "obj", "hand")):
        xyz = np.concatenate([npz["pos"][:, :3], npz["neg"][:, :3]]).astype(np.float64) / scale - offset
        for name, sdf in ((own, np.concatenate([npz["pos"][:, 3], npz["neg"][:, 3]])),
                          (other, np.concatenate([npz["pos_other"][:, 0], npz["neg_other"][:, 0]]))):
            sdf_m = sdf.astype(np.float64) / scale
            near = np.flatnonzero(np.abs(sdf_m) < 0.01)
            assert len(near) > 300, (own, name)
            pick = rng.choice(near, 300, replace=False)
            ref = -trimesh.proximity.signed_distance(meshes[name], xyz[pick])
            np.testing.assert_allclose(sdf_m[pick], ref, atol=1e-4, err_msg=f"{own} samples to the {name}")
            clear = np.abs(ref) > 1e-4
            assert (np.sign(sdf_m[pick][clear]) == np.sign(ref[clear])).all()
    # the hand and the object overlap at the grasp: some samples are inside both
    assert ((hand["neg_other"][:, 0] < 0).any() and (obj["neg_other"][:, 0] < 0).any())


def test_labels_name_the_nearest_hand_face(scene, pair, hand_model):
    hv, hf, labels, ov, of = scene
    hand, obj, norm = pair
    offset, scale = norm["offset"], float(norm["scale"][0])
    hn = normalise(hv, offset, scale)
    for npz in (hand, obj):
        assert npz is hand or not (npz["lab_pos"].any() or npz["lab_neg"].any())  # the object's own: zeros
    assert not (hand["lab_pos_other"].any() or hand["lab_neg_other"].any())  # the hand file's cross: zeros
    # Object samples: the labels of a hand face at the smallest distance (any of tied faces).
    xyz = np.concatenate([obj["pos"][:, :3], obj["neg"][:, :3]]).astype(np.float64)
    lab = np.concatenate([obj["lab_pos_other"], obj["lab_neg_other"]])
    pick = np.random.default_rng(8).choice(N, 200, replace=False)
    d = _brute(xyz[pick], hn, hf)
    for row, k in zip(d, pick):
        tied = np.flatnonzero(row <= row.min() * (1 + 1e-9) + 1e-12)
        assert any((labels[t] == lab[k]).all() for t in tied)
    assert len(np.unique(lab[:, 0])) == 6  # every finger and the palm is some sample's nearest
    # Hand samples: every finger, the palm and the wrist seal are some sample's nearest part.
    lab_h = np.concatenate([hand["lab_pos"], hand["lab_neg"]])
    assert set(np.unique(lab_h[:, 0])) == set(range(6))
    assert (lab_h[:, 3] <= 1).all() and lab_h[:, 3].any()  # some samples come from the wrist seal


#: The spec's finger labels (AlignSDF face2label.py), by the model's finger names.
SPEC_FINGERS = {"thumb": 1, "index": 2, "middle": 3, "ring": 4, "pinky": 5}


def test_points_just_outside_each_fingertip_get_that_finger(scene, hand_model):
    hv, hf, labels, ov, of = scene
    fn = trimesh.Trimesh(hv, hf, process=False).vertex_normals
    tips = np.array([hand_model.tip_vertex_ids[f] for f in SPEC_FINGERS])
    pts = hv[tips] + 0.002 * fn[tips]  # 2 mm outside each tip, thumb..pinky
    out = sdf_samples(np.concatenate([pts, hv[tips] - 0.002 * fn[tips]]), hv, hf, ov, of, labels)
    np.testing.assert_array_equal(out["lab_pos"][:, 0], list(SPEC_FINGERS.values()))
    np.testing.assert_array_equal(out["lab_pos"][:, 1], [1, 4, 7, 10, 13])  # distal: j = 0
    np.testing.assert_array_equal(out["lab_neg"][:, 0], list(SPEC_FINGERS.values()))  # and just inside
    np.testing.assert_allclose(out["pos"][:, 3], 0.002, atol=5e-4)  # metres here: no normalisation


def test_a_hand_sample_takes_the_label_of_its_nearest_face_not_its_source(scene, hand_model):
    """A point 2 mm off the index tip names the index, whichever face it was drawn from (the original
    labelled near-surface samples by their source face, another finger for a few percent of them)."""
    hv, hf, labels, ov, of = scene
    tip = hand_model.tip_vertex_ids["index"]
    n = trimesh.Trimesh(hv, hf, process=False).vertex_normals[tip]
    out = sdf_samples(np.array([hv[tip] + 0.002 * n, hv[tip] - 0.002 * n]), hv, hf, ov, of, labels)
    assert len(out["pos"]) == 1 and len(out["neg"]) == 1
    assert out["lab_pos"][0, 0] == out["lab_neg"][0, 0] == 2


def test_tied_nearest_faces_give_the_lowest_numbered_one():
    """Outside a box's edge or corner every face on it is equally near: the label is that of the
    lowest-numbered of them, whatever order the search met them in."""
    from obman_gen.geometry.distance import TriangleBVH, TriangleSearch, canonical_faces

    box = trimesh.creation.box(extents=[2.0, 2.0, 2.0])
    v, f = np.asarray(box.vertices), np.asarray(box.faces)
    pts = np.array([[1.5, 1.5, 0.2], [1.5, 1.5, 1.5], [-1.4, 0.1, -1.3], [3.0, 0.0, 0.0]])
    want = []
    for p in pts:
        d = _brute(p[None], v, f)[0]
        want.append(int(np.flatnonzero(d <= d.min() * (1 + 1e-9) + 1e-12).min()))
    for search in (TriangleSearch(v, f), TriangleBVH(v, f)):
        np.testing.assert_array_equal(canonical_faces(search.closest(pts), f), want)
    perm = np.random.default_rng(0).permutation(len(f))  # another face order: the same rule, renumbered
    got = canonical_faces(TriangleBVH(v, f[perm]).closest(pts), f[perm])
    for g, p in zip(got, pts):
        d = _brute(p[None], v, f[perm])[0]
        assert g == int(np.flatnonzero(d <= d.min() * (1 + 1e-9) + 1e-12).min())


def test_the_real_files_rows_keep_their_order_and_their_nearest_labels(scene, pair):
    """Re-drawing the hand's positions from the same seed (sample_pair draws the hand first) gives
    the file's rows: pos = the rows with float32 sdf > 0 in order, neg the others, each labelled
    by its nearest hand face (the lowest-numbered of tied ones)."""
    hv, hf, labels, ov, of = scene
    hand, _, norm = pair
    hn = normalise(hv, norm["offset"], float(norm["scale"][0]))
    p, src = sdf_sample_points(hn, hf, N, np.random.default_rng(26))
    sd, c = signed_closest(p, hn, hf)
    pos = sd.astype(np.float32) > 0
    np.testing.assert_array_equal(hand["pos"][:, :3], p[pos].astype(np.float32))
    np.testing.assert_array_equal(hand["neg"][:, :3], p[~pos].astype(np.float32))
    np.testing.assert_allclose(hand["pos"][:, 3], sd[pos], rtol=1e-6, atol=1e-9)
    # labels: the nearest face's by the canonical tie rule, the same from another search
    from obman_gen.geometry.distance import canonical_faces

    expected = labels[canonical_faces(c, hf)]
    np.testing.assert_array_equal(hand["lab_pos"], expected[pos])
    np.testing.assert_array_equal(hand["lab_neg"], expected[~pos])
    assert (c.region != 0).any()  # some rows' nearest feature is an edge or a vertex: ties were resolved


def test_a_zero_sdf_goes_to_neg_even_after_float32_rounding():
    """A sample on a vertex (sdf exactly 0) and one 1.7e-50 outside (0 in float32) are in neg."""
    box = trimesh.creation.box(extents=[2.0, 2.0, 2.0])
    v = box.vertices + 1.0  # corners at 0 and 2
    pts = np.array([[2.0, 2.0, 2.0], [-1e-50, -1e-50, -1e-50], [1.0, 1.0, 1.0], [3.0, 1.0, 1.0]])
    out = sdf_samples(pts, v, box.faces, v + 5, box.faces)
    assert len(out["neg"]) == 3 and len(out["pos"]) == 1
    np.testing.assert_array_equal(out["neg"][:, 3], [0, 0, -1])
    assert out["pos"][0, 3] == 1


def test_same_seed_same_arrays_other_seed_other_arrays(scene, pair):
    hv, hf, labels, ov, of = scene
    again = sample_pair(hv, hf, labels, ov, of, np.random.default_rng(26), n_points=N)
    for a, b in zip(pair[:2], again[:2]):
        for k in SDF_KEYS:
            np.testing.assert_array_equal(a[k], b[k])
    np.testing.assert_array_equal(pair[2]["offset"], again[2]["offset"])
    other = sample_pair(hv, hf, labels, ov, of, np.random.default_rng(27), n_points=N)
    assert not np.array_equal(other[0]["pos"], pair[0]["pos"])


def test_a_file_with_no_inside_sample_is_refused(scene):
    hv, hf, labels, ov, of = scene
    far = hv.mean(axis=0) + np.array([[1.0, 0, 0], [0, 1.0, 0]])
    with pytest.raises(ValueError, match=r"lies inside \(sdf <= 0\)"):
        sdf_samples(far, hv, hf, ov, of, labels)


def test_sample_pair_checks_its_meshes(scene):
    hv, hf, labels, ov, of = scene
    with pytest.raises(ValueError, match="faces index outside"):
        sample_pair(hv, hf + 10_000, labels, ov, of, np.random.default_rng(0), n_points=100)
    with pytest.raises(ValueError, match="face labels must be"):
        sample_pair(hv, hf, labels[:10], ov, of, np.random.default_rng(0), n_points=100)


# ----------------------------------------------------------------------------- face labels


def test_face_labels_columns(hand_model):
    lab = face_labels(hand_model)
    assert lab.shape == (1552, 4) and lab.dtype == np.int32
    finger, part, contact, seal = lab.T
    assert set(np.unique(finger)) == set(range(6)) and set(np.unique(part)) == set(range(16))
    assert set(np.unique(contact)) == set(range(7)) and set(np.unique(seal)) == {0, 1}
    # part is finger's: 3 (finger - 1) + j + 1, palm 0
    assert ((part == 0) == (finger == 0)).all()
    assert ((part[finger > 0] - 1) // 3 + 1 == finger[finger > 0]).all()
    # pads are their finger's distal part, the palm contact is on the palm
    for c in range(1, 6):
        assert ((finger[contact == c] == c) & (part[contact == c] == 3 * (c - 1) + 1)).all()
    assert (finger[contact == PALM_CONTACT] == 0).all()
    # the seal faces: the stump's flat cap, palm, no contact
    assert (finger[seal == 1] == 0).all() and (contact[seal == 1] == 0).all()
    v = hand_model.v_template
    cap = v[hand_model.faces[seal == 1]].reshape(-1, 3)
    assert np.ptp(cap[:, 0]) < 0.004  # the cut plane is x = const on the embedded hand
    # a face whose three vertices share a part has that part
    pv = hand_model.part_labels[hand_model.faces]
    same = (pv[:, 0] == pv[:, 1]) & (pv[:, 1] == pv[:, 2]) & (seal == 0)
    np.testing.assert_array_equal(part[same], joint_finger_part(hand_model)[pv[same, 0], 1])
    # the left hand is the mirror: the same labels face for face
    np.testing.assert_array_equal(face_labels(load_hand_model("left")), lab)


def test_face_labels_name_the_distal_parts_by_their_distance_from_the_wrist(hand_model):
    """j = 0 is distal: per finger, part 3(f-1)+1 lies farther from the wrist than +2, than +3."""
    lab = face_labels(hand_model)
    c = hand_model.v_template[hand_model.faces].mean(axis=1)
    wrist = hand_model.rest_joints[0]
    for f in SPEC_FINGERS.values():
        d = [np.linalg.norm(c[lab[:, 1] == 3 * (f - 1) + j + 1] - wrist, axis=1).mean() for j in range(3)]
        assert d[0] > d[1] > d[2], (f, d)


def test_seal_flag_of_an_open_hand_sealed_by_seal_boundary(hand_model):
    """MANO's case: a model whose own faces are open; the faces seal_boundary adds are flagged."""
    v, f = hand_model.v_template, hand_model.faces
    opened = f[~seal_faces(hand_model, f)]
    open_model = dataclasses.replace(hand_model, faces=opened)
    sealed = seal_boundary(v, opened)
    lab = face_labels(open_model, sealed)
    np.testing.assert_array_equal(lab[:, 3], np.r_[np.zeros(len(opened)), np.ones(len(sealed) - len(opened))])
    assert (lab[len(opened):, :3] == 0).all()
    np.testing.assert_array_equal(lab[:len(opened), :3], face_labels(hand_model)[~seal_faces(hand_model, f), :3])


def test_seal_faces_are_palm_with_no_contact_whatever_their_vertices_skin_to(hand_model):
    """The spec's seal rows have finger = part = contact = 0, even if the ring were a finger's."""
    seal = seal_faces(hand_model, hand_model.faces)
    w = hand_model.weights.copy()
    ring = np.unique(hand_model.faces[seal])
    w[ring] = 0
    w[ring, hand_model.joint_names.index("thumb3")] = 1
    lab = face_labels(dataclasses.replace(hand_model, weights=w))
    np.testing.assert_array_equal(lab[seal], [[0, 0, 0, 1]] * int(seal.sum()))
