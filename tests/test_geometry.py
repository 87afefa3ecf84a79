"""obman_gen.geometry's distance, OBJ and meshing modules against answers known in closed form or
by brute force: the one signed distance (negative inside) on an analytic box and sphere, its sign,
the pruned exact search against every triangle, OBJ round trips and damage, the meshing helpers."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from obman_gen.geometry.distance import (
    FACE,
    closest_points,
    inside,
    inside_trimesh,
    max_unsigned_distance,
    point_triangle_distance,
    signed_distance,
    unsigned_distance,
    winding_number,
)
from obman_gen.geometry.meshing import closed_genus0, edge_faces, iso_surface, project_onto, project_polyline
from obman_gen.geometry.obj_io import ObjFileError, obj_text, read_obj, write_obj

ROOT = Path(__file__).resolve().parents[1]


def _brute(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Exact distance to every triangle, the minimum taken: no pruning."""
    tri = verts[faces]
    P = np.repeat(points, len(faces), axis=0)
    T = np.tile(tri, (len(points), 1, 1))
    return point_triangle_distance(P, T[:, 0], T[:, 1], T[:, 2]).reshape(len(points), -1).min(axis=1)


def _analytic_box(q: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance to an origin-centred axis-aligned box, negative inside."""
    d = np.abs(q) - half
    return np.linalg.norm(np.maximum(d, 0.0), axis=1) + np.minimum(d.max(axis=1), 0.0)


# ----------------------------------------------------------------------------- signed distance


def test_signed_distance_of_a_box_is_the_analytic_one_negative_inside():
    half = np.array([0.04, 0.025, 0.015])
    m = trimesh.creation.box(extents=2 * half)
    q = np.random.default_rng(1).uniform(-0.07, 0.07, size=(3000, 3))
    q = q[np.abs(np.abs(q) - half).min(axis=1) > 1e-4]  # not on a face plane
    sd = signed_distance(q, m.vertices, m.faces)
    np.testing.assert_allclose(sd, _analytic_box(q, half), atol=1e-12)
    inner = np.all(np.abs(q) < half, axis=1)
    assert inner.any() and (~inner).any()
    assert (sd[inner] < 0).all() and (sd[~inner] > 0).all()


def test_signed_distance_of_a_sphere_is_the_analytic_one_within_the_facets():
    r = 0.05
    m = trimesh.creation.icosphere(subdivisions=4, radius=r)
    # the mesh lies within `sag` of the sphere (vertices on it, face centres deepest inside), and a
    # distance function moves by at most the Hausdorff distance between the surfaces
    sag = r - np.linalg.norm(m.triangles.mean(axis=1), axis=1).min()
    q = np.random.default_rng(2).uniform(-0.08, 0.08, size=(2000, 3))
    q = q[np.abs(np.linalg.norm(q, axis=1) - r) > 2 * sag]  # clear of the faceted shell
    sd = signed_distance(q, m.vertices, m.faces)
    analytic = np.linalg.norm(q, axis=1) - r
    assert np.abs(sd - analytic).max() <= sag + 1e-12
    assert np.array_equal(sd < 0, analytic < 0) and (analytic < 0).sum() > 50


def test_signed_distance_sign_agrees_with_winding_and_ray_parity_on_a_torus():
    m = trimesh.creation.torus(0.05, 0.015, major_sections=48, minor_sections=24)
    q = np.random.default_rng(3).uniform(-0.07, 0.07, size=(1500, 3)) * [1, 1, 0.4]
    sd = signed_distance(q, m.vertices, m.faces)
    clear = np.abs(sd) > 1e-4
    w = winding_number(q, m.vertices, m.faces)
    assert np.allclose(w, np.round(w), atol=1e-9)
    assert np.array_equal((sd < 0)[clear], (w > 0.5)[clear])
    assert np.array_equal((sd < 0)[clear], inside(q, m.vertices, m.faces)[clear])
    # the sign follows the winding: faces turned inside out flip it, the magnitude stays
    np.testing.assert_allclose(signed_distance(q, m.vertices, m.faces[:, ::-1]), -sd, rtol=0, atol=1e-15)


# ----------------------------------------------------------------------------- the exact search


def _mixed_mesh() -> trimesh.Trimesh:
    """A fine bumpy ball beside a slab of a few huge faces: every radius class and the big-face path."""
    ball = trimesh.creation.icosphere(3, radius=0.03)
    rng = np.random.default_rng(0)
    ball = trimesh.Trimesh(ball.vertices * (1 + 0.1 * rng.random((len(ball.vertices), 1))), ball.faces, process=False)
    slab = trimesh.creation.box(extents=[0.4, 0.01, 0.4]).apply_translation([0.0, -0.05, 0.0])
    return trimesh.util.concatenate([ball, slab])


@pytest.mark.parametrize("spread", [0.002, 0.03, 0.3])
def test_exact_search_is_the_brute_force_minimum(spread):
    m = _mixed_mesh()
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    rng = np.random.default_rng(4)
    q = v[rng.integers(0, len(v), 300)] + rng.normal(scale=spread, size=(300, 3))
    c = closest_points(q, v, f)
    brute = _brute(q, v, f)
    np.testing.assert_allclose(c.distance, brute, atol=1e-15)
    np.testing.assert_allclose(unsigned_distance(q, v, f), brute, atol=1e-15)
    # the closest point is on the face named, at the distance returned
    np.testing.assert_allclose(np.linalg.norm(q - c.point, axis=1), c.distance, atol=1e-15)
    t = v[f[c.face]]
    on = point_triangle_distance(c.point, t[:, 0], t[:, 1], t[:, 2])
    assert on.max() < 1e-12 and (c.region == FACE).any()


def test_exact_search_on_a_hand_sized_mesh_and_degenerate_inputs():
    from obman_gen.hand import load_hand_model

    model = load_hand_model("right")
    v, f = np.asarray(model.v_template, float), np.asarray(model.faces, np.int64)
    rng = np.random.default_rng(5)
    q = v[rng.integers(0, len(v), 200)] + rng.normal(scale=0.01, size=(200, 3))
    np.testing.assert_allclose(unsigned_distance(q, v, f), _brute(q, v, f), atol=1e-15)
    # an unreferenced vertex nearest every point changes nothing
    v2 = np.vstack([v, q.mean(0)])
    np.testing.assert_array_equal(unsigned_distance(q, v2, f), unsigned_distance(q, v, f))
    assert unsigned_distance(np.zeros((0, 3)), v, f).shape == (0,)


def test_max_unsigned_distance_is_the_maximum_of_the_exact_distances():
    m = _mixed_mesh()
    q = np.random.default_rng(6).uniform(-0.1, 0.1, size=(200, 3))
    assert max_unsigned_distance(q, m.vertices, m.faces, batch=4) == unsigned_distance(q, m.vertices, m.faces).max()
    assert max_unsigned_distance(np.zeros((0, 3)), m.vertices, m.faces) == 0.0


def test_inside_is_the_ray_parity_vote_and_checks_its_ray_count():
    half = np.array([0.05, 0.03, 0.02])
    m = trimesh.creation.box(extents=2 * half)
    ax = np.arange(-0.0675, 0.0676, 0.005)
    q = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)
    expected = np.all(np.abs(q) < half, axis=1)
    assert np.array_equal(inside(q, m.vertices, m.faces), expected)
    assert np.array_equal(inside_trimesh(q, m, n_rays=5), expected)
    with pytest.raises(ValueError, match="odd"):
        inside_trimesh(q, m, n_rays=2)


# ----------------------------------------------------------------------------- OBJ


def test_obj_round_trip_keeps_uv_seams_polygons_and_negative_indices(tmp_path):
    m = trimesh.creation.box(extents=[0.1, 0.2, 0.3])
    vt = np.random.default_rng(7).random((len(m.faces) * 3, 2))
    ft = np.arange(len(m.faces) * 3).reshape(-1, 3)
    write_obj(tmp_path / "m.obj", m.vertices, m.faces, vt, ft, mtl_name="m.mtl", material="mat")
    v, f, uv, ft2 = read_obj(tmp_path / "m.obj")
    np.testing.assert_allclose(v, m.vertices, atol=5e-8)
    np.testing.assert_array_equal(f, m.faces)
    np.testing.assert_allclose(uv, vt, atol=5e-7)
    np.testing.assert_array_equal(ft2, ft)
    assert obj_text(m.vertices, m.faces).count("\nf ") == len(m.faces)
    # a quad, fanned; negative indices count back from the vertices read so far; "vt u" has v = 0
    (tmp_path / "q.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0.5\nf -3 -2 -1\nv 0 1 0\nf 1/1 2/1 3/1 4/1\n")
    v, f, uv, ft2 = read_obj(tmp_path / "q.obj")
    np.testing.assert_array_equal(f, [[0, 1, 2], [0, 1, 2], [0, 2, 3]])
    assert uv is None and ft2 is None and len(v) == 4  # not every face has UVs


@pytest.mark.parametrize("text, reason", [
    ("v 0 0 0\nv 1 0 zz\nv 0 1 0\nf 1 2 3\n", "could not convert"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "a face index is outside the vertices"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "a face index is outside the vertices"),
    ("v 0 0 0\nv 1 0 inf\nv 0 1 0\nf 1 2 3\n", "a vertex is not finite"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/2\n", "a UV index is outside the UVs"),
])
def test_a_damaged_obj_is_an_error_naming_the_file(tmp_path, text, reason):
    path = tmp_path / "bad.obj"
    path.write_text(text)
    with pytest.raises(ObjFileError, match=rf"bad\.obj: not a readable OBJ mesh \(.*{reason}"):
        read_obj(path)


# ----------------------------------------------------------------------------- meshing


class _Ball:
    """The sphere |p| = 0.03 as a field negative inside."""

    def __call__(self, p):
        return np.linalg.norm(p, axis=1) - 0.03

    def value_and_gradient(self, p):
        n = np.linalg.norm(p, axis=1)
        return n - 0.03, p / n[:, None]


def test_iso_surface_projection_and_manifold_check_on_a_sphere():
    step = 0.002
    ax = np.arange(-0.04, 0.0401, step)
    grid = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1)
    mesh = iso_surface(_Ball()(grid.reshape(-1, 3)).reshape(grid.shape[:3]), np.full(3, ax[0]), step)
    assert mesh.is_watertight and mesh.volume > 0  # outward
    assert np.abs(np.linalg.norm(mesh.vertices, axis=1) - 0.03).max() < step
    v = project_onto(_Ball(), mesh.vertices)
    assert np.abs(np.linalg.norm(v, axis=1) - 0.03).max() < 1e-12
    assert closed_genus0(v, mesh.faces) is not None
    assert closed_genus0(v, mesh.faces[1:]) is None  # a hole
    edges, ef = edge_faces(np.asarray(mesh.faces))
    assert len(edges) == 3 * len(mesh.faces) // 2 and (ef[:, 0] != ef[:, 1]).all()
    with pytest.raises(ValueError, match="closed 2-manifold"):
        edge_faces(np.asarray(mesh.faces[1:]))


def test_project_polyline_is_the_nearest_segment_point():
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0]])
    arc = np.array([-1.0, 0.0, 1.0])
    d, s = project_polyline(np.array([[0.5, -0.2, 0], [1.3, 0.5, 0], [-1, 0, 0], [2, 2, 0]]), pts, arc)
    np.testing.assert_allclose(d, [0.2, 0.3, 1.0, np.sqrt(2)])
    np.testing.assert_allclose(s, [-0.5, 0.5, -1.0, 1.0])


def test_the_geometry_modules_import_no_builder_package():
    """Layer 0 on the base install: trimesh, scikit-image and fast_simplification only where used."""
    code = ("import sys, obman_gen.geometry.distance, obman_gen.geometry.meshing, obman_gen.geometry.obj_io; "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'trimesh', 'skimage', 'fast_simplification', "
            "'grasp_planner', 'render'}))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
