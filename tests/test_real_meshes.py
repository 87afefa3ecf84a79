"""Issue 13: real meshes. Degenerate faces do not crash the planner, the distance field's
sign is right far from thin parts, credited contacts exist on the skinned hand, unstable
grasps are rejected, objects that cannot be planned are recorded and counted."""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from grasp_planner.object_field import ObjectField
from grasp_planner.penetration import surface_distance
from grasp_planner.planner import PlannerParams, plan_object
from obman_gen.cli import main
from obman_gen.objects.manifest import build_object_manifest
from obman_gen.objects.procedural import generate
from obman_gen.seeding import derive_rng


def small_params(**kw) -> PlannerParams:
    p = PlannerParams(**kw)
    p.anneal.n_chains, p.anneal.n_steps, p.anneal.best_list = 8, 60, 8
    return p


def degenerate_box(size: float = 0.06, n_edges: int = 6) -> trimesh.Trimesh:
    """A closed box whose edges carry collapsed fans, as hole filling leaves them: on each
    chosen edge (a,b) a vertex y lies on the segment and every face around y has zero area,
    so y's face normals cancel (zero vertex normal) while the mesh stays watertight."""
    box = trimesh.creation.box(extents=[size] * 3).subdivide().subdivide()
    v, f = list(box.vertices), [tuple(x) for x in box.faces]
    used: set[int] = set()
    done = 0
    for fi in range(len(f)):
        if done == n_edges:
            break
        a, b, c = f[fi]
        # the face across edge (a,b) must be untouched, so both stay valid triangles
        other = next(k for k, g in enumerate(f) if k != fi and {a, b} <= set(g))
        if fi in used or other in used:
            continue
        pa, pb = np.asarray(v[a]), np.asarray(v[b])
        x, y = len(v), len(v) + 1
        v += [0.5 * (pa + pb), 0.75 * pa + 0.25 * pb]
        f[fi] = (a, x, c)
        f += [(x, b, c), (x, a, y), (y, a, b), (x, y, b)]
        used |= {fi, other, len(f) - 4}
        done += 1
    mesh = trimesh.Trimesh(np.asarray(v), np.asarray(f), process=False)
    assert done == n_edges and mesh.is_watertight and mesh.is_winding_consistent
    return mesh


def test_field_normals_defined_on_collapsed_fans():
    mesh = degenerate_box()
    assert (np.linalg.norm(mesh.vertex_normals, axis=1) < 0.5).sum() >= 6  # the defect is there
    fld = ObjectField.build(mesh)
    np.testing.assert_allclose(np.linalg.norm(fld.normals, axis=1), 1.0, atol=1e-6)
    # every query near a collapsed fan returns a unit normal (what epsilon_volume needs)
    bad = mesh.vertices[np.linalg.norm(mesh.vertex_normals, axis=1) < 0.5]
    _, _, n = fld.query(bad + 1e-4)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)


def test_degenerate_mesh_plans_without_error(hand_model):
    kept, stats = plan_object(hand_model, degenerate_box(n_edges=40), derive_rng(1, "grasps", "box"),
                              small_params(simulate=False))
    assert stats["n_executions"] > 0


def test_field_sign_far_from_a_thin_plate():
    plate = trimesh.creation.box(extents=[0.10, 0.10, 0.001])  # 1 mm thick
    fld = ObjectField.build(plate)
    y = np.linspace(-0.045, 0.045, 40)
    for dist in (0.0567, 0.02, 0.008):  # in the plate's plane, beyond its edge
        pts = np.stack([np.full_like(y, 0.05 + dist), y, np.zeros_like(y)], axis=1)
        sd, _, _ = fld.query(pts)
        assert (sd > 0).all(), f"{(sd <= 0).sum()} points {dist * 1e3} mm outside called inside"
        np.testing.assert_allclose(sd, dist, atol=2e-3)
        assert (fld.signed_distance(pts) > 0).all()
    # near the thin part: just above it outside, in its core inside
    xy = np.random.default_rng(0).uniform(-0.04, 0.04, size=(50, 2))
    above = np.column_stack([xy, np.full(50, 0.0015)])
    core = np.column_stack([xy, np.zeros(50)])
    assert (fld.query(above)[0] > 0).all() and (fld.signed_distance(above) > 0).all()
    assert (fld.query(core)[0] < 0).all() and (fld.signed_distance(core) < 0).all()


