"""The render loop's visibility filter on real renders: ObMan's default thresholds scaled to a
small image, the early hand check (HO only), resampling with the next attempt's seed, the
rejected attempts recorded, and giving up after ``max_attempts``."""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

pytest.importorskip("bpy")

from tiny_pipeline import shard_cfg as _cfg  # noqa: E402

from obman_gen.dataset.layout import sample_paths  # noqa: E402
from obman_gen.dataset.writer import read_meta  # noqa: E402
from obman_gen.hand.schema import ROOT_KEYPOINT  # noqa: E402
from obman_gen.seeding import derive_seed  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

SIZE = 64
SCALE = (SIZE / 256) ** 2  # ObMan's pixel thresholds are stated at 256x256: they scale with the area
MIN_PIX = math.ceil(100 * SCALE)  # the defaults (render.min_hand_pixels = min_obj_pixels = 100)


def _spied(cfg):
    """A real SampleRenderer whose engine calls are logged (views per call), not replaced."""
    from render.sample import SampleRenderer

    r = SampleRenderer(cfg, "train")
    calls: list[tuple[str, ...]] = []
    real = r.engine.render

    def render(scene, views, **kw):
        calls.append(tuple(views))
        return real(scene, views=views, **kw)

    r.engine.render = render
    return r, calls


def _size_cfg(planned, out, extra=()):
    return _cfg(planned, out, n=4, extra=(f"render.width={SIZE}", f"render.height={SIZE}",
                                           f"render.min_hand_pixels={MIN_PIX}", f"render.min_obj_pixels={MIN_PIX}",
                                           *extra))


def test_default_thresholds_filter_and_resample(planned, tmp_path):
    out = tmp_path / "ds"
    cfg = _size_cfg(planned, out)
    assert cfg.render.min_obj_visibility == 0.4  # the default, scale-free
    r, calls = _spied(cfg)
    try:
        n_resampled = n_raster = 0
        for i in range(4):
            calls.clear()
            info = r.render_index(i)
            meta = read_meta(sample_paths(out, "train", i)["meta"])
            rej = meta["rejected_attempts"]
            # Attempts are tried in order; the kept one is the next after the last rejection.
            assert [x["attempt"] for x in rej] == list(range(info["attempt"])) == list(range(meta["attempt"]))
            assert meta["seed"] == derive_seed(cfg.seed, "render/train", i, meta["attempt"])
            n_resampled += bool(rej)
            # Early hand check: an attempt rejected for its hand rendered HO alone; one rejected by
            # the object checks rendered HO and O; the kept one HO, O, H. (A body covering the camera
            # is rejected before any render, and so is one the rasterised pre-pass rejects.)
            want = []
            for x in rej:
                assert x["by"] in ("sampler", "raster", "cycles")
                if x["by"] == "cycles":
                    want += {"hand_pixels": [("HO",)], "obj_pixels": [("HO",), ("O",)],
                             "obj_occluded": [("HO",), ("O",)]}[x["reason"]]
                n_raster += x["by"] == "raster"
            assert calls == want + [("HO",), ("O",), ("H",)], (rej, calls)
            # The kept sample passes the thresholds, counted from its own segmentation file.
            segm = cv2.imread(str(sample_paths(out, "train", i)["segm"]))
            n_hand = int(np.isin(segm[..., 0], (21, 22, 23, 24)).sum())
            n_obj, n_obj_ho = int((segm[..., 2] == 100).sum()), int((segm[..., 0] == 100).sum())
            assert n_hand == meta["hand_pixels"] >= MIN_PIX
            assert n_obj == meta["obj_pixels"] >= MIN_PIX
            assert meta["obj_visibility_ratio"] == pytest.approx(n_obj_ho / n_obj) and n_obj_ho / n_obj >= 0.4
            # With the body holding it, the hand root (middle MCP) is on the optical axis at 0.5-0.8 m.
            root = np.asarray(meta["coords_3d"][ROOT_KEYPOINT], np.float64)
            assert np.abs(root[:2]).max() < 1e-5 and 0.5 <= -root[2] <= 0.8, root
            assert -root[2] == pytest.approx(meta["z"], abs=1e-5)
            np.testing.assert_allclose(meta["coords_2d"][ROOT_KEYPOINT], [SIZE / 2, SIZE / 2], atol=1e-3)
            assert meta.get("body_pose") is not None  # the body was rendered
        assert n_resampled >= 1, "no sample was resampled: the loop's rejection path went untested"
        assert n_raster >= 1, "the pre-pass rejected nothing: its path went untested"
    finally:
        r.close()


@pytest.mark.parametrize("prepass", [False, True])
def test_gives_up_after_max_attempts_with_the_early_check(planned, tmp_path, prepass):
    from render.sample import RejectedAll

    out = tmp_path / "ds"
    cfg = _size_cfg(planned, out, extra=(f"render.min_hand_pixels={SIZE * SIZE + 1}", "render.max_attempts=3",
                                         "render.body=false", f"render.prepass={str(prepass).lower()}"))
    r, calls = _spied(cfg)  # no body: every attempt reaches the pre-pass or the renderer
    try:
        with pytest.raises(RejectedAll, match="all 3 attempts rejected"):
            r.render_index(0)
    finally:
        r.close()
    # Without the pre-pass, one HO render per attempt, never O or H (the early check); with it,
    # no render at all: more hand pixels than the image has is a clear failure.
    assert calls == ([] if prepass else [("HO",)] * 3), calls
    assert not sample_paths(out, "train", 0)["meta"].exists()


