"""The object manifest: records, rejects, splits, determinism, resume, the library.

Uses the real procedural generators and a fabricated ShapeNetCore.v2 tree
(see test_shapenet.make_shapenet_tree).
"""
from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from obman_gen.objects.categories import CATEGORIES
from obman_gen.objects.library import ManifestNotFoundError, ObjectLibrary, read_manifest
from obman_gen.objects.manifest import RECORD_FIELDS, assign_split, build_object_manifest

try:
    from shapenet_tree import BOTTLE, make_shapenet_tree
except ImportError:  # pytest --import-mode=importlib
    from tests.test_shapenet import BOTTLE, make_shapenet_tree

SHAPENET_CATS = ("bottle", "can", "bowl")
#: procedural categories used here (fast ones; every category is exercised by the generators' own tests)
PROC_CATS = ("bottle", "can")


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _build(root: Path, shapenet: Path | None, per_category: int = 0, cats=SHAPENET_CATS, seed: int = 11, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # trimesh chatter on the broken fixtures
        return build_object_manifest(root / "manifests", root / "assets" / "objects", base_seed=seed,
                                     per_category=per_category, categories=cats, shapenet_root=shapenet,
                                     voxel_divisions=60, verbose=False, **kw)


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> tuple[Path, dict[str, str]]:
    root = tmp_path_factory.mktemp("shapenet") / "ShapeNetCore.v2"
    return root, make_shapenet_tree(root)


@pytest.fixture(scope="module")
def built(tmp_path_factory, tree):
    """One mixed build (procedural + ShapeNet), shared by the read-only tests."""
    root = tmp_path_factory.mktemp("build")
    summary = _build(root, tree[0], per_category=2, cats=SHAPENET_CATS)
    return root, summary


def test_manifest_records_and_rejects(built, tree) -> None:
    root, summary = built
    kinds = tree[1]
    header, records = read_manifest(root / "manifests" / "objects.jsonl")
    lines = (root / "manifests" / "objects.jsonl").read_text().splitlines()
    assert json.loads(lines[0])["_manifest"]["base_seed"] == 11 and len(lines) == len(records) + 1
    assert header["version"] == 1 and header["mesh_dir"] == "../assets/objects"
    ids = [r["id"] for r in records]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)

    good = {k for k, v in kinds.items() if v in ("textured_cylinder", "box_soup", "small_hole", "open_tube")}
    proc = {f"procedural/{c}/{i:06d}" for c in SHAPENET_CATS for i in range(2)}
    assert set(ids) == good | proc
    assert summary.n_objects == len(records) and summary.per_source == {"procedural": 6, "shapenet": 4}

    rejected = [json.loads(x) for x in (root / "manifests" / "rejected_objects.jsonl").read_text().splitlines()]
    assert {r["id"] for r in rejected} == {k for k, v in kinds.items() if v in ("garbage", "nan", "empty", "no_obj")}
    assert summary.n_rejected == 4
    for r in rejected:
        assert r["reason"] and r["source_path"].endswith("models/model_normalized.obj") and r["source"] == "shapenet"
    reasons = {kinds[r["id"]]: r["reason"] for r in rejected}
    assert "NaN" in reasons["nan"] and "not found" in reasons["no_obj"] and "empty" in reasons["empty"]

    for r in records:
        assert list(r)[: len(RECORD_FIELDS)] == list(RECORD_FIELDS)
        cat = CATEGORIES[r["category"]]
        assert r["synset"] == cat.synset and r["split"] in ("train", "val", "test")
        assert r["watertight"] is True and r["volume"] > 0 and r["n_faces"] >= 4
        lo, hi = cat.size_range_m
        assert lo <= max(r["extents"]) <= hi + 1e-6, r["id"]
        mesh_file = root / "assets" / "objects" / r["mesh"]
        assert _sha(mesh_file) == r["mesh_sha256"]
        if r["source"] == "shapenet":
            assert r["id"] == f"shapenet/{r['synset']}/{Path(r['source_path']).parents[1].name}"
            assert r["mesh"] == f"shapenet/{r['synset']}/{Path(r['source_path']).parents[1].name}.obj"
            assert r["rng_stream"] == ["object_scale", r["id"]] and r["seed"] == 11
        else:
            assert r["scale"] == 1.0 and r["repair"] == "none" and r["has_uv"] and r["source_path"] is None
            assert r["rng_stream"] == ["objects", r["id"]]
    by_kind = {kinds[r["id"]]: r for r in records if r["source"] == "shapenet"}
    assert by_kind["open_tube"]["repair"] == "voxel_remesh" and not by_kind["open_tube"]["has_uv"]
    assert by_kind["small_hole"]["repair"] == "filled_holes"
    assert by_kind["box_soup"]["repair"] == "cleaned"
    assert by_kind["box_soup"]["volume"] == pytest.approx(np.prod(by_kind["box_soup"]["extents"]), rel=1e-4)
    tex = by_kind["textured_cylinder"]
    assert tex["has_uv"] and (root / "assets" / "objects" / tex["texture"]).is_file()


