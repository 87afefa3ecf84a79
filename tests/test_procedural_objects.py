"""Procedural object generators: validity, determinism, sizes, UVs, category shape."""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from obman_gen.objects.categories import CATEGORIES, DEFAULT_CATEGORIES
from obman_gen.objects.procedural import GENERATORS, category_names, generate
from obman_gen.seeding import derive_rng

CATS = category_names()
SEEDS = (0, 1, 2, 3)


def _rng(cat: str, seed: int) -> np.random.Generator:
    return derive_rng(7, "objects", f"{cat}/{seed}")


_CACHE: dict[tuple[str, int], trimesh.Trimesh] = {}


def _mesh(cat: str, seed: int = 0) -> trimesh.Trimesh:
    if (cat, seed) not in _CACHE:
        _CACHE[(cat, seed)] = generate(cat, _rng(cat, seed))
    return _CACHE[(cat, seed)]


def _first_hit(mesh: trimesh.Trimesh, origin, direction) -> np.ndarray:
    loc, _, _ = mesh.ray.intersects_location([origin], [direction], multiple_hits=True)
    d = (loc - origin) @ np.asarray(direction, float)
    return loc[np.argsort(d)]


def test_registry_covers_the_paper_categories():
    assert set(DEFAULT_CATEGORIES) <= set(CATS)
    assert tuple(GENERATORS) == CATS
    assert all(c in CATEGORIES for c in CATS)


def test_unknown_category_names_the_valid_ones():
    with pytest.raises(ValueError, match="bottle.*remote_control"):
        generate("teapot", np.random.default_rng(0))


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("cat", CATS)
def test_mesh_is_valid_solid(cat, seed):
    m = _mesh(cat, seed)
    assert m.is_watertight and m.is_winding_consistent
    assert m.volume > 0  # outward normals
    assert m.body_count == 1
    assert 200 <= len(m.faces) <= 4500
    assert len(np.unique(m.faces)) == len(m.vertices)  # no stray vertices
    assert m.area_faces.min() > 1e-12
    lo, hi = CATEGORIES[cat].size_range_m
    assert lo <= m.extents.max() <= hi
    np.testing.assert_allclose(m.bounds.mean(0), 0.0, atol=1e-9)  # centred at the bbox centre


@pytest.mark.parametrize("cat", CATS)
def test_no_self_intersection(cat):
    """Ray-parity inside volume matches the signed volume (a folded loft would not)."""
    m = _mesh(cat, 0)
    lo, hi = m.bounds
    pts = np.random.default_rng(0).uniform(lo, hi, (20000, 3))
    vol = m.contains(pts).mean() * np.prod(hi - lo)
    assert abs(vol - m.volume) < 0.12 * m.volume + 0.01 * np.prod(hi - lo)


@pytest.mark.parametrize("seed", SEEDS[:2])
@pytest.mark.parametrize("cat", CATS)
def test_metadata_uvs_and_parts(cat, seed):
    m = _mesh(cat, seed)
    md = m.metadata
    assert md["category"] == cat and isinstance(md["material_hint"], str)
    vt, ft, part = md["vt"], md["ft"], md["part_ids"]
    assert vt.ndim == 2 and vt.shape[1] == 2 and np.isfinite(vt).all()
    assert vt.min() >= 0.0 and vt.max() <= 1.0
    assert ft.shape == m.faces.shape and ft.dtype.kind == "i"
    assert ft.min() >= 0 and ft.max() < len(vt)
    assert part.shape == (len(m.faces),) and part.min() >= 0 and part.max() < len(md["part_names"])
    # UV triangles are not all collapsed (a real mapping, not a constant)
    uv = vt[ft]
    uv_area = 0.5 * np.abs(np.cross(uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]))
    assert (uv_area > 0).mean() > 0.9
    text = json.dumps({k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in md.items()})
    back = json.loads(text)
    assert back["params"] == md["params"] and "attempt" in back["params"]


@pytest.mark.parametrize("cat", CATS)
def test_deterministic_per_seed_and_varied_across_seeds(cat):
    a, b = generate(cat, _rng(cat, 5)), generate(cat, _rng(cat, 5))
    for x, y in ((a.vertices, b.vertices), (a.faces, b.faces), (a.metadata["vt"], b.metadata["vt"]),
                 (a.metadata["ft"], b.metadata["ft"]), (a.metadata["part_ids"], b.metadata["part_ids"])):
        assert x.tobytes() == y.tobytes()
    assert a.metadata["params"] == b.metadata["params"]
    c = generate(cat, _rng(cat, 6))
    assert a.vertices.shape != c.vertices.shape or not np.allclose(a.vertices, c.vertices)
    assert a.metadata["params"] != c.metadata["params"]
    # the registry entry is the same function
    assert GENERATORS[cat](_rng(cat, 5)).vertices.tobytes() == a.vertices.tobytes()


def test_uses_only_the_given_rng():
    np.random.seed(0)
    a = generate("camera", _rng("camera", 1))
    np.random.seed(123)
    b = generate("camera", _rng("camera", 1))
    assert a.vertices.tobytes() == b.vertices.tobytes()


# ---------------------------------------------------------------- category-specific shape


