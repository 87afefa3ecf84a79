"""`make demo` (`obman-gen demo`) on a tiny budget writes every file the README's table lists
under its output folder, and the dataset it renders verifies."""
from __future__ import annotations

import json

import cv2
import pytest

pytest.importorskip("bpy")

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

TINY = ("objects.categories=can", "objects.split_fractions=1.0,0.0,0.0", "demo.per_category=1", "demo.jobs=1",
        "demo.render_samples=2", "grasps.n_chains=8", "grasps.n_steps=60", "grasps.simulate=false",
        "render.width=48", "render.height=48", "render.cycles_samples=1", "render.denoise=false",
        "render.min_hand_pixels=12", "render.min_obj_pixels=12")


def test_demo_writes_every_listed_output(tmp_path, hand_model):
    from grasp_planner.grasp_file import grasp_path, read_grasp_file
    from obman_gen.cli import main
    from obman_gen.dataset.verify import verify_dataset
    from obman_gen.objects.library import ObjectLibrary

    root = tmp_path / "demo"
    sets = [f"--set=paths.cache_dir={json.dumps(str(tmp_path / 'cache'))}", *(f"--set={s}" for s in TINY)]
    assert main([*sets, "demo", "--out", str(root)]) == 0
    # The README's table of `data/demo/`: every picture is a decodable, non-blank image.
    for name in ("hand_sheet.png", "objects_sheet.png", "grasps_sheet.png", "contact_zones.png",
                 "samples_sheet.png", "realism_sheet.png"):
        img = cv2.imread(str(root / name))
        assert img is not None and img.shape[0] >= 64 and img.shape[1] >= 64 and img.std() > 5, name
    assert "<html" in (root / "report" / "index.html").read_text().lower()
    lib = ObjectLibrary(root / "manifests" / "objects.jsonl")
    planned = [i for i in lib.ids() if grasp_path(root / "manifests" / "grasps", i).is_file()]
    assert planned and read_grasp_file(grasp_path(root / "manifests" / "grasps", planned[0]))["grasps"]
    assert all(lib.mesh_path(i).is_file() and root.resolve() / "assets" / "objects" in lib.mesh_path(i).resolve().parents
               for i in lib.ids())
    assert sorted(p.name for p in (root / "assets" / "hand_model").iterdir()) == ["EMBEDDED_LEFT.pkl",
                                                                                   "EMBEDDED_RIGHT.pkl"]
    assert "render" in (root / "config.resolved.toml").read_text()
    rep = verify_dataset(root / "obman", hand=hand_model)
    assert rep.ok, rep.problems
    assert rep.samples == {"train": 2}
