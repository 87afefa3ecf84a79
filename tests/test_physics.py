"""Physics checks: penetration depth, intersection volume, simulation displacement.

Real trimesh / Embree / pybullet throughout (no mocks). Expected values are
analytic: a sphere pushed a known depth into a box, overlapping boxes with a
known overlap (and, on the documented bbox-centred grid, a known voxel count),
free fall under semi-implicit Euler, a concave cup that can only fall freely
over a pole if its decomposition really is concave.
"""
from __future__ import annotations

import concurrent.futures
import multiprocessing
import os

import numpy as np
import pybullet as p
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from grasp_planner import physics
from grasp_planner.physics import (
    close_holes,
    intersection_volume,
    mesh_contains,
    penetration_depth,
    simulation_displacement,
    surface_distance,
)

G = 9.81
DT = 1.0 / 240.0
N = 35
FREE_FALL_CONTINUOUS = 0.5 * G * (N * DT) ** 2  # 0.1043 m


def box(extents, centre=(0.0, 0.0, 0.0)):
    return trimesh.creation.box(extents=extents).apply_translation(centre)


# ---------------------------------------------------------------------------
# inside test and distances


def test_mesh_contains_box_grid_matches_analytic():
    # grid centres sit on the box's own lattice (offset half a cell): axis-aligned rays
    # would graze edges; the fixed generic directions must still classify every point
    half = np.array([0.05, 0.03, 0.02])
    m = box(2 * half)
    ax = np.arange(-0.0675, 0.0676, 0.005)
    q = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)
    expected = np.all(np.abs(q) < half, axis=1)
    for n_rays in (1, 3, 5):
        got = mesh_contains(m.vertices, m.faces, q, n_rays=n_rays)
        assert np.array_equal(got, expected), n_rays
    with pytest.raises(ValueError):
        mesh_contains(m.vertices, m.faces, q, n_rays=2)


def test_mesh_contains_concave_torus():
    R, r = 0.05, 0.015
    m = trimesh.creation.torus(R, r, major_sections=64, minor_sections=32)
    rng = np.random.default_rng(0)
    q = rng.uniform(-0.07, 0.07, size=(4000, 3)) * [1, 1, 0.3]
    rho = np.hypot(np.hypot(q[:, 0], q[:, 1]) - R, q[:, 2])
    clear = np.abs(rho - r) > 0.001  # away from the faceted surface
    got = mesh_contains(m.vertices, m.faces, q)
    assert np.array_equal(got[clear], (rho < r)[clear])
    assert not mesh_contains(m.vertices, m.faces, [[0.0, 0.0, 0.0]])[0]  # the hole


def _brute_surface_distance(m: trimesh.Trimesh, q: np.ndarray) -> np.ndarray:
    """Reference: trimesh's point-triangle closest point against every triangle (no pruning;
    trimesh.proximity.closest_point itself occasionally picks a non-nearest face)."""
    tris = m.triangles
    ref = np.empty(len(q))
    for i, x in enumerate(q):
        cp = trimesh.triangles.closest_point(tris, np.repeat(x[None], len(tris), axis=0))
        ref[i] = np.linalg.norm(cp - x, axis=1).min()
    return ref


def test_surface_distance_matches_brute_force_on_curved_mesh():
    m = trimesh.creation.torus(0.05, 0.02, major_sections=40, minor_sections=20)
    q = np.random.default_rng(2).uniform(-0.09, 0.09, size=(150, 3))
    np.testing.assert_allclose(surface_distance(m.vertices, m.faces, q), _brute_surface_distance(m, q), atol=1e-12)


def test_surface_distance_matches_brute_force_with_a_few_huge_faces():
    # A fine sphere beside a coarse slab: the slab's faces are far above the typical triangle's
    # size, so they take the big-triangle path (pruned by bounding sphere, not the ball query).
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    slab = trimesh.creation.box(extents=[0.4, 0.01, 0.4])
    slab.apply_translation([0.0, -0.05, 0.0])
    m = trimesh.util.concatenate([ball, slab])
    rad = np.linalg.norm(m.triangles - m.triangles.mean(axis=1, keepdims=True), axis=2).max(axis=1)
    assert (rad > 4.0 * np.median(rad)).sum() == len(slab.faces)
    q = np.random.default_rng(3).uniform(-0.12, 0.12, size=(150, 3))
    np.testing.assert_allclose(surface_distance(m.vertices, m.faces, q), _brute_surface_distance(m, q), atol=1e-12)