def test_scale_applies_to_the_original(built, tree) -> None:
    root, _ = built
    lib = ObjectLibrary(root / "manifests" / "objects.jsonl")
    rec = next(r for r in lib.records if tree[1].get(r["id"]) == "box_soup")
    src = np.array([line.split()[1:4] for line in Path(rec["source_path"]).read_text().splitlines()
                    if line.startswith("v ")], dtype=float)
    mesh = lib.load(rec["id"])
    # the written mesh is the original's vertices times `scale` (no translation)
    assert np.allclose(mesh.bounds, rec["scale"] * np.array([src.min(0), src.max(0)]), atol=1e-6)
    assert np.isclose(np.linalg.norm(np.ptp(src, axis=0)), 1.0, atol=1e-5)  # fixture is unit-diagonal


def test_library_loads_what_was_written(built) -> None:
    root, summary = built
    lib = ObjectLibrary(root / "manifests" / "objects.jsonl")
    assert len(lib) == summary.n_objects
    assert set(lib.ids(category="bottle", source="procedural")) == {"procedural/bottle/000000", "procedural/bottle/000001"}
    assert sum(len(lib.ids(split=s)) for s in ("train", "val", "test")) == len(lib)
    for oid in lib.ids():
        rec, mesh = lib.record(oid), lib.load(oid)
        assert mesh.is_watertight and mesh.is_winding_consistent, oid
        assert len(mesh.faces) == rec["n_faces"] and mesh.volume == pytest.approx(rec["volume"], rel=1e-6)
        assert np.allclose(mesh.extents, rec["extents"], atol=1e-6)
        com = np.asarray(rec["center_mass"])
        assert np.linalg.norm(mesh.vertices - com, axis=1).max() == pytest.approx(rec["max_radius"], abs=1e-6)
        if rec["has_uv"]:
            assert mesh.metadata["ft"].shape == mesh.faces.shape and mesh.metadata["vt"].shape[1] == 2
            assert mesh.metadata["vt"].min() >= -1e-6 and mesh.metadata["vt"].max() <= 1 + 1e-6
    proc = lib.load("procedural/can/000000")
    assert proc.metadata["part_ids"].shape == (len(proc.faces),) and proc.metadata["part_names"]
    with pytest.raises(KeyError, match="not in"):
        lib.load("procedural/can/999999")


def test_missing_manifest_says_how_to_build_it(tmp_path: Path) -> None:
    with pytest.raises(ManifestNotFoundError, match=r"objects\.jsonl.*obman-gen assets"):
        ObjectLibrary(tmp_path / "manifests" / "objects.jsonl")


def test_same_seed_gives_identical_bytes_and_resume_reuses(tmp_path: Path, built, tree) -> None:
    root, _ = built
    again = _build(tmp_path, tree[0], per_category=2, cats=SHAPENET_CATS)  # fresh folders
    a = (root / "manifests" / "objects.jsonl").read_bytes()
    assert (tmp_path / "manifests" / "objects.jsonl").read_bytes() == a
    assert (tmp_path / "manifests" / "rejected_objects.jsonl").read_bytes() == \
        (root / "manifests" / "rejected_objects.jsonl").read_bytes()
    assert again.n_reused == 0

    # resume: nothing rebuilt, same bytes; a deleted or corrupted mesh is rebuilt
    lib = ObjectLibrary(tmp_path / "manifests" / "objects.jsonl")
    gone, corrupt = lib.mesh_path("procedural/can/000001"), lib.mesh_path(lib.ids(source="shapenet")[0])
    third = _build(tmp_path, tree[0], per_category=2, cats=SHAPENET_CATS)
    assert third.n_reused == third.n_objects + third.n_rejected
    gone.unlink()
    corrupt.write_text(corrupt.read_text() + "# edited\n")
    fourth = _build(tmp_path, tree[0], per_category=2, cats=SHAPENET_CATS)
    assert fourth.n_reused == third.n_reused - 2
    assert (tmp_path / "manifests" / "objects.jsonl").read_bytes() == a
    assert gone.is_file() and "# edited" not in corrupt.read_text()

    other = _build(tmp_path / "other_seed", None, per_category=2, cats=SHAPENET_CATS, seed=12)
    rec_other = read_manifest(tmp_path / "other_seed" / "manifests" / "objects.jsonl")[1]
    rec_a = {r["id"]: r for r in lib.records}
    assert other.n_objects == 6
    assert all(r["mesh_sha256"] != rec_a[r["id"]]["mesh_sha256"] for r in rec_other)  # new seed, new shapes


