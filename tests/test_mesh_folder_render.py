"""A user's mesh folder goes through every stage for real: a textured GLB (a format ShapeNet never
uses) enters the manifest at its real size, gets a grasp, and renders with its own texture."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import trimesh

pytest.importorskip("bpy")

from tiny_pipeline import render_cfg, tiny_planner  # noqa: E402

from grasp_planner.run import plan_manifest  # noqa: E402
from obman_gen.dataset.layout import sample_paths  # noqa: E402
from obman_gen.dataset.verify import verify_dataset  # noqa: E402
from obman_gen.dataset.writer import read_meta  # noqa: E402
from obman_gen.objects.manifest import build_object_manifest  # noqa: E402
from obman_gen.objects.sources import parse_source  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

GREEN, MAGENTA = (30, 200, 60), (200, 40, 200)  # RGB of the texture's lower and upper half


def _banded_cylinder_glb(path) -> None:
    """A 6 cm x 9 cm cylinder (+y up, metres) whose texture is green below mid-height and magenta
    above, so any side view shows both colours and no flat material colour can pass for it."""
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.09, sections=32)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))  # z-up to y-up
    v = cyl.vertices
    uv = np.stack([(np.arctan2(v[:, 2], v[:, 0]) / (2 * np.pi)) % 1.0, (v[:, 1] - v[:, 1].min()) / np.ptp(v[:, 1])], 1)
    img = np.zeros((64, 64, 3), np.uint8)
    img[32:], img[:32] = GREEN, MAGENTA  # image row 0 is v = 1 (the top)
    from PIL import Image

    cyl.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(img))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(cyl.export(file_type="glb"))


def test_textured_glb_folder_is_planned_and_rendered_with_its_texture(tmp_path, hand_model):
    _banded_cylinder_glb(tmp_path / "meshes" / "cans" / "banded.glb")
    src = parse_source({"path": str(tmp_path / "meshes"), "name": "mine", "units": "m"}, 0)
    man = tmp_path / "manifests"
    build_object_manifest(out_dir=man, mesh_dir=tmp_path / "assets", base_seed=0, per_category=0,
                          mesh_sources=[src], split_fractions=(1.0, 0.0, 0.0), verbose=False)
    rec = json.loads((man / "objects.jsonl").read_text().splitlines()[1])
    assert rec["id"] == "mesh/mine/cans/banded" and rec["category"] == "cans"
    np.testing.assert_allclose(sorted(rec["extents"]), [0.06, 0.06, 0.09], rtol=2e-2)  # real size kept
    summary = plan_manifest(man / "objects.jsonl", man / "grasps", 0, params=tiny_planner(12, 90))
    assert summary.planned == 1 and summary.kept >= 1, summary

    from render.shard import render_shard

    out = tmp_path / "ds"
    # 64 px and 4 samples: enough object pixels to read the texture's two colours
    cfg = render_cfg(man, out, 2, extra=("render.width=64", "render.height=64", "render.cycles_samples=4",
                                         "render.body=false"))
    s = render_shard(cfg, 0, progress=False, in_process=True)
    assert s.rendered == 2 and not s.failed
    rep = verify_dataset(out, hand=hand_model)
    assert rep.ok, rep.problems
    seen_green = seen_magenta = 0
    for i in range(2):
        paths = sample_paths(out, "train", i)
        meta = read_meta(paths["meta"])
        # a free-form category is filed under its own name (no ShapeNet synset to borrow)
        assert meta["class_id"] == "cans" and meta["sample_id"] == "mesh-mine-cans-banded"
        assert (out / meta["obj_path"]).is_file() and meta["obj_path"].startswith("objects/cans/mesh-mine-cans-banded/")
        rgb = cv2.cvtColor(cv2.imread(str(paths["rgb_obj"])), cv2.COLOR_BGR2RGB).astype(np.int32)
        obj = cv2.imread(str(paths["segm"]), 1)[..., 2] == 100
        obj = cv2.erode(obj.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)  # no edge blend
        px = rgb[obj]
        assert len(px) >= 10
        # Hue, not brightness: lighting scales the colours but keeps their order.
        green = (px[:, 1] > px[:, 0] + 20) & (px[:, 1] > px[:, 2] + 20)
        magenta = (px[:, 0] > px[:, 1] + 20) & (px[:, 2] > px[:, 1] + 20)
        assert (green | magenta).mean() > 0.6, px.mean(0)
        seen_green += int(green.sum())
        seen_magenta += int(magenta.sum())
    assert seen_green > 0 and seen_magenta > 0, (seen_green, seen_magenta)