def test_close_holes_caps_an_open_cylinder():
    cyl = trimesh.creation.cylinder(radius=0.02, height=0.1, sections=32)
    open_faces = cyl.faces[cyl.face_normals[:, 2] < 0.9]  # drop the top cap: a "wrist" opening
    assert not trimesh.Trimesh(cyl.vertices, open_faces, process=False).is_watertight
    v, f = close_holes(cyl.vertices, open_faces)
    capped = trimesh.Trimesh(v, f, process=False)
    assert capped.is_watertight and capped.is_winding_consistent
    assert len(v) == len(cyl.vertices) + 1
    assert capped.volume == pytest.approx(cyl.volume, rel=1e-9)  # positive: caps follow orientation
    v2, f2 = close_holes(cyl.vertices, cyl.faces)  # closed: unchanged
    assert np.array_equal(f2, cyl.faces) and len(v2) == len(cyl.vertices)


# ---------------------------------------------------------------------------
# penetration depth


@pytest.mark.parametrize("depth", [0.002, 0.01, 0.025])
def test_penetration_sphere_pushed_into_box(depth):
    obj = box((0.3, 0.3, 0.1), (0, 0, -0.05))  # top face at z = 0
    hand = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    hv = hand.vertices - [0, 0, hand.vertices[:, 2].min() + depth]  # lowest vertex at z = -depth
    got = penetration_depth(hv, hand.faces, obj.vertices, obj.faces)
    assert got == pytest.approx(depth, abs=1e-9)


def test_penetration_box_corner_into_sphere_within_facet_tolerance():
    R = 0.05
    obj = trimesh.creation.icosphere(subdivisions=4, radius=R)
    a = 0.04 / np.sqrt(3)  # the corner (a, a, a) is 4 cm from the centre; the other corners are outside
    hand = box((0.02, 0.02, 0.02), (a + 0.01, a + 0.01, a + 0.01))
    got = penetration_depth(hand.vertices, hand.faces, obj.vertices, obj.faces)
    # inscribed polyhedron: the distance to it is at most the distance to the sphere, and at most
    # the facet sagitta (R minus the smallest face-plane distance) less
    tris = obj.vertices[obj.faces]
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    sagitta = R - np.abs(np.einsum("ij,ij->i", normals, tris[:, 0])).min()
    assert 0.01 - sagitta - 1e-9 <= got <= 0.01 + 1e-9
    assert sagitta < 5e-4


def test_penetration_zero_without_contact():
    obj = box((0.3, 0.3, 0.1), (0, 0, -0.05))
    hand = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    hv = hand.vertices - [0, 0, hand.vertices[:, 2].min() - 0.001]  # 1 mm above the top face
    assert penetration_depth(hv, hand.faces, obj.vertices, obj.faces) == 0.0
    far = hand.vertices + [1.0, 0, 0]
    assert penetration_depth(far, hand.faces, obj.vertices, obj.faces) == 0.0


def test_penetration_validates_hand_faces():
    obj = box((0.1, 0.1, 0.1))
    hand = trimesh.creation.icosphere(subdivisions=1, radius=0.02)
    with pytest.raises(ValueError):
        penetration_depth(hand.vertices, hand.faces + len(hand.vertices), obj.vertices, obj.faces)
    with pytest.raises(ValueError):
        penetration_depth(hand.vertices[:, :2], hand.faces, obj.vertices, obj.faces)


# ---------------------------------------------------------------------------
# intersection volume

HALF_A = np.array([0.05, 0.04, 0.03])  # object box, centred at the origin
OVERLAP = np.array([0.0237, 0.0313, 0.0419])  # overlap lengths, not multiples of the pitch


def overlapping_boxes():
    obj = box(2 * HALF_A)
    hand_half = np.array([0.03, 0.03, 0.03])
    centre = HALF_A + hand_half - OVERLAP  # the hand box overlaps the +x+y+z corner
    return obj, box(2 * hand_half, centre), centre, hand_half