def test_credited_contacts_are_on_the_skinned_hand_and_grasps_are_stable(hand_model):
    mesh = generate("can", derive_rng(0, "objects", "test-can"))
    p = small_params(simulate=True, max_sim_displacement=0.01)
    kept, stats = plan_object(hand_model, mesh, derive_rng(5, "grasps", "can"), p)
    assert len(kept) >= 1 and "n_simulation_rejected" in stats
    for c in kept:
        assert c.sim_displacement is not None and c.sim_displacement <= 0.01
        verts = hand_model.forward(pose=c.mano_pose[None], trans=c.trans[None]).verts[0]
        d = surface_distance(mesh.vertices, mesh.faces, verts)
        for j, dj in zip(c.parts_in_contact, c.contact_distances):
            closest = d[hand_model.part_labels == j].min()
            assert closest <= p.contact_tol, f"part {hand_model.joint_names[j]} credited at {closest * 1e3:.2f} mm"
            assert abs(abs(dj) - closest) < 1e-6


def test_unplannable_objects_are_recorded_and_counted(tmp_path, capsys):
    man = tmp_path / "manifests"
    build_object_manifest(out_dir=man, mesh_dir=tmp_path / "meshes", base_seed=0, per_category=1,
                          categories=("can", "bottle"), verbose=False)
    rc = main(["--set", f"paths.manifests_dir={man}", "--set", "grasps.max_object_width_mm=20", "grasps"])
    assert rc == 1
    assert "2 failed" in capsys.readouterr().out
    rows = [json.loads(x) for x in (man / "grasps" / "failed.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and all(r["reason"].startswith("too large") for r in rows)


# ----------------------------------------------------------------------------- mesh folders


def _mesh_folder(root):
    """mugs/cup.ply in cm, blocks/brick.stl in mm, toy.obj in m (two disjoint bodies), z up."""
    cup = trimesh.creation.cylinder(radius=4.0, height=9.0, sections=48)  # cm, axis along z
    (root / "mugs").mkdir(parents=True)
    cup.export(root / "mugs" / "cup.ply")
    brick = trimesh.creation.box(extents=[60.0, 30.0, 20.0])  # mm
    (root / "blocks").mkdir()
    brick.export(root / "blocks" / "brick.stl")
    a = trimesh.creation.box(extents=[0.04, 0.04, 0.06])
    b = trimesh.creation.icosphere(subdivisions=2, radius=0.02)
    b.apply_translation([0.0, 0.0, 0.06])  # a head above the body, not touching it
    trimesh.util.concatenate([a, b]).export(root / "toy.obj")


def test_mesh_folder_enters_the_manifest_at_real_size(tmp_path):
    from obman_gen.config import load_config
    from obman_gen.objects.library import ObjectLibrary
    from obman_gen.objects.sources import parse_source

    _mesh_folder(tmp_path / "meshes")
    cfg = load_config(None, [f'objects.sources=[{{path="{tmp_path / "meshes"}", units="cm", up_axis="+z", '
                             f'name="mine", scale={{brick=0.1}}}}]'])
    src = parse_source(cfg.objects.sources[0], 0)
    # units per file differ here, so the brick (mm) and toy (m) get their factor by override
    src = type(src)(**{**src.__dict__, "scale": {"brick": 0.1, "toy": 100.0}})
    man = tmp_path / "manifests"
    summary = build_object_manifest(out_dir=man, mesh_dir=tmp_path / "assets", base_seed=0, per_category=0,
                                    mesh_sources=[src], verbose=False)
    assert summary.n_objects == 3 and summary.n_rejected == 0, summary
    lib = ObjectLibrary(man / "objects.jsonl")
    cup = lib.record("mesh/mine/mugs/cup")
    assert cup["category"] == "mugs" and cup["source"] == "mesh" and cup["scale"] == 0.01
    # real size, turned +y up: 8 cm wide, 9 cm tall along y
    np.testing.assert_allclose(cup["extents"], [0.08, 0.09, 0.08], rtol=1e-3)
    brick = lib.record("mesh/mine/blocks/brick")
    assert brick["category"] == "blocks"
    np.testing.assert_allclose(sorted(brick["extents"]), [0.02, 0.03, 0.06], rtol=1e-6)
    toy = lib.record("mesh/mine/toy")
    assert toy["category"] == "object"
    # both bodies kept: the box and the sphere (not only the largest)
    vol = 0.04 * 0.04 * 0.06 + trimesh.creation.icosphere(subdivisions=2, radius=0.02).volume
    assert toy["volume"] == pytest.approx(vol, rel=1e-3)
    np.testing.assert_allclose(toy["extents"], [0.04, 0.11, 0.04], rtol=1e-3)
    assert not toy["repair_warnings"]
    mesh = lib.load("mesh/mine/toy")
    assert mesh.is_watertight and mesh.body_count == 2


def test_repair_keeps_every_part_and_reports_changes():
    from obman_gen.objects.validate import repair_mesh

    a = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    b = trimesh.creation.box(extents=[0.02, 0.02, 0.02])
    b.apply_translation([0.0, 0.06, 0.0])  # a separate small part
    out, rep = repair_mesh(trimesh.util.concatenate([a, b]))
    assert rep.ok and out.body_count == 2 and rep.dropped_components == 0 and not rep.warnings
    assert out.volume == pytest.approx(0.05**3 + 0.02**3, rel=1e-6)
    # an open mesh remeshed: its extents are compared, a change beyond 2% is reported or rejected
    tube = trimesh.creation.cylinder(radius=0.02, height=0.1, sections=32)
    tube.update_faces(np.abs(tube.face_normals[:, 2]) < 0.5)  # drop the caps: open
    tube.remove_unreferenced_vertices()
    out, rep = repair_mesh(tube, voxel_divisions=20)
    assert rep.ok and rep.repair == "voxel_remesh" and rep.warnings and "extent" in rep.warnings[0]
    out, rep = repair_mesh(tube, voxel_divisions=20, strict=True)
    assert not rep.ok and "would change the object" in rep.reason


def test_ycb_layout_mapping_file_and_category_units(tmp_path):
    from obman_gen.objects.categories import CATEGORIES
    from obman_gen.objects.library import ObjectLibrary
    from obman_gen.objects.sources import SourceError, parse_source

    root = tmp_path / "ycb"
    for name in ("025_mug", "006_mustard_bottle"):
        (root / name / "google_16k").mkdir(parents=True)
        trimesh.creation.cylinder(radius=0.04, height=0.1).export(root / name / "google_16k" / "textured.obj")
    (tmp_path / "cats.toml").write_text('"006_mustard_bottle" = "bottle"\n')
    src = parse_source({"path": str(root), "layout": "ycb", "units": "category", "up_axis": "z",
                        "categories": str(tmp_path / "cats.toml")}, 0)
    man = tmp_path / "manifests"
    build_object_manifest(out_dir=man, mesh_dir=tmp_path / "assets", base_seed=3, per_category=0,
                          mesh_sources=[src], verbose=False)
    lib = ObjectLibrary(man / "objects.jsonl")
    assert sorted(lib.ids()) == ["mesh/ycb/006_mustard_bottle", "mesh/ycb/025_mug"]
    for oid, cat in (("mesh/ycb/006_mustard_bottle", "bottle"), ("mesh/ycb/025_mug", "mug")):
        rec = lib.record(oid)
        lo, hi = CATEGORIES[cat].size_range_m
        assert rec["category"] == cat and lo <= max(rec["extents"]) <= hi
        assert rec["extents"][1] == max(rec["extents"])  # z up turned to +y
    with pytest.raises(SourceError, match="units"):
        parse_source({"path": str(root), "units": "inch"}, 0)
