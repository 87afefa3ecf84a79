"""``verify`` and the dataset-level files on damaged datasets: every bad file named, the run carried
on; the card describes what was rendered; thresholds that hold at every resolution.

Datasets are fabricated (``obman_gen.dataset.fabricate``: ObMan layout without Blender) under
dataset-level files written by the shard runner's own preparation step.
"""
from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from obman_gen.config import load_config
from obman_gen.dataset.fabricate import fabricate_dataset
from obman_gen.dataset.layout import sample_paths
from obman_gen.dataset.verify import verify_dataset
from obman_gen.dataset.writer import read_meta
from obman_gen.dataset.plan import plan_from_config, shards_of
from render.shard import prepare_dataset_dir


def _cfg(out: Path, size: int = 64, n: int = 3, shard_size: int | None = None, extra: tuple[str, ...] = ()):
    return load_config(None, [
        f"paths.out_dir={json.dumps(str(out))}", f"paths.manifests_dir={json.dumps(str(out.parent / 'manifests'))}",
        f"render.n_train={n}", "render.n_val=0", "render.n_test=0", f"render.shard_size={shard_size or n}",
        f"render.width={size}", f"render.height={size}", "render.min_hand_pixels=12", "render.min_obj_pixels=12",
        "render.min_obj_visibility=0.05", *extra])  # fabricated hands hide most of the box


def _dataset(tmp_path: Path, size: int = 64, n: int = 3, name: str = "ds", ids=None) -> Path:
    out = tmp_path / name
    cfg = _cfg(out, size, n)
    prepare_dataset_dir(cfg, out, plan_from_config(cfg))
    fabricate_dataset(out, ids=range(n) if ids is None else ids, size=size)
    return out


def _problems(out: Path) -> str:
    rep = verify_dataset(out)
    return "\n".join(rep.problems)


def test_fabricated_dataset_is_valid(tmp_path):
    out = _dataset(tmp_path)
    rep = verify_dataset(out)
    assert rep.ok, rep.problems
    assert rep.samples == {"train": 3}