def test_intersection_volume_overlapping_boxes_exact_grid_count_and_bound():
    obj, hand, centre, hh = overlapping_boxes()
    lo = np.maximum(-HALF_A, centre - hh)
    hi = np.minimum(HALF_A, centre + hh)
    true_vol = np.prod(hi - lo)
    for pitch in (0.005, 0.0025, 0.00125):
        got = intersection_volume(hand.vertices, hand.faces, obj.vertices, obj.faces, pitch=pitch)
        # documented grid: centred on the object's bbox, ceil(extent / pitch) cells per axis
        count = 1
        for k in range(3):
            n = int(np.ceil(2 * HALF_A[k] / pitch - 1e-9))
            c = (np.arange(n) - (n - 1) / 2) * pitch
            count *= int(np.sum((c > lo[k]) & (c < hi[k])))
        assert got == pytest.approx(count * pitch**3, rel=1e-12), pitch
        # and the voxel bound: each overlap length is resolved to within one pitch
        assert np.prod(hi - lo - pitch) <= got <= np.prod(hi - lo + pitch), pitch
    assert got == pytest.approx(true_vol, rel=0.1)  # converges with the pitch


def test_intersection_volume_translation_invariant_and_symmetric_in_containment():
    obj, hand, _c, _h = overlapping_boxes()
    a = intersection_volume(hand.vertices, hand.faces, obj.vertices, obj.faces)
    shift = np.array([0.123, -0.456, 0.789])
    b = intersection_volume(hand.vertices + shift, hand.faces, obj.vertices + shift, obj.faces)
    assert a > 0 and b == pytest.approx(a, rel=1e-12)
    # an object entirely inside a big hand: every inside voxel counts
    small = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    big = box((0.2, 0.2, 0.2))
    vol = intersection_volume(big.vertices, big.faces, small.vertices, small.faces, pitch=0.0025)
    assert vol == pytest.approx(small.volume, rel=0.05)


def test_intersection_volume_caps_an_open_hand_mesh():
    # a tube open at its top, the opening buried inside the object: only a capped hand gives
    # the right volume (polygon area x buried length)
    obj = box((0.1, 0.1, 0.1))  # z in [-0.05, 0.05]
    cyl = trimesh.creation.cylinder(radius=0.02, height=0.08, sections=48).apply_translation([0, 0, -0.075])
    open_faces = cyl.faces[cyl.face_normals[:, 2] < 0.9]  # top cap removed; opening at z = -0.035
    buried = 0.015  # from z = -0.05 to -0.035: exactly 15 grid layers at pitch 1 mm
    area = 0.5 * 48 * 0.02**2 * np.sin(2 * np.pi / 48)
    pitch = 0.001
    got = intersection_volume(cyl.vertices, open_faces, obj.vertices, obj.faces, pitch=pitch)
    assert got == pytest.approx(area * buried, rel=0.03)
    # the test is sensitive: parity on the raw open tube (no capping) gets it badly wrong
    ax = -0.0495 + pitch * np.arange(100)  # the object's grid along each axis
    xy = ax[np.abs(ax) < 0.021]
    centres = np.stack(np.meshgrid(xy, xy, ax[ax < -0.035], indexing="ij"), -1).reshape(-1, 3)
    assert len(centres) and physics.mesh_contains(obj.vertices, obj.faces, centres).all()
    uncapped = mesh_contains(cyl.vertices, open_faces, centres).sum() * pitch**3
    assert abs(uncapped - area * buried) > 0.3 * area * buried


def test_intersection_volume_zero_when_disjoint():
    a = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    b_far = a.vertices + [0.2, 0, 0]
    assert intersection_volume(b_far, a.faces, a.vertices, a.faces) == 0.0
    # bounding boxes overlap, the spheres do not (centre distance 0.0707 > 0.06)
    b_diag = a.vertices + [0.05, 0.05, 0.0]
    assert intersection_volume(b_diag, a.faces, a.vertices, a.faces) == 0.0
    with pytest.raises(ValueError):
        intersection_volume(a.vertices, a.faces, a.vertices, a.faces, pitch=0.0)


# ---------------------------------------------------------------------------
# simulation