def test_prepass_keeps_the_same_attempts_and_files(planned, tmp_path):
    """The same seed gives the same dataset with the pre-pass and prefetching on (the shard runner
    samples the next index while Cycles renders) and both off (one index after the other): kept
    attempts, rejection reasons, meta and label files; only where each rejection was decided differs."""
    from obman_gen.dataset.card import load_or_create_plan
    from render.sample import SampleRenderer
    from render.shard import prepare_dataset_dir, render_shard

    off = tmp_path / "ds_off"
    cfg = _size_cfg(planned, off, extra=("render.prepass=false",))
    prepare_dataset_dir(cfg, off, load_or_create_plan(cfg))
    r = SampleRenderer(cfg, "train")
    try:
        infos = [r.render_index(i) for i in range(4)]  # no prefetch
    finally:
        r.close()
    assert not any(x["by"] == "raster" for info in infos for x in info["rejected"])
    on = tmp_path / "ds_on"
    s_on = render_shard(_size_cfg(planned, on), 0, progress=False, in_process=True)
    assert s_on.rendered == 4 and not s_on.failed
    assert s_on.rejected_by.get("raster", 0) >= 1, s_on
    assert s_on.rejected_attempts == sum(len(info["rejected"]) for info in infos)
    for i in range(4):
        a, b = read_meta(sample_paths(off, "train", i)["meta"]), read_meta(sample_paths(on, "train", i)["meta"])
        ra, rb = a.pop("rejected_attempts"), b.pop("rejected_attempts")
        assert [(x["attempt"], x["reason"]) for x in ra] == [(x["attempt"], x["reason"]) for x in rb]
        assert a.keys() == b.keys() and a["attempt"] == b["attempt"] and a["seed"] == b["seed"]
        for k in a:
            assert np.array_equal(np.asarray(a[k]), np.asarray(b[k])), (i, k)
        for key in ("segm", "depth"):
            assert sample_paths(off, "train", i)[key].read_bytes() == sample_paths(on, "train", i)[key].read_bytes()
    import json

    rec = json.loads((on / "shards" / "shard_0000.json").read_text())
    assert rec["rejections_by"].get("raster", 0) == s_on.rejected_by["raster"]


def test_shard_reports_a_sample_that_gives_up(planned, tmp_path):
    """Through the shard runner: the sample is reported as failed, the shard left incomplete."""
    import json

    from render.shard import render_shard

    out = tmp_path / "ds"
    cfg = _cfg(planned, out, n=1, extra=(f"render.min_obj_pixels={48 * 48 + 1}", "render.max_attempts=2",
                                         "render.body=false"))
    s = render_shard(cfg, 0, progress=False, in_process=True)
    assert s.rendered == 0 and s.failed == [0]
    failed = json.loads((out / "shards" / "shard_0000.failed.json").read_text())
    assert "all 2 attempts rejected (obj_pixels, obj_pixels" in json.dumps(failed)
    assert not (out / "shards" / "shard_0000.json").exists()


def test_scene_rotation_is_uniform_and_the_hand_root_on_the_axis(planned, tmp_path):
    """The sampler (no render): the scene's rotation is uniform over SO(3) -- its mean matrix is 0
    (a rotation about fixed axes, or none, is not) and the hand root sits on the optical axis at
    0.5-0.8 m, with the depth spread over that range."""
    from obman_gen.seeding import derive_rng
    from render.sample import SampleRenderer

    cfg = _cfg(planned, tmp_path / "ds", n=1, extra=("render.body=false", "render.texture_size=32"))
    r = SampleRenderer(cfg, "train")
    try:
        n = 100
        Rs, zs = [], []
        for k in range(n):
            s = r.sampler.sample(derive_rng(0, "rotation-test", k), k)
            T = np.asarray(s.obj_transform, np.float64)
            R = T[:3, :3]
            np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-6)
            root = np.asarray(s.hand_keypoints[ROOT_KEYPOINT], np.float64)
            assert np.abs(root[:2]).max() < 1e-6 and 0.5 <= -root[2] <= 0.8, root
            Rs.append(R)
            zs.append(-root[2])
    finally:
        r.close()
    # Haar measure: every entry has mean 0 and variance 1/3, so the mean of n is 0 within ~5 sd.
    assert np.abs(np.mean(Rs, axis=0)).max() < 5 * np.sqrt(1 / 3 / n), np.mean(Rs, axis=0)
    # and the rotation angle's cosine has mean -1/2 (trace R = 1 + 2 cos angle has mean 0).
    cos = (np.trace(np.asarray(Rs), axis1=1, axis2=2) - 1) / 2
    assert abs(cos.mean() + 0.5) < 5 * cos.std() / np.sqrt(n)
    assert min(zs) < 0.55 and max(zs) > 0.75  # the depth spans 0.5-0.8 m
