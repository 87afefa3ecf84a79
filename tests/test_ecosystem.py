"""Fitting the ecosystem: the base install (loader + verify without the generators' packages),
the command line's conventions (--version, python -m, -v/-q, --json, fast help, one-line user
errors) and the loader's batching and transform hook."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

import obman_gen
from obman_gen.cli import main
from obman_gen.loader import ObManDataset
from obman_gen.dataset.fabricate import box_mesh, fabricate_dataset
from obman_gen.dataset.writer import write_object_model

ROOT = Path(__file__).resolve().parents[1]

#: The generators' packages, made unimportable as they are in a base-only install.
HIDDEN = ("bpy", "pybullet", "trimesh", "manifold3d", "skimage", "fast_simplification", "rtree", "networkx",
          "matplotlib", "lmdb", "ray", "smplx", "embreex", "mathutils", "rerun")

BLOCKER = f"""
import importlib.abc, sys
HIDDEN = {HIDDEN!r}
class Hide(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in HIDDEN:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
sys.meta_path.insert(0, Hide())
"""


def _run(code: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", BLOCKER + code, *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)


@pytest.fixture(scope="module")
def ds(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("eco") / "ds"
    fabricate_dataset(root, "train", range(3))
    # The second object gets one more vertex (a face split at its centroid): meshes differ in size.
    v, f = box_mesh()
    v = np.vstack([v, v[f[0]].mean(0)])
    f = np.vstack([f[1:], [[f[0][0], f[0][1], 8], [f[0][1], f[0][2], 8], [f[0][2], f[0][0], 8]]])
    shutil.rmtree(root / "objects" / "02876658" / "box001")  # the writer skips an existing model
    write_object_model(root, "02876658", "box001", v * 0.15, f, 0.15)
    return root


def test_base_install_loads_a_dataset_and_verifies_it(ds):
    """With the generators' packages hidden: the Dataset loads, batches meshes, verify runs (--json)."""
    code = """
import json, sys
from obman_gen.loader import ObManDataset
ds = ObManDataset(sys.argv[1], "train", return_obj_mesh=True)
batch = next(iter(ds.loader(batch_size=3)))
from obman_gen.cli import main
rc = main(["verify", sys.argv[1], "--json"])
hidden = [m for m in sys.modules if m.split(".")[0] in HIDDEN]
print(json.dumps({"rc": rc, "n": len(ds), "meshes": len(batch["obj_verts"]), "hidden_loaded": hidden}))
"""
    res = _run(code, str(ds))
    assert res.returncode == 0, res.stderr
    out = res.stdout.strip().splitlines()
    summary = json.loads("\n".join(out[:-1]))  # verify's --json document, then ours
    doc = json.loads(out[-1])
    assert doc == {"rc": 1 if summary["problems"] else 0, "n": 3, "meshes": 3, "hidden_loaded": []}, res.stderr
    assert summary["samples"] == {"train": 3} and summary["total"] == 3
    assert "verify: 3 samples" in res.stderr  # messages go to stderr under --json


@pytest.mark.parametrize("argv, extra", [(["grasps"], "grasps"), (["render"], "render"), (["assets"], "grasps"),
                                         (["train", "x", "y"], "train"), (["launch", "render"], "render"),
                                         (["view", "x", "0"], "view")])
def test_missing_extra_is_one_line_naming_the_install(argv, extra, tmp_path):
    res = _run("import sys; from obman_gen.cli import main; sys.exit(main(sys.argv[1:]))", *argv)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert f"pip install 'obman-gen[{extra}]'" in lines[0]
    assert not (ROOT / "y").exists()


def test_help_imports_nothing_heavy():
    code = """
import sys
from obman_gen.cli import build_parser
p = build_parser()
for cmd in ("verify", "train", "eval", "experiment", "render", "grasps", "launch", "report", "view", "export"):
    try:
        p.parse_args([cmd, "--help"])
    except SystemExit:
        pass
heavy = [m for m in ("torch", "pydantic", "cv2", "scipy", "numpy") if m in sys.modules]
print("HEAVY", heavy)
"""
    res = _run(code)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == "HEAVY []"


def test_render_worker_path_imports_no_builder_packages(tmp_path):
    """What a render worker loads (the renderer's modules and bpy, the hand, the shipped body, the
    embedded photos, a manifest mesh as arrays, a written object model) imports neither trimesh,
    networkx, matplotlib, scikit-image nor torch: their imports were most of a worker's start."""
    pytest.importorskip("bpy")
    code = f"""
import sys
from pathlib import Path
import numpy as np
import render.engine, render.sample
from obman_gen.body.body_file import embedded_body
from obman_gen.backgrounds.sources import EmbeddedPhotos
from obman_gen.dataset.writer import write_object_model
from obman_gen.hand import load_hand_model
from obman_gen.objects.library import read_obj
from obman_gen.geometry.obj_io import write_obj
load_hand_model("right"); embedded_body()
photos = EmbeddedPhotos()
v = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], float)
f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
write_obj(Path({str(tmp_path)!r}) / "m.obj", v, f)
read_obj(Path({str(tmp_path)!r}) / "m.obj")
write_object_model({str(tmp_path)!r}, "c", "s", v, f, 0.1)
heavy = [m for m in ("trimesh", "networkx", "matplotlib", "skimage", "torch") if m in sys.modules]
print("PHOTOS", len(photos.ids("train")) > 0, "HEAVY", heavy)
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == "PHOTOS True HEAVY []"


def test_version_and_python_m():
    res = subprocess.run([sys.executable, "-m", "obman_gen", "--version"], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0 and res.stdout.strip() == f"obman-gen {obman_gen.__version__}"
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and project["project"]["dynamic"] == ["version"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "obman_gen.__version__"}
    assert project["project"]["license"] == "MIT"
    for pkg, patterns in project["tool"]["setuptools"]["package-data"].items():  # no stale patterns
        for pat in patterns:
            assert list((ROOT / pkg).glob(pat)), (pkg, pat)
    assert "py.typed" in project["tool"]["setuptools"]["package-data"]["obman_gen"]


def test_quiet_and_verbose(ds, capsys):
    main(["-q", "verify", str(ds)])
    assert capsys.readouterr().out == ""
    main(["verify", str(ds), "-v"])
    assert "verify: 3 samples" in capsys.readouterr().out


def test_train_on_a_missing_dataset_is_one_line_and_writes_nothing(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", str(tmp_path / "nope"), str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "nope" in err[0]
    assert not run.exists()


def test_loader_collate_and_transform(ds):
    mesh_ds = ObManDataset(ds, "train", return_obj_mesh=True)
    with pytest.raises(RuntimeError):  # why the dataset names its collate: meshes differ in size
        next(iter(DataLoader(mesh_ds, batch_size=3)))
    batch = next(iter(DataLoader(mesh_ds, batch_size=3, collate_fn=mesh_ds.collate_fn)))
    assert len(batch["obj_verts"]) == 3 and batch["image"].shape[0] == 3
    seen = []

    def flip(sample):
        seen.append(sample["index"])
        return {**sample, "image": sample["image"].flip(-1)}

    plain, flipped = ObManDataset(ds, "train"), ObManDataset(ds, "train", transform=flip)
    assert torch.equal(flipped[1]["image"], plain[1]["image"].flip(-1)) and seen == [1]


@pytest.mark.slow
def test_grasps_json_summary_counts_what_was_planned(tmp_path, capsys):
    """``grasps --json`` prints one JSON document whose counts are the run's: the files written,
    the grasps in them, and on a rerun nothing planned, everything resumed."""
    from obman_gen.objects.manifest import build_object_manifest

    man = tmp_path / "manifests"
    build_object_manifest(out_dir=man, mesh_dir=tmp_path / "meshes", base_seed=0, per_category=1,
                          categories=("can", "bottle"), split_fractions=(1.0, 0.0, 0.0), verbose=False)
    sets = [f"--set=paths.manifests_dir={json.dumps(str(man))}", "--set=grasps.n_chains=6",
            "--set=grasps.n_steps=40", "--set=grasps.simulate=false"]
    capsys.readouterr()
    rc = main([*sets, "grasps", "--json"])
    first = json.loads(capsys.readouterr().out)
    files = [json.loads(p.read_text()) for p in sorted((man / "grasps").rglob("*.json")) if p.name != "config.json"]
    files = [d for d in files if "grasps" in d]
    assert rc == (0 if first["failed"] == 0 else 1)
    assert (first["objects"], first["planned"], first["resumed"], first["failed"]) == (2, 2, 0, 0)
    assert first["kept"] == sum(len(d["grasps"]) for d in files) and len(files) == 2
    assert first["objects_with_2"] == sum(len(d["grasps"]) == 2 for d in files)
    assert first["objects_without_grasp"] == sum(len(d["grasps"]) == 0 for d in files)
    assert first["seconds_per_object"] == pytest.approx(first["seconds"] / 2)
    assert main([*sets, "grasps", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert (again["planned"], again["resumed"], again["failed"]) == (0, 2, 0)