def plate(z_top=0.0, size=0.3, thickness=0.01):
    return box((size, size, thickness), (0, 0, z_top - thickness / 2))


def inverted_cup():
    """A tall cup, opening facing down (-z): cavity from the rim z=-0.1 up to z=0.09."""
    outer = trimesh.creation.cylinder(radius=0.04, height=0.2, sections=32)
    inner = trimesh.creation.cylinder(radius=0.032, height=0.2, sections=32).apply_translation([0, 0, -0.01])
    cup = outer.difference(inner)
    assert cup.is_watertight
    return cup


def pole():
    """A thin vertical rod whose top (z=-0.08) is 2 cm inside the inverted cup's cavity."""
    return trimesh.creation.cylinder(radius=0.008, height=0.3, sections=16).apply_translation([0, 0, -0.23])


@pytest.fixture(scope="module")
def cup():
    return inverted_cup()


@pytest.fixture(scope="module")
def shared_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("vhacd_cache")


def test_free_fall_matches_gravity():
    obj = box((0.06, 0.04, 0.1))
    far = plate(z_top=-1.0)
    d = simulation_displacement(far.vertices, far.faces, obj.vertices, obj.faces)
    # Bullet: semi-implicit Euler, g dt^2 n(n+1)/2 = 0.1073 m, less its default damping
    assert d == pytest.approx(G * DT**2 * N * (N + 1) / 2, rel=0.01)
    assert d == pytest.approx(FREE_FALL_CONTINUOUS, rel=0.05)
    d70 = simulation_displacement(far.vertices, far.faces, obj.vertices, obj.faces, steps=70)
    assert d70 / d == pytest.approx(70 * 71 / (35 * 36), rel=0.02)
    half_g = simulation_displacement(far.vertices, far.faces, obj.vertices, obj.faces, gravity=(0, 0, -G / 2))
    assert half_g == pytest.approx(d / 2, rel=1e-3)


def test_resting_object_is_caught_by_the_plate():
    hand = plate(z_top=0.0)
    b = box((0.06, 0.04, 0.1), (0, 0, 0.05))  # standing on the plate
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    sv = s.vertices - [0, 0, s.vertices[:, 2].min()]
    for v, f in ((b.vertices, b.faces), (sv, s.faces)):
        d = simulation_displacement(hand.vertices, hand.faces, v, f)
        assert d < 0.002  # Bullet's 1 mm collision margin pushes it up by about that


def test_gravity_direction_is_respected():
    obj = box((0.06, 0.04, 0.1))  # y in [-0.02, 0.02]
    wall = box((0.3, 0.01, 0.3), (0, 0.02 + 0.005, 0))  # a plate touching the +y face
    toward = simulation_displacement(wall.vertices, wall.faces, obj.vertices, obj.faces, gravity=(0, G, 0))
    away = simulation_displacement(wall.vertices, wall.faces, obj.vertices, obj.faces, gravity=(0, -G, 0))
    assert toward < 0.002
    assert away == pytest.approx(G * DT**2 * N * (N + 1) / 2, rel=0.01)


def test_concave_object_uses_a_concave_decomposition(cup, shared_cache):
    rod = pole()
    # V-HACD pieces leave the cavity free: the cup slides down the rod unhindered
    free = simulation_displacement(rod.vertices, rod.faces, cup.vertices, cup.faces, vhacd_cache_dir=shared_cache)
    assert free == pytest.approx(G * DT**2 * N * (N + 1) / 2, rel=0.01)
    # a single convex hull would fill the cavity and sit on the rod
    hull_only = simulation_displacement(rod.vertices, rod.faces, cup.vertices, cup.faces, convex_tolerance=1.0)
    assert hull_only < 0.05


def test_concave_object_rests_upright_and_reuses_rotated_cache(cup, shared_cache):
    far = plate(z_top=-1.0)
    simulation_displacement(far.vertices, far.faces, cup.vertices, cup.faces, vhacd_cache_dir=shared_cache, steps=1)
    n_before = len(os.listdir(shared_cache))
    assert n_before == 2
    flip = Rotation.from_euler("x", 180, degrees=True).as_matrix()
    upright = cup.vertices @ flip.T  # opening up, base at z = -0.1
    hand = plate(z_top=-0.1)
    d = simulation_displacement(hand.vertices, hand.faces, upright, cup.faces, vhacd_cache_dir=shared_cache)
    assert d < 0.005  # V-HACD inflates hulls by ~half a voxel, plus the 1 mm margin
    # same mesh in another pose: the stored decomposition is reused (rotation found by Kabsch)
    assert len(os.listdir(shared_cache)) == n_before


