"""The shipped embedded hand and body: files match ASSETS.json, damage is refused, the body file
round-trips without pickle, and what the loaders hand out is the shipped content."""
from __future__ import annotations

import gzip
import hashlib
import json
import shutil

import numpy as np
import pytest

from obman_gen.assets import ASSET_DIR, BODY_FILE, HAND_FILES, MANIFEST_NAME, AssetError, asset_manifest, shipped_bytes
from obman_gen.body.body_file import BodyFileError, embedded_body, load_body, save_body


def test_shipped_files_match_the_manifest():
    manifest = json.loads((ASSET_DIR / MANIFEST_NAME).read_text())
    assert set(manifest["files"]) == set(HAND_FILES.values()) | {BODY_FILE}
    for name, entry in manifest["files"].items():
        raw = (ASSET_DIR / name).read_bytes()
        assert hashlib.sha256(raw).hexdigest() == entry["sha256"], name
        if name.endswith(".gz"):
            assert hashlib.sha256(gzip.decompress(raw)).hexdigest() == entry["content_sha256"], name


def test_loaded_hand_is_the_shipped_content(hand_model, left_hand_model):
    files = asset_manifest()["files"]
    assert hand_model.source == "embedded"
    assert hand_model.sha256 == files[HAND_FILES["right"]]["content_sha256"]
    assert left_hand_model.sha256 == files[HAND_FILES["left"]]["content_sha256"]
    assert hand_model.n_verts == files[HAND_FILES["right"]]["vertices"]


def test_a_damaged_shipped_file_is_refused(tmp_path):
    copy = tmp_path / "assets"
    shutil.copytree(ASSET_DIR, copy, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    target = copy / HAND_FILES["right"]
    data = bytearray(target.read_bytes())
    data[len(data) // 2] ^= 0xFF
    target.write_bytes(bytes(data))
    with pytest.raises(AssetError, match=r"EMBEDDED_RIGHT\.pkl\.gz: sha256 does not match"):
        shipped_bytes(HAND_FILES["right"], copy)
    (copy / BODY_FILE).unlink()
    with pytest.raises(AssetError, match="EMBEDDED_BODY.npz: embedded asset missing"):
        shipped_bytes(BODY_FILE, copy)


def test_body_file_round_trips_without_pickle(tmp_path):
    body = embedded_body()
    save_body(tmp_path / "b.npz", body)
    again = load_body(tmp_path / "b.npz")
    for name in ("v_template", "faces", "weights", "face_labels", "vt", "ft", "face_region", "face_garment"):
        np.testing.assert_array_equal(getattr(again, name), getattr(body, name), err_msg=name)
    assert again.joint_names == body.joint_names and again.uv_layout == body.uv_layout
    np.testing.assert_array_equal(again.extras["garment_fields"], body.extras["garment_fields"])
    assert again.extras["wrist_profile"]["x_seam"] == body.extras["wrist_profile"]["x_seam"]
    # A body file holding an object array (which only pickle can load) is refused, naming the file.
    z = dict(np.load(tmp_path / "b.npz", allow_pickle=False))
    z["a000"] = np.array([{"x": 1}], dtype=object)
    np.savez(tmp_path / "evil.npz", **z)
    with pytest.raises(BodyFileError, match="evil.npz"):
        load_body(tmp_path / "evil.npz")
