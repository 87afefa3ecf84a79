"""Damaged or unusable inputs: one line on stderr naming the file and the fix, exit 2, no
traceback, and nothing written (no render plan, no dataset card, no empty manifest)."""
from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import pytest

from grasp_planner.grasp_file import GraspFileDamaged, grasp_path, hand_record, read_grasp_file, write_grasp_file
from obman_gen.cli import main
from obman_gen.objects.library import ObjectLibrary
from obman_gen.objects.manifest import build_object_manifest

TINY = ("render.width=48", "render.height=48", "render.cycles_samples=1", "render.denoise=false", "render.n_train=1",
        "render.n_val=0", "render.n_test=0", "render.shard_size=1", "render.max_attempts=1", "render.body=false")


def _sets(*items: str) -> list[str]:
    return [a for it in items for a in ("--set", it)]


def _path_sets(man: Path, out: Path, extra=()) -> list[str]:
    return _sets(f"paths.manifests_dir={json.dumps(str(man))}", f"paths.out_dir={json.dumps(str(out))}", *TINY, *extra)


def _one_error_line(err: str, *needles: str) -> None:
    """stderr ends with exactly one ``error: ...`` line (progress bars may come before it)."""
    assert "Traceback" not in err, err
    lines = err.replace("\r", "\n").splitlines()
    assert lines and lines[-1].startswith("error: ") and sum(x.startswith("error: ") for x in lines) == 1, err
    for n in needles:
        assert n in lines[-1], (n, err)


@pytest.fixture(scope="module")
def objects(tmp_path_factory) -> Path:
    """Two procedural cans, both in train (no grasps)."""
    root = tmp_path_factory.mktemp("objs")
    build_object_manifest(out_dir=root / "manifests", mesh_dir=root / "meshes", base_seed=0, per_category=2,
                          categories=("can",), split_fractions=(1.0, 0.0, 0.0), verbose=False)
    return root / "manifests"


@pytest.fixture
def man(objects, tmp_path, hand_model) -> Path:
    """A copy of the manifest whose first object has a well-formed grasp file (the second: none)."""
    import shutil

    man = tmp_path / "manifests"
    shutil.copytree(objects, man)
    (man / "objects.jsonl").write_text((objects / "objects.jsonl").read_text().replace(
        '"mesh_dir": "../meshes"', f'"mesh_dir": {json.dumps(str(objects.parent / "meshes"))}'))
    lib = ObjectLibrary(man / "objects.jsonl")
    oid = lib.ids()[0]
    write_grasp_file(grasp_path(man / "grasps", oid), {
        "object_id": oid, "object_cat": "can", "object_scale": 1.0,
        "object_mesh": {"path": lib.record(oid)["mesh"], "sha256": lib.record(oid)["mesh_sha256"]},
        "hand": hand_record(hand_model),
        "grasps": [{"mano_pose": [0.0] * 48, "mano_trans": [0.0, 0.0, 0.0], "epsilon": 0.01}]})
    return man


def _damage(man: Path, content: bytes) -> tuple[str, Path]:
    """Give the second object a grasp file holding ``content``; returns its id and path."""
    oid = ObjectLibrary(man / "objects.jsonl").ids()[1]
    p = grasp_path(man / "grasps", oid)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(content)
    return oid, p


@pytest.mark.parametrize("content", [b'{"format": "obman-gen grasps v1", "object_id": "x", "gra', b"[1,2]",
                                     b'{"format": "obman-gen grasps v1", "hand": {}, "object_mesh": {}, '
                                     b'"grasps": [{"mano_pose": [0, 1]}]}'],
                         ids=["truncated", "a-list", "short-pose"])
def test_damaged_grasp_file_stops_render_before_anything_is_written(man, tmp_path, capsys, content):
    oid, p = _damage(man, content)
    out = tmp_path / "ds"
    assert main(_path_sets(man, out) + ["render", "--in-process"]) == 2
    _one_error_line(capsys.readouterr().err, str(p), f"obman-gen grasps --object {oid}")
    assert not out.exists() and not (man / "render_plan.json").exists()