def test_vhacd_cache_is_created_and_reused(cup, tmp_path):
    rod = pole()
    cache = tmp_path / "cache"
    first = simulation_displacement(rod.vertices, rod.faces, cup.vertices, cup.faces, vhacd_cache_dir=cache)
    files = sorted(os.listdir(cache))
    assert len(files) == 2 and {os.path.splitext(f)[1] for f in files} == {".obj", ".npy"}
    hull_file = cache / [f for f in files if f.endswith(".obj")][0]
    assert hull_file.stat().st_size > 0
    mtime = hull_file.stat().st_mtime_ns
    again = simulation_displacement(rod.vertices, rod.faces, cup.vertices, cup.faces, vhacd_cache_dir=cache)
    assert again == first and hull_file.stat().st_mtime_ns == mtime

    # the whole scene rotated (gravity too): same entry, same physics
    R = Rotation.from_euler("xyz", [0.4, -1.1, 0.7]).as_matrix()
    g = R @ np.array([0, 0, -G])
    rotated = simulation_displacement(
        rod.vertices @ R.T, rod.faces, cup.vertices @ R.T + 0.3, cup.faces, gravity=g, vhacd_cache_dir=cache
    )
    assert sorted(os.listdir(cache)) == files
    assert rotated == pytest.approx(first, abs=1e-3)

    # the entry really is what gets simulated: swap in the cup's single convex hull
    hull = cup.convex_hull
    from obman_gen.geometry.obj_io import obj_text

    hull_file.write_text(obj_text(hull.vertices - cup.center_mass, hull.faces))
    swapped = simulation_displacement(rod.vertices, rod.faces, cup.vertices, cup.faces, vhacd_cache_dir=cache)
    assert swapped < 0.05

    # an unreadable entry is recomputed, not fatal
    hull_file.write_text("garbage\n")
    before = open_connections()
    fixed = simulation_displacement(rod.vertices, rod.faces, cup.vertices, cup.faces, vhacd_cache_dir=cache)
    assert fixed == pytest.approx(first, rel=1e-6)
    assert open_connections() == before


def open_connections(upto: int = 64) -> set[int]:
    return {i for i in range(upto) if p.getConnectionInfo(i)["isConnected"]}


def test_repeated_calls_leave_no_pybullet_connection():
    obj = box((0.04, 0.04, 0.04), (0, 0, 0.02))
    hand = plate()
    before = open_connections()  # other test modules may hold clients of their own
    probe = p.connect(p.DIRECT)  # the lowest free client slot
    p.disconnect(probe)
    for _ in range(12):
        simulation_displacement(hand.vertices, hand.faces, obj.vertices, obj.faces, steps=2)
    assert open_connections() == before
    cid = p.connect(p.DIRECT)  # slots were released: the same lowest slot is free again
    try:
        assert cid == probe
    finally:
        p.disconnect(cid)
    with pytest.raises(ValueError):
        simulation_displacement(hand.vertices, hand.faces, obj.vertices, obj.faces, gravity=(0, 0))
    assert open_connections() == before


def _sim_in_subprocess(cache_dir):
    cup_mesh = inverted_cup()
    rod = pole()
    return simulation_displacement(rod.vertices, rod.faces, cup_mesh.vertices, cup_mesh.faces, vhacd_cache_dir=cache_dir)


def test_concurrent_processes_share_a_cache(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=2, mp_context=ctx) as ex:
        results = list(ex.map(_sim_in_subprocess, [str(tmp_path)] * 2))
    assert results[0] == pytest.approx(results[1], abs=1e-9)
    assert results[0] == pytest.approx(G * DT**2 * N * (N + 1) / 2, rel=0.01)
    assert len(os.listdir(tmp_path)) == 2  # one entry, no leftover temporary files

