"""Maintainer command: regenerate the shipped embedded hand and body (``obman-gen hand --rebuild``).

Builds the right hand with the procedural generator, mirrors it into the left hand, builds
the body fitted to that hand, and writes the three files plus ``ASSETS.json`` (version,
sha256s, the machine that built them). Commit the result: users only ever load these files.
A rebuild on another machine is valid but not byte-identical, hence a new version.
"""
from __future__ import annotations

import gzip
import json
import logging
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from obman_gen.assets import ASSET_DIR, BODY_FILE, HAND_FILES, MANIFEST_NAME
from obman_gen.checksums import sha256_bytes
from obman_gen.atomic import write_bytes, write_text

log = logging.getLogger(__name__)
EMBEDDED_SEED = 0


def rebuild_assets(out_dir: str | Path = ASSET_DIR) -> dict[str, Any]:
    """Build and write the embedded hand (both sides) and body under ``out_dir``; return the manifest."""
    from obman_gen.body.body_file import save_body
    from obman_gen.body.build import VERSION as BODY_VERSION, build_embedded_body
    from obman_gen.hand.embedded import build_embedded_hand
    from obman_gen.hand.embedded.build import VERSION as HAND_VERSION
    from obman_gen.hand.mano_pkl import mano_pkl_bytes
    from obman_gen.hand.mirror import mirror_model
    from obman_gen.hand.model import model_from_dict
    from obman_gen.hand.schema import mano_tip_ids

    out = Path(out_dir)
    t0 = time.perf_counter()
    right = build_embedded_hand(seed=EMBEDDED_SEED)
    left = mirror_model(right)
    # The mirror keeps the vertex order; the left keypoints follow manopth's left ids (middle: 445),
    # which refine_tips placed on the same fingertip.
    left["tip_vertex_ids"] = mano_tip_ids("left")
    hands = {"right": right, "left": left}
    files: dict[str, dict[str, Any]] = {}
    for side, data in hands.items():
        content = mano_pkl_bytes(data)
        packed = gzip.compress(content, compresslevel=9, mtime=0)
        write_bytes(out / HAND_FILES[side], packed)
        files[HAND_FILES[side]] = {"sha256": sha256_bytes(packed), "content_sha256": sha256_bytes(content),
                                   "bytes": len(packed), "generator_version": HAND_VERSION,
                                   "vertices": int(len(data["v_template"])), "faces": int(len(data["f"]))}
    log.info("hand built in %.1f s", time.perf_counter() - t0)

    hand = model_from_dict(hands["right"], side="right", source="embedded")
    body = build_embedded_body(seed=EMBEDDED_SEED, hand=hand)
    save_body(out / BODY_FILE, body)
    raw = (out / BODY_FILE).read_bytes()
    files[BODY_FILE] = {"sha256": sha256_bytes(raw), "bytes": len(raw), "generator_version": BODY_VERSION,
                        "vertices": int(len(body.v_template)), "faces": int(len(body.faces))}

    manifest = {
        "version": f"hand-{HAND_VERSION}+body-{BODY_VERSION}",
        "seed": EMBEDDED_SEED,
        "built_on": {"machine": platform.machine(), "processor": platform.processor(),
                     "python": platform.python_version(), "numpy": np.__version__,
                     "date": time.strftime("%Y-%m-%d")},
        "files": files,
    }
    write_text(out / MANIFEST_NAME, json.dumps(manifest, indent=2) + "\n")
    log.info("embedded assets %s written to %s in %.1f s", manifest["version"], out, time.perf_counter() - t0)
    return manifest