def test_splits_are_stable_when_objects_are_added(tmp_path: Path, tree) -> None:
    small = _build(tmp_path / "small", tree[0], per_category=3, cats=PROC_CATS, max_per_category=1)
    large = _build(tmp_path / "large", tree[0], per_category=6, cats=PROC_CATS)
    s = {r["id"]: r["split"] for r in read_manifest(tmp_path / "small" / "manifests" / "objects.jsonl")[1]}
    lg = {r["id"]: r["split"] for r in read_manifest(tmp_path / "large" / "manifests" / "objects.jsonl")[1]}
    assert small.n_objects < large.n_objects and set(s) < set(lg)
    assert all(lg[k] == v for k, v in s.items())
    assert f"shapenet/{BOTTLE}/1a0bottle" in s and f"shapenet/{BOTTLE}/2b0bottle" not in s


def test_assign_split_is_a_deterministic_partition() -> None:
    ids = [f"procedural/bottle/{i:06d}" for i in range(3000)]
    splits = [assign_split(i, 5, (0.7, 0.15, 0.15)) for i in ids]
    # A function of (seed, id) alone: the same splits drawn in another order (no state carried between calls).
    assert splits[::-1] == [assign_split(i, 5, (0.7, 0.15, 0.15)) for i in reversed(ids)]
    counts = {s: splits.count(s) for s in ("train", "val", "test")}
    assert sum(counts.values()) == len(ids)  # every object in exactly one split
    assert abs(counts["train"] / len(ids) - 0.7) < 0.03 and abs(counts["test"] / len(ids) - 0.15) < 0.03
    assert splits != [assign_split(i, 6, (0.7, 0.15, 0.15)) for i in ids]  # the seed matters
    assert {assign_split(i, 5, (1.0, 0.0, 0.0)) for i in ids[:200]} == {"train"}


def test_bad_arguments_are_explained(tmp_path: Path, tree) -> None:
    with pytest.raises(ValueError, match="split_fractions"):
        _build(tmp_path, None, per_category=1, split_fractions=(0.5, 0.5, 0.5))
    with pytest.raises(ValueError, match="unknown object categories"):
        _build(tmp_path, None, per_category=1, cats=("teapot",))
    with pytest.raises(ValueError, match="nothing to build"):
        _build(tmp_path, None, per_category=0)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        _build(tmp_path, tmp_path / "no_shapenet", per_category=0)


def test_damaged_mesh_file_is_a_clear_error_naming_it(tmp_path: Path) -> None:
    """A manifest mesh damaged on disk (a garbled number, a face past the vertex list, an
    infinite vertex) fails with an error that names the file and the fix, not a bare ValueError
    from deep in numpy or a silently wrapped-around index."""
    from obman_gen.objects.library import MeshFileError, read_obj

    good = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    ok = tmp_path / "ok.obj"
    ok.write_text(good)
    v, f, _, _ = read_obj(ok)
    assert v.shape == (4, 3) and f.shape == (4, 3) and f.max() == 3
    for name, text in (("garbled.obj", good.replace("v 1 0 0", "v 1 0 zz")),
                       ("index.obj", good.replace("f 2 3 4", "f 2 3 9")),
                       ("inf.obj", good.replace("v 0 0 1", "v 0 0 inf"))):
        bad = tmp_path / name
        bad.write_text(text)
        with pytest.raises(MeshFileError, match=rf"{name}: not a readable OBJ mesh .*obman-gen assets"):
            read_obj(bad)
