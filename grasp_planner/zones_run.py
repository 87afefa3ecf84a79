"""``obman-gen contact-zones``: contact zones over all kept grasps of a manifest, plus a picture."""
from __future__ import annotations

from pathlib import Path

import logging
import numpy as np

from grasp_planner.contact_zones import vertex_contact_share, write_contact_zones, zones_from_share
from grasp_planner.grasp_file import check_compatible, grasp_path, read_grasp_file
from grasp_planner.object_field import ObjectField
from obman_gen.hand.model import load_hand_model
from obman_gen.objects.library import ObjectLibrary

log = logging.getLogger(__name__)


def compute_contact_zones(cfg, manifests_dir: Path, picture_dir: Path | None = None,
                          radius: float = 0.003, threshold: float = 0.08) -> dict:
    model = load_hand_model(cfg.hand.side, mano_dir=cfg.paths.mano_dir or None)
    lib = ObjectLibrary(manifests_dir / "objects.jsonl")

    def grasps():
        for oid in lib.ids():
            p = grasp_path(manifests_dir / "grasps", oid)
            if not p.is_file():
                continue
            doc = read_grasp_file(p)
            check_compatible(doc, model, lib.record(oid)["mesh_sha256"], p)
            if not doc["grasps"]:
                continue
            fld = ObjectField.build(lib.load(oid))
            for g in doc["grasps"]:
                yield np.asarray(g["mano_pose"]), np.asarray(g["mano_trans"]), fld

    share, n = vertex_contact_share(model, grasps(), radius)
    if n == 0:
        raise RuntimeError(f"no grasps under {manifests_dir / 'grasps'}; run `obman-gen grasps` first")
    zones = zones_from_share(model, share, threshold)
    doc = write_contact_zones(manifests_dir / "contact_zones.json", model, share, n, zones, radius, threshold)
    from obman_gen.viz.sheets import contact_zones_sheet

    pic = contact_zones_sheet(model, share, zones, (picture_dir or manifests_dir) / "contact_zones.png")
    log.info(f"contact zones: {len(zones)} zones ({', '.join(z['name'] for z in doc['zones'])}) over {n} grasps; "
             f"wrote {manifests_dir / 'contact_zones.json'} and {pic}")
    return doc
