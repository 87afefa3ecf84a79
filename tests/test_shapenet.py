"""ShapeNetCore.v2 discovery, mesh validation/repair and real-world scaling.

A tiny ShapeNet tree is fabricated in the real layout
(<synset>/<model_id>/models/model_normalized.obj + .mtl + ../images/), every
mesh normalised to a unit bounding-box diagonal as ShapeNet's are.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh

from obman_gen.objects.categories import CATEGORIES
from obman_gen.objects.shapenet import (
    ObjectRejected,
    ShapeNetLayoutError,
    discover_shapenet,
    prepare_shapenet_object,
    shapenet_scale,
)
from obman_gen.objects.validate import MeshLoadError, load_mesh, repair_mesh, validate_mesh

from shapenet_tree import BOTTLE, CAN, cylinder_uv, make_shapenet_tree, normalise, open_tube, sphere_with_hole


@pytest.fixture()
def shapenet_root(tmp_path: Path) -> Path:
    root = tmp_path / "ShapeNetCore.v2"
    make_shapenet_tree(root)
    return root


# ----------------------------------------------------------------------------- discovery


def test_discover_finds_models_by_synset_and_warns_about_missing(shapenet_root: Path) -> None:
    with pytest.warns(UserWarning, match=CATEGORIES["knife"].synset):
        models = discover_shapenet(shapenet_root, ["bottle", "can", "bowl", "knife"])
    ids = [m.id for m in models]
    assert ids[:3] == [f"shapenet/{BOTTLE}/1a0bottle", f"shapenet/{BOTTLE}/2b0bottle", f"shapenet/{BOTTLE}/3c0bottle"]
    assert {m.category for m in models} == {"bottle", "can", "bowl"}
    assert len(models) == 8  # the folder without an OBJ is listed (and rejected later)
    m = models[0]
    assert m.obj_path == shapenet_root / BOTTLE / "1a0bottle" / "models" / "model_normalized.obj"
    capped = discover_shapenet(shapenet_root, ["bottle", "can"], max_per_category=1)
    assert [c.id for c in capped] == [f"shapenet/{BOTTLE}/1a0bottle", f"shapenet/{CAN}/4d0can"]
    with pytest.warns(UserWarning, match="mug"):
        discover_shapenet(shapenet_root, ["bottle"], include_mug=True)


def test_discover_errors_name_the_path_and_layout(tmp_path: Path, shapenet_root: Path) -> None:
    missing = tmp_path / "nope"
    with pytest.raises(ShapeNetLayoutError, match=r"nope.*does not exist.*model_normalized\.obj"):
        discover_shapenet(missing)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ShapeNetLayoutError, match=r"none of the requested synsets.*02876657"):
        discover_shapenet(empty)
    with pytest.raises(ShapeNetLayoutError, match="one level down"):
        discover_shapenet(tmp_path, ["bottle"])  # the synsets are under tmp_path/ShapeNetCore.v2
    with pytest.raises(ValueError, match="unknown object categories"):
        discover_shapenet(shapenet_root, ["teapot"])


# ----------------------------------------------------------------------------- loading and validation


@pytest.mark.parametrize("model_id, reason", [
    ("5e0bowl", "empty mesh"), ("6f0bowl", "NaN/inf"), ("7a0bowl", "empty file"), ("8b0bowl", "file not found"),
])
def test_broken_models_are_rejected_with_a_reason(shapenet_root: Path, model_id: str, reason: str) -> None:
    models = {m.model_id: m for m in discover_shapenet(shapenet_root, ["bowl"])}
    with pytest.raises(ObjectRejected, match=reason):
        prepare_shapenet_object(models[model_id], base_seed=0)


def test_validate_rejects_degenerate_inputs() -> None:
    assert validate_mesh(trimesh.Trimesh()).reason.startswith("empty mesh")
    tri = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 1, 2]], process=False)
    assert "too few faces" in validate_mesh(tri).reason
    point = trimesh.Trimesh(np.zeros((4, 3)), [[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]], process=False)
    assert "zero extent" in validate_mesh(point).reason
    plane = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]] * 2, process=False)
    assert "plane" in validate_mesh(plane).reason
    good = validate_mesh(trimesh.creation.box())
    assert good.ok and good.reason is None and good.volume == pytest.approx(1.0)
    assert not validate_mesh(open_tube()).ok


def test_load_mesh_concatenates_and_reports_unreadable(tmp_path: Path) -> None:
    with pytest.raises(MeshLoadError, match="file not found"):
        load_mesh(tmp_path / "missing.obj")
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999\nend_header\n\x00")
    with pytest.raises(MeshLoadError, match="bad.ply"):
        load_mesh(bad)


# ----------------------------------------------------------------------------- repair


def test_repair_keeps_closed_meshes_and_merges_soups() -> None:
    box = trimesh.creation.box(extents=[1, 2, 3])
    out, rep = repair_mesh(box)
    assert rep.ok and rep.repair == "none" and out.volume == pytest.approx(6.0)
    soup = trimesh.Trimesh(box.vertices[box.faces].reshape(-1, 3), np.arange(36).reshape(-1, 3), process=False)
    assert not soup.is_watertight
    out, rep = repair_mesh(soup)
    assert rep.ok and rep.repair == "cleaned" and len(out.vertices) == 8 and out.volume == pytest.approx(6.0)
    inverted = box.copy()
    inverted.invert()
    out, rep = repair_mesh(inverted)
    assert rep.ok and out.volume == pytest.approx(6.0) and any("flipped" in s for s in rep.steps)


def test_repair_fills_small_holes_without_remesh_and_keeps_uvs() -> None:
    mesh = sphere_with_hole()
    uv = cylinder_uv(mesh)
    textured = trimesh.Trimesh(mesh.vertices[mesh.faces].reshape(-1, 3), np.arange(3 * len(mesh.faces)).reshape(-1, 3),
                               visual=trimesh.visual.TextureVisuals(uv=uv.reshape(-1, 2)), process=False)
    out, rep = repair_mesh(textured)
    assert rep.ok and rep.repair == "filled_holes", rep
    assert out.is_watertight and out.is_winding_consistent
    assert len(out.faces) == len(mesh.faces) + 5  # the 5-edge hole is fanned from a centroid
    assert out.volume == pytest.approx(trimesh.creation.icosphere(4).volume, rel=0.01)
    vt, ft = out.metadata["vt"], out.metadata["ft"]
    assert rep.uv_kept and ft.shape == out.faces.shape and vt.shape[1] == 2
    # every original face keeps its corner UVs (faces are matched by their vertex positions)
    lookup = {tuple(np.round(np.sort(mesh.vertices[f], axis=0).ravel(), 6)): uv[i] for i, f in enumerate(mesh.faces)}
    matched = 0
    for f, t in zip(out.faces, ft):
        key = tuple(np.round(np.sort(out.vertices[f], axis=0).ravel(), 6))
        if key in lookup:
            got = {tuple(np.round(x, 6)) for x in vt[t]}
            assert got == {tuple(np.round(x, 6)) for x in lookup[key]}
            matched += 1
    assert matched == len(mesh.faces)


def test_repair_remeshes_open_surfaces_into_a_solid() -> None:
    tube = normalise(open_tube())
    out, rep = repair_mesh(tube, face_budget=3000)
    assert rep.ok and rep.repair == "voxel_remesh"
    assert out.is_watertight and out.is_winding_consistent and out.volume > 0
    assert out.body_count == 1 and len(out.faces) <= 3000
    assert np.allclose(out.extents, tube.extents, rtol=0.05)  # within a few voxels of the input
    # a thin-walled shell, not a filled cylinder
    solid = np.pi * 0.3 ** 2 * 1.0 / np.linalg.norm(open_tube().extents) ** 3
    assert out.volume < 0.3 * solid


def test_repair_unions_parts_and_keeps_separate_ones() -> None:
    a = trimesh.creation.box()
    b = trimesh.creation.box()
    b.apply_translation([0.5, 0.5, 0.0])  # overlaps a
    far = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    far.apply_translation([5.0, 0.0, 0.0])  # a disjoint part: still part of the object (issue 13)
    out, rep = repair_mesh(trimesh.util.concatenate([a, b, far]))
    assert rep.ok and rep.repair == "union" and rep.dropped_components == 0
    assert out.volume == pytest.approx(1.751) and out.body_count == 2


# ----------------------------------------------------------------------------- scaling


def test_scale_is_deterministic_per_object_and_in_range(shapenet_root: Path) -> None:
    ext = np.array([0.3, 0.9, 0.3])
    s1 = shapenet_scale(ext, "bottle", 7, "shapenet/x/a")
    assert s1 == shapenet_scale(ext, "bottle", 7, "shapenet/x/a")
    assert s1 != shapenet_scale(ext, "bottle", 7, "shapenet/x/b")
    assert s1 != shapenet_scale(ext, "bottle", 8, "shapenet/x/a")
    lo, hi = CATEGORIES["bottle"].size_range_m
    sizes = [shapenet_scale(ext, "bottle", 0, f"shapenet/x/{i}") * 0.9 for i in range(200)]
    assert lo <= min(sizes) and max(sizes) <= hi and np.ptp(sizes) > 0.5 * (hi - lo)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        models = {m.model_id: m for m in discover_shapenet(shapenet_root, ["bottle", "can"])}
    for mid in ("1a0bottle", "4d0can"):
        prep = prepare_shapenet_object(models[mid], base_seed=3)
        lo, hi = CATEGORIES[models[mid].category].size_range_m
        assert lo <= prep.mesh.extents.max() <= hi
        original = load_mesh(models[mid].obj_path)
        assert prep.scale * original.extents.max() == pytest.approx(prep.mesh.extents.max(), rel=0.05)
    assert prep.report.repair == "voxel_remesh" and prep.texture is None
    tex = prepare_shapenet_object(models["1a0bottle"], base_seed=3)
    assert tex.report.uv_kept and tex.texture is not None and tex.report.repair in ("none", "cleaned")