def test_damaged_grasp_file_is_named_by_the_reader(tmp_path):
    p = tmp_path / "grasps" / "procedural" / "can" / "000001.json"
    p.parent.mkdir(parents=True)
    p.write_text("[1,2]")
    with pytest.raises(GraspFileDamaged, match=r"000001\.json.*grasps --object procedural/can/000001"):
        read_grasp_file(p)


def test_launch_render_refuses_a_damaged_grasp_file(man, tmp_path):
    from obman_gen.config import load_config
    from obman_gen.launch import launch

    oid, p = _damage(man, b'{"format": "obman-gen gra')
    out = tmp_path / "ds"
    cfg = load_config(None, [a for a in _path_sets(man, out) if a != "--set"])
    with pytest.raises(GraspFileDamaged, match=str(p)):
        launch(cfg, "render", "local", jobs=1, progress=False)
    assert not out.exists() and not (man / "render_plan.json").exists()


@pytest.mark.parametrize("kind", ["empty", "corrupt"])
def test_bad_lsun_database_is_named_before_anything_is_written(man, tmp_path, capsys, kind):
    import lmdb

    db = tmp_path / "lsun" / "bedroom_train_lmdb"
    db.mkdir(parents=True)
    if kind == "empty":
        lmdb.open(str(db), map_size=1 << 20).close()
    else:
        (db / "data.mdb").write_bytes(os.urandom(50_000))
    out = tmp_path / "ds"
    rc = main(_path_sets(man, out, (f"paths.lsun_root={json.dumps(str(tmp_path / 'lsun'))}",)) + ["render", "--in-process"])
    assert rc == 2
    _one_error_line(capsys.readouterr().err, str(db), "paths.lsun_root")
    assert not out.exists() and not (man / "render_plan.json").exists()


def test_random_bytes_as_mano_file(tmp_path, capsys):
    mano = tmp_path / "mano"
    mano.mkdir()
    for side in ("RIGHT", "LEFT"):
        (mano / f"MANO_{side}.pkl").write_bytes(os.urandom(4000))
    assert main(_sets(f"paths.mano_dir={json.dumps(str(mano))}") + ["hand", "--out", str(tmp_path / "hand")]) == 2
    _one_error_line(capsys.readouterr().err, "MANO_RIGHT.pkl")


def _broken_shapenet(root: Path) -> Path:
    from obman_gen.objects.categories import CATEGORIES

    for k in range(2):
        d = root / CATEGORIES["can"].synset / f"model{k}" / "models"
        d.mkdir(parents=True)
        (d / "model_normalized.obj").write_text("this is not an obj file\n")
    return root


def test_assets_fails_when_every_object_is_rejected(tmp_path, capsys):
    sn = _broken_shapenet(tmp_path / "ShapeNetCore.v2")
    man = tmp_path / "manifests"
    sets = _sets(f"paths.shapenet_root={json.dumps(str(sn))}", f"paths.manifests_dir={json.dumps(str(man))}",
                 f"paths.assets_dir={json.dumps(str(tmp_path / 'assets'))}", "objects.per_category=0",
                 "objects.categories=can")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # trimesh chatter on the broken meshes
        assert main(sets + ["assets"]) == 2
    _one_error_line(capsys.readouterr().err, "no usable objects", "rejected_objects.jsonl")
    assert not (man / "objects.jsonl").exists()
    assert len((man / "rejected_objects.jsonl").read_text().splitlines()) == 2


def test_shapenet_root_without_synsets_is_one_line(tmp_path, capsys):
    (tmp_path / "empty_root").mkdir()
    sets = _sets(f"paths.shapenet_root={json.dumps(str(tmp_path / 'empty_root'))}", "objects.per_category=0",
                 f"paths.manifests_dir={json.dumps(str(tmp_path / 'manifests'))}",
                 f"paths.assets_dir={json.dumps(str(tmp_path / 'assets'))}")
    assert main(sets + ["assets"]) == 2
    _one_error_line(capsys.readouterr().err, "empty_root", "none of the requested synsets")
    assert not (tmp_path / "manifests" / "objects.jsonl").exists()


def test_unknown_object_id_for_grasps_is_one_line(man, capsys):
    assert main(_sets(f"paths.manifests_dir={json.dumps(str(man))}") + ["grasps", "--object", "procedural/can/999"]) == 2
    _one_error_line(capsys.readouterr().err, "procedural/can/999", "objects.jsonl")