@pytest.mark.parametrize("seed", SEEDS)
def test_bowl_is_hollow(seed):
    m = _mesh("bowl", seed)
    r = m.extents[[0, 2]].max() / 2
    assert m.volume < 0.5 * np.pi * r**2 * m.extents[1]
    # looking down the axis, the first surface hit is the floor of the cavity, well above the base
    hits = _first_hit(m, [0.0, 1.0, 0.0], [0.0, -1.0, 0.0])
    assert hits[0, 1] > m.bounds[0, 1] + 0.004  # a floor of real thickness
    assert hits[0, 1] - m.bounds[0, 1] < 0.5 * m.extents[1]  # the cavity is deep


@pytest.mark.parametrize("seed", SEEDS)
def test_can_is_close_to_a_cylinder(seed):
    m = _mesh("can", seed)
    ex = m.extents
    assert abs(ex[0] - ex[2]) < 1e-3 * ex[0] + 2e-4  # round
    r, h = ex[0] / 2, ex[1]
    assert 0.8 < m.volume / (np.pi * r**2 * h) < 1.01


@pytest.mark.parametrize("seed", SEEDS)
def test_bottle_has_a_narrow_neck_on_top(seed):
    m = _mesh("bottle", seed)
    v = m.vertices
    radial = np.hypot(v[:, 0], v[:, 2])
    top = v[:, 1] > v[:, 1].max() - 0.1 * m.extents[1]
    assert radial[top].max() < 0.8 * radial.max()
    assert m.extents[1] > 2 * radial.max()  # taller than wide


@pytest.mark.parametrize("seed", SEEDS)
def test_jar_has_a_wide_mouth_and_lid(seed):
    m = _mesh("jar", seed)
    v, part = m.vertices, m.metadata["part_ids"]
    lid = np.unique(m.faces[part == m.metadata["part_names"].index("lid")])
    radial = np.hypot(v[:, 0], v[:, 2])
    assert radial[lid].max() > 0.55 * radial.max()
    assert v[lid, 1].min() > 0.0  # the lid is on top


@pytest.mark.parametrize("seed", SEEDS)
def test_knife_blade_is_thin_but_solid(seed):
    m = _mesh("knife", seed)
    ex = m.extents
    assert np.argmax(ex) == 0 and ex.min() < 0.03
    blade = m.metadata["part_ids"] == m.metadata["part_names"].index("blade")
    c = m.triangles_center[blade]
    # a ray through the blade's flat (+-z faces), at 60% of the blade's x span
    x = c[:, 0].min() + 0.6 * np.ptp(c[:, 0])
    near = c[np.abs(c[:, 0] - x) < 0.005]
    y = 0.5 * (near[:, 1].min() + near[:, 1].max())
    hits = _first_hit(m, [x, y, 1.0], [0.0, 0.0, -1.0])
    thickness = hits[0, 2] - hits[1, 2]
    assert 0.0015 <= thickness <= 0.004


@pytest.mark.parametrize("seed", SEEDS)
def test_cellphone_is_a_thin_slab_with_screen_facing_z(seed):
    m = _mesh("cellphone", seed)
    ex = m.extents
    assert np.argmax(ex) == 1 and ex[2] < 0.025 and ex[2] < 0.4 * ex[0]
    screen = m.metadata["part_ids"] == m.metadata["part_names"].index("screen")
    assert screen.any() and (m.face_normals[screen, 2] > 0.99).all()


@pytest.mark.parametrize("seed", SEEDS)
def test_remote_is_long_with_buttons_on_top(seed):
    m = _mesh("remote_control", seed)
    ex = m.extents
    assert ex[1] > 2.5 * ex[0] and ex[2] < ex[0]
    names = m.metadata["part_names"]
    btn = np.isin(m.metadata["part_ids"], [names.index("button"), names.index("power_button")])
    assert btn.sum() > 20
    assert m.triangles_center[btn, 2].mean() > 0.0  # on the +z face


@pytest.mark.parametrize("seed", SEEDS)
def test_camera_lens_points_forward(seed):
    m = _mesh("camera", seed)
    glass = m.metadata["part_ids"] == m.metadata["part_names"].index("lens_glass")
    assert glass.any()
    assert m.triangles_center[glass, 2].min() > 0.0  # in front of the body centre
    assert np.average(m.face_normals[glass, 2], weights=m.area_faces[glass]) > 0.9
    assert np.argmax(m.extents) in (0, 2)


@pytest.mark.parametrize("seed", SEEDS[:2])
def test_mug_handle_towards_x(seed):
    m = _mesh("mug", seed)
    handle = m.metadata["part_ids"] == m.metadata["part_names"].index("handle")
    assert m.triangles_center[handle, 0].mean() > 0.3 * m.extents[0] / 2
    assert m.extents[0] > m.extents[2] + 0.01


def test_revolved_uv_follows_the_angle():
    m = _mesh("bottle", 0)
    vt, ft = m.metadata["vt"], m.metadata["ft"]
    v = m.vertices[m.faces]  # (F,3,3)
    r = np.hypot(v[..., 0], v[..., 2])
    ok = r > 1e-3  # skip the poles
    ang = np.mod(np.arctan2(-v[..., 2], v[..., 0]), 2 * np.pi) / (2 * np.pi)
    du = np.abs(vt[ft][..., 0] - ang)
    du = np.minimum(du, 1 - du)  # the seam column carries u = 1 for angle 0
    assert np.percentile(du[ok], 99) < 0.02
