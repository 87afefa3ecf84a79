"""Pictures of planned grasps: ``grasps_sheet.png`` (each kept grasp from two views)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from grasp_planner.grasp_file import grasp_path, read_grasp_file
from obman_gen.hand.model import HandModel
from obman_gen.objects.library import ObjectLibrary
from obman_gen.viz.sheets import grasps_sheet


def write_grasps_sheet(model: HandModel, manifests_dir: Path, out_path: Path, max_objects: int = 16) -> Path:
    """Sheet of the kept grasps of up to ``max_objects`` objects (round-robin over categories)."""
    lib = ObjectLibrary(manifests_dir / "objects.jsonl")
    by_cat: dict[str, list[str]] = {}
    for oid in lib.ids():
        if grasp_path(manifests_dir / "grasps", oid).is_file():
            by_cat.setdefault(lib.record(oid)["category"], []).append(oid)
    chosen: list[str] = []
    while len(chosen) < max_objects and any(by_cat.values()):
        for cat in sorted(by_cat):
            if by_cat[cat] and len(chosen) < max_objects:
                chosen.append(by_cat[cat].pop(0))
    items = []
    for oid in chosen:
        doc = read_grasp_file(grasp_path(manifests_dir / "grasps", oid))
        if not doc["grasps"]:
            continue
        hands = [model.forward(pose=np.asarray(g["mano_pose"])[None], trans=np.asarray(g["mano_trans"])[None]).verts[0]
                 for g in doc["grasps"]]
        items.append((f"{doc['object_cat']} {oid.split('/')[-1]}", lib.load(oid), hands))
    return grasps_sheet(items, model.faces, out_path)