def test_truncated_and_damaged_jpegs_are_named(tmp_path):
    """libjpeg only warns on these (cv2.imread returns a grey-filled image)."""
    out = _dataset(tmp_path)
    rgb1 = sample_paths(out, "train", 1)["rgb"]
    data = rgb1.read_bytes()
    rgb1.write_bytes(data[: len(data) * 2 // 3])
    assert cv2.imread(str(rgb1)) is not None  # the premise: the plain decoder lets it through
    hand2 = sample_paths(out, "train", 2)["rgb_hand"]
    data = bytearray(hand2.read_bytes())
    sos = data.index(b"\xff\xda")
    data[sos + 40: sos + 42] = b"\xff\xc1"  # a stray marker inside the entropy-coded data
    hand2.write_bytes(bytes(data))
    msgs = _problems(out)
    assert "train/rgb/00000001.jpg" in msgs and "truncated" in msgs
    assert "train/rgb_hand/00000002.jpg" in msgs and "damaged" in msgs
    assert "00000000" not in msgs


def test_undecodable_image_is_named(tmp_path):
    out = _dataset(tmp_path)
    segm = sample_paths(out, "train", 0)["segm"]
    segm.write_bytes(b"\x89PNG not really")
    msgs = _problems(out)
    assert f"{segm}: not a PNG" in msgs


def test_corrupt_exr_is_named_and_the_other_samples_checked(tmp_path):
    out = _dataset(tmp_path)
    exr = sample_paths(out, "train", 0)["depth_exr"]
    exr.write_bytes(exr.read_bytes()[:40])
    p2 = sample_paths(out, "train", 2)["meta"]
    meta = read_meta(p2)
    meta["coords_2d"] = meta["coords_2d"] + 3.0
    p2.write_bytes(pickle.dumps(meta, protocol=2))
    msgs = _problems(out)  # raised on a damaged EXR
    assert f"{exr}" in msgs
    assert "train/00000002: coords_2d differs" in msgs


def test_stray_file_in_meta_is_named(tmp_path):
    out = _dataset(tmp_path)
    meta_dir = out / "train" / "meta"
    shutil.copy(meta_dir / "00000001.pkl", meta_dir / "00000003 (copy).pkl")
    (meta_dir / "notes.txt").write_text("x")
    rep = verify_dataset(out)  # raised ValueError on int('00000003 (copy)')
    msgs = "\n".join(rep.problems)
    assert "train/meta/00000003 (copy).pkl: not a sample" in msgs and "train/meta/notes.txt" in msgs
    assert rep.samples == {"train": 3}


@pytest.mark.parametrize("content", ["{", '{"split": "train"}', '["not", "a", "record"]'])
def test_corrupt_shard_record_is_named(tmp_path, content):
    out = _dataset(tmp_path)
    (out / "shards").mkdir(exist_ok=True)
    (out / "shards" / "shard_0000.json").write_text(content)
    p1 = sample_paths(out, "train", 1)["rgb_obj"]
    p1.write_bytes(b"")
    msgs = _problems(out)
    assert "shards/shard_0000.json: unreadable completion record" in msgs
    assert "train/rgb_obj/00000001.jpg" in msgs


def test_completion_record_checksums_every_file(tmp_path):
    """Damage that decodes cleanly (zeroed bytes inside a JPEG) still shows against the record."""
    from render.shard import ShardSummary, write_completion_record

    out = _dataset(tmp_path)
    cfg = _cfg(out)
    plan = plan_from_config(cfg)
    write_completion_record(out, shards_of(plan)[0], plan, ShardSummary(0, "train", 3, 3, 0, 0, [], 1.0, 1.0))
    assert verify_dataset(out).ok
    rgb = sample_paths(out, "train", 1)["rgb"]
    data = bytearray(rgb.read_bytes())
    data[len(data) // 2: len(data) // 2 + 64] = bytes(64)
    rgb.write_bytes(bytes(data))
    msgs = _problems(out)
    assert "train/rgb/00000001.jpg of sample train/00000001 missing or changed since the shard completed" in msgs


def test_sample_of_another_resolution_is_refused(tmp_path):
    """A 96 px sample in an 80 px dataset."""
    out = _dataset(tmp_path, size=80, n=2)
    other = _dataset(tmp_path, size=96, n=3, name="other")
    for p_src, p_dst in zip(sample_paths(other, "train", 2).values(), sample_paths(out, "train", 2).values()):
        p_dst.write_bytes(p_src.read_bytes())
    assert verify_dataset(other).ok
    msgs = _problems(out)
    assert "train/00000002: 96x96 images in a 80x80 dataset" in msgs
    assert "00000000" not in msgs and "00000001" not in msgs


def _add_thin_rod(out: Path, index: int) -> None:
    """Give the sample's object a rod thinner than a pixel that leaves its silhouette along a row
    boundary: it covers no pixel centre, so a correct render shows none of it; the sample stays valid."""
    p = sample_paths(out, "train", index)
    meta = read_meta(p["meta"])
    o = cv2.imread(str(p["segm"]))[..., 2] == 100
    rows = [r for r in range(1, o.shape[0]) if o[r].any() and o[r - 1].any()]
    v0 = rows[len(rows) // 2]  # the boundary between pixel rows v0-1 and v0 (edge convention)
    right = max(np.flatnonzero(o[v0]).max(), np.flatnonzero(o[v0 - 1]).max())
    A = np.asarray(meta["affine_transform"], np.float64)
    K = np.asarray(meta["cam_intr"], np.float64)
    z = -A[2, 3]
    pts = []
    for u in np.linspace(right + 1.0, right + 2.9, 24):
        for dv in (-0.1, 0.1):
            ray = np.linalg.solve(K, [u, v0 + dv, 1.0]) * z
            pts.append(ray * np.array([1.0, -1.0, -1.0]))
    rod = (np.asarray(pts) - A[:3, 3]) @ np.linalg.inv(A[:3, :3]).T
    pkl = out / Path(meta["obj_path"]).with_suffix(".pkl")
    model = pickle.loads(pkl.read_bytes())
    n0 = len(model["vertices"])
    faces = [[n0 + k, n0 + k + 1, n0 + k + 2] for k in range(0, len(rod) - 2, 2)]
    model["vertices"] = np.concatenate([model["vertices"], rod.astype(np.float32)])
    model["faces"] = np.concatenate([model["faces"], np.asarray(faces, np.int32)])
    pkl.write_bytes(pickle.dumps(model, protocol=2))


def test_object_projection_tolerance_scales_with_resolution(tmp_path):
    """A valid 64x64 sample whose object has a sub-pixel part passes; a wrong transform still fails."""
    out = _dataset(tmp_path, size=64, n=2, ids=[0, 1])
    assert verify_dataset(out).ok
    _add_thin_rod(out, 0)
    rep = verify_dataset(out)
    assert rep.ok, rep.problems  # failed: "only 39% of the object model ... projects"
    p1 = sample_paths(out, "train", 1)["meta"]
    meta = read_meta(p1)
    meta["affine_transform"][:3, 3] += np.array([0.03, 0.0, 0.0], np.float32)  # 3 cm off
    p1.write_bytes(pickle.dumps(meta, protocol=2))
    msgs = _problems(out)
    assert "train/00000001: only" in msgs and "projects onto the object's pixels" in msgs


def test_damaged_hand_model_files_are_named(tmp_path):
    out = _dataset(tmp_path)
    files = sorted(p for p in (out / "hand_model").iterdir() if p.is_file())
    assert files
    files[0].write_bytes(files[0].read_bytes()[:1000])  # half written (a full disk)
    msgs = _problems(out)
    assert f"{files[0]}" in msgs
    for f in files:
        f.unlink()  # the folder left empty
    msgs = _problems(out)
    assert all(f"{f}" in msgs for f in files)


def test_missing_card_is_a_problem(tmp_path):
    out = _dataset(tmp_path)
    (out / "dataset_card.json").unlink()
    assert "dataset_card.json: missing" in _problems(out)


def test_rerun_after_a_failed_start_describes_what_it_renders(tmp_path):
    """The first run (unusable thresholds) rendered nothing; the fixed rerun's card and config win."""
    out = tmp_path / "ds"
    bad = _cfg(out, extra=("render.min_hand_pixels=5000",))
    prepare_dataset_dir(bad, out, plan_from_config(bad))
    good = _cfg(out)
    prepare_dataset_dir(good, out, plan_from_config(good))
    fabricate_dataset(out, ids=range(3), size=64)  # what the fixed run renders
    rep = verify_dataset(out)
    assert rep.ok, rep.problems  # flagged "hand pixels < 5000" on every valid sample
    card = json.loads((out / "dataset_card.json").read_text())
    assert card["settings"]["render"]["min_hand_pixels"] == 12


def test_shard_with_other_settings_is_refused_before_rendering(tmp_path):
    """A shard at 96 px into an 80 px dataset stops before anything is rendered or written."""
    from render.shard import render_shard

    out = tmp_path / "ds"
    cfg80 = _cfg(out, size=80, n=4, shard_size=2)
    prepare_dataset_dir(cfg80, out, plan_from_config(cfg80))
    fabricate_dataset(out, ids=range(2), size=80)  # shard 0, rendered at 80 px
    card_before = (out / "dataset_card.json").read_bytes()
    cfg96 = _cfg(out, size=96, n=4, shard_size=2)
    with pytest.raises(Exception, match=r"render\.height: 80 -> 96; render\.width: 80 -> 96"):
        render_shard(cfg96, 1, progress=False, in_process=True)
    assert (out / "dataset_card.json").read_bytes() == card_before
    assert not sample_paths(out, "train", 2)["meta"].exists()


def test_next_run_restores_damaged_dataset_files(tmp_path):
    """Samples exist, a hand file was left half written: the next shard's preparation rewrites it."""
    out = _dataset(tmp_path)
    files = {p: p.read_bytes() for p in (out / "hand_model").iterdir() if p.is_file()}
    victim = sorted(files)[-1]
    victim.write_bytes(files[victim][:1000])
    cfg = _cfg(out)
    prepare_dataset_dir(cfg, out, plan_from_config(cfg))  # skipped the export: the folder existed
    assert victim.read_bytes() == files[victim]
    rep = verify_dataset(out)
    assert rep.ok, rep.problems


def test_a_dataset_from_before_the_render_cost_keys_resumes_with_their_old_values(tmp_path):
    """A card written before render.crop_views, sampling_pattern, denoise_quality and aux_samples
    existed (none of them in its settings): the defaults, which render differently, are refused,
    naming the keys; the values that render as before resume it."""
    from obman_gen.dataset.card import AS_BEFORE
    from render.shard import render_shard

    out = tmp_path / "ds"
    cfg = _cfg(out, n=4, shard_size=2)
    prepare_dataset_dir(cfg, out, plan_from_config(cfg))
    fabricate_dataset(out, ids=range(2), size=64)
    card = json.loads((out / "dataset_card.json").read_text())
    for k in ("crop_views", "sampling_pattern", "denoise_quality", "aux_samples"):
        card["settings"]["render"].pop(k, None)
    card.pop("content_sha256")  # cards of then had no seal
    (out / "dataset_card.json").write_text(json.dumps(card))
    with pytest.raises(Exception, match=r"render\.crop_views: '<unset>' -> True; render\.sampling_pattern"):
        render_shard(cfg, 1, progress=False, in_process=True)
    old = _cfg(out, n=4, shard_size=2, extra=("render.crop_views=false", 'render.sampling_pattern="tabulated_sobol"'))
    prepare_dataset_dir(old, out, plan_from_config(old))  # no difference: resumes
    assert AS_BEFORE["crop_views"] is False and AS_BEFORE["sampling_pattern"] == "tabulated_sobol"
