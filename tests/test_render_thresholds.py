"""Every render threshold and every per-sample difference, pinned (issue 23).

Fast tests (no Blender) run :class:`render.sample.SampleRenderer`'s own attempt and camera loops
(seeding, budgets, the pre-pass) through :class:`_NoBlender`, a subclass whose sampler is built as
the renderer builds it and which has no engine; where a loop needs the visibility filter's verdict
on a Cycles render, a scripted verdict stands in (:meth:`_NoBlender._filtered`) and the test claims
nothing about rendering. The slow tests render tiny real frames (``tiny_pipeline.TINY_RENDER``) and
check, against those, that the bpy-free double draws the very scenes the renderer renders.

What is pinned:
* different sample indices (and attempts, and views, and view attempts) draw different scenes:
  global rotation, hand-root depth, grasp/object, background, SH lighting, textures, camera; one
  index draws the same scene, and writes the same bytes, whenever and wherever it is rendered;
* the visibility filter (``render.min_hand_pixels`` 100, ``min_obj_pixels`` 100,
  ``min_obj_visibility`` 0.4) at threshold - 1 / threshold, on label images and on real renders
  (the renderer's own counts as thresholds), with the reasons and counts recorded;
* the pre-pass margins (:class:`render.prepass.Margin`): a near miss goes to Cycles, a clear failure
  is rejected, and no margin-rejected prediction could have passed the real filter;
* ``render.max_attempts``: exactly N attempts (sampler calls, filter calls), N - 1 not enough;
* ``render.z_min`` / ``z_max``: the hand root on the optical axis within the range, a zero-width
  range giving exactly its depth;
* the body-at-the-camera distance and the rasteriser's near plane (the engine's clip start).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from obman_gen.config import RenderConfig
from obman_gen.hand.schema import ROOT_KEYPOINT
from obman_gen.scene import Camera, MaterialSpec, MeshSpec, SceneDescription
from obman_gen.seeding import derive_seed
from render.filters import Visibility, hand_pixels, visibility
from render.prepass import Margin, clear_rejection, predict
from render.sample import RejectedAll, SampleRenderer
from tiny_pipeline import render_cfg

SIZE = 48  # TINY_RENDER's image side
# DESIGN.md §6's segmentation labels (written out: the contract, not the code's constants)
LEFT_HAND, RIGHT_HAND, LEFT_FINGERS, RIGHT_FINGERS, OBJECT = 21, 22, 23, 24, 100
STAGE = "render/train"


def _cfg(planned, out: Path, n: int = 8, shard_size: int | None = None, extra: tuple[str, ...] = ()):
    return render_cfg(planned / "manifests", out, n_train=n, shard_size=shard_size, extra=extra)


class _NoEngine:
    """An engine that renders nothing (the scripted ``_filtered`` below stands in for Cycles)."""

    def close(self) -> None:
        pass


class _NoBlender(SampleRenderer):
    """SampleRenderer without Blender: its sampler built as ``SampleRenderer.__init__`` builds it,
    no engine. ``sampled``: the seed of every sampler call, in order. ``_filtered`` gives the
    verdicts in ``script`` (one per call, None = passes; an empty script passes), recording the
    scenes it was given; ``_write`` records what would be written."""

    def __init__(self, cfg, split: str = "train"):
        super().__init__(cfg, split, engine=_NoEngine())
        self.sampled: list[int] = []
        real = self.sampler.sample

        def counted(rng, seed):
            self.sampled.append(seed)
            return real(rng, seed)

        self.sampler.sample = counted
        self.script: list[str | None] = []
        self.filtered: list[SceneDescription] = []
        self.writes: list[dict] = []

    def _filtered(self, scene, with_h=True, before_h=None):
        self.filtered.append(scene)
        reason = self.script.pop(0) if self.script else None
        return {}, Visibility(0, 0, 0, 0.0), reason, 0.0, None

    def _write(self, index, attempt, seed, s, views, vis, rejected, pending):
        self.writes.append({"index": index, "attempt": attempt, "seed": seed, "s": s, "rejected": list(rejected)})

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


@pytest.fixture(scope="module")
def planned(planned_objects):
    return planned_objects


def _digest(x, h) -> None:
    """Feed everything a sampled scene holds into the hash ``h`` (unknown types refused)."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        h.update(type(x).__name__.encode())
        for f in dataclasses.fields(x):
            h.update(f.name.encode())
            _digest(getattr(x, f.name), h)
    elif isinstance(x, dict):
        for k in sorted(x, key=repr):
            h.update(repr(k).encode())
            _digest(x[k], h)
    elif isinstance(x, (list, tuple)):
        h.update(f"{type(x).__name__}{len(x)}".encode())
        for v in x:
            _digest(v, h)
    elif isinstance(x, np.ndarray):
        h.update(f"{x.dtype}{x.shape}".encode())
        h.update(np.ascontiguousarray(x).tobytes())
    elif x is None or isinstance(x, (bool, int, float, str, np.generic)):
        h.update(repr(x).encode())
    else:
        raise TypeError(f"cannot fingerprint {type(x)}")


def _fingerprint(s) -> str:
    h = hashlib.sha256()
    _digest(s, h)
    return h.hexdigest()


def _mesh(s, role: str) -> MeshSpec:
    return next(m for m in s.scene.meshes if m.role == role)


def _first_scene(r: _NoBlender, index: int):
    """The first attempt of ``index`` the sampler gave a scene (a body at the camera rejects some)."""
    for p in r._prepare_until_pass(index):
        if p.scene is not None:
            return p
    raise AssertionError(f"index {index}: no attempt in {r.cfg.render.max_attempts} gave a scene")


# -- 1. samples differ, reruns are identical ---------------------------------------------------------


def test_sample_indices_draw_different_scenes_and_an_index_always_the_same(planned, tmp_path):
    """Eight indices of one shard, each through SampleRenderer._prepare (the renderer's derivation
    ``derive_rng(seed, "render/<split>", index, attempt)``): every continuous draw differs between
    every two indices, every discrete one takes more than one value; index 5 drawn again by a fresh
    renderer (cold caches, after none of the others) is the same scene, bit for bit."""
    cfg = _cfg(planned, tmp_path / "ds", extra=("render.prepass=false",))
    r = _NoBlender(cfg)
    got = {i: _first_scene(r, i) for i in range(8)}
    for i, p in got.items():
        assert p.seed == derive_seed(cfg.seed, STAGE, i, p.attempt)  # the seed recorded in the meta
        assert p.scene.scene.seed == p.seed % 2**31  # Cycles' seed
    scenes = [p.scene for p in got.values()]
    ann = [s.annotations for s in scenes]

    def n_distinct(values) -> int:
        return len({_fingerprint(v) for v in values})

    # continuous draws: all eight differ
    assert n_distinct([s.obj_transform[:3, :3] for s in scenes]) == 8  # global rotation
    assert len({a["z"] for a in ann}) == 8  # hand-root depth
    assert n_distinct([a["sh_coeffs"] for a in ann]) == 8  # lighting
    assert n_distinct([_mesh(s, "hand").materials for s in scenes]) == 8  # skin tone
    assert n_distinct([_mesh(s, "object").materials for s in scenes]) == 8  # object colours / texture
    assert n_distinct([_mesh(s, "body").vertices for s in scenes]) == 8  # the body's pose
    # discrete draws: more than one value over eight indices
    assert len({(a["object_id"], a["grasp_index"]) for a in ann}) > 1  # grasp / object
    assert n_distinct([s.scene.background for s in scenes]) > 1  # background image
    assert len({a["hand_texture"] for a in ann}) > 1  # skin texture
    assert len({json.dumps(a["body_meta"]["body_tex"], sort_keys=True) for a in ann}) > 1  # clothing

    again = _NoBlender(cfg)
    p5 = again._prepare(5, got[5].attempt)
    assert p5.seed == got[5].seed and _fingerprint(p5.scene) == _fingerprint(got[5].scene)
    assert _fingerprint(got[4].scene) != _fingerprint(got[5].scene)


def test_attempts_of_one_index_draw_different_scenes(planned, tmp_path):
    """A rejected attempt is replaced by a new draw: attempts 0..5 of one index all differ (and
    differ from the same attempts of another index)."""
    r = _NoBlender(_cfg(planned, tmp_path / "ds", extra=("render.body=false", "render.prepass=false")))
    a = [r._prepare(3, k).scene for k in range(6)]
    b = [r._prepare(4, k).scene for k in range(6)]
    assert all(s is not None for s in a + b)  # no body, no pre-pass: nothing rejects
    for key in (lambda s: s.obj_transform, lambda s: s.annotations["z"], lambda s: s.annotations["sh_coeffs"]):
        assert len({_fingerprint(key(s)) for s in a + b}) == 12


def test_views_and_view_attempts_draw_different_cameras(planned, tmp_path):
    """``render.views_per_scene`` = 3: indices 0-2 are views of scene 0, 3-5 of scene 1. Each view's
    first camera attempt is scripted to fail the filter, its second to pass: the two attempts'
    cameras differ, the views' cameras differ, and the same view of two scenes moves its camera
    differently; the scene (grasp, hand articulation, attempt, seed) is the one of view 0, the hand
    root on the optical axis at a depth in [z_min, z_max]."""
    z_min, z_max = 0.55, 0.65
    cfg = _cfg(planned, tmp_path / "ds", n=6, extra=("render.views_per_scene=3", "render.body=false",
                                                       f"render.z_min={z_min}", f"render.z_max={z_max}"))
    r = _NoBlender(cfg)
    tried: dict[int, list[np.ndarray]] = {}  # index -> hand vertices of each camera attempt
    for i in range(6):
        r.script = [None] if i % 3 == 0 else ["obj_occluded", None]
        n0 = len(r.filtered)
        r.begin_index(i)
        tried[i] = [_mesh_vertices(sc, "hand") for sc in r.filtered[n0:]]
    w = {x["index"]: x for x in r.writes}
    assert sorted(w) == list(range(6))
    for i in range(6):
        s, s0 = w[i]["s"], w[3 * (i // 3)]["s"]
        if i % 3:
            assert len(tried[i]) == 2 and not np.allclose(tried[i][0], tried[i][1])  # attempts differ
            assert w[i]["rejected"] == [{"attempt": 0, "reason": "obj_occluded", "by": "cycles"}]
        # the same scene: grasp, articulation, scene attempt and seed
        assert (w[i]["attempt"], w[i]["seed"]) == (w[3 * (i // 3)]["attempt"], w[3 * (i // 3)]["seed"])
        a, a0 = s.annotations, s0.annotations
        assert (a["object_id"], a["grasp_index"]) == (a0["object_id"], a0["grasp_index"])
        np.testing.assert_allclose(a["hand_pose_cam"][3:], a0["hand_pose_cam"][3:])
        root = s.hand_keypoints[ROOT_KEYPOINT]
        assert np.abs(root[:2]).max() < 1e-9 and -root[2] == pytest.approx(a["z"], abs=1e-12)
        assert z_min - 1e-12 <= a["z"] <= z_max + 1e-12
    # cameras: world_to_cam of the six views all differ ...
    assert len({_fingerprint(np.round(w[i]["s"].obj_transform, 9)) for i in range(6)}) == 6
    # ... and so do the camera moves (rotation about the root, new depth) of view v of scenes 0 and 1
    turn = lambda i: w[i]["s"].obj_transform[:3, :3] @ w[3 * (i // 3)]["s"].obj_transform[:3, :3].T  # noqa: E731
    for v in (1, 2):
        assert not np.allclose(turn(v), turn(3 + v), atol=1e-6)
        assert w[v]["s"].annotations["z"] != pytest.approx(w[3 + v]["s"].annotations["z"], abs=1e-9)


def test_a_later_view_finds_its_scene_the_same_way_fresh_or_resumed(planned, tmp_path):
    """View 1 of scene 1 (index 4, three views a scene): by a worker that rendered the scene's first
    view, and by a fresh one that finds the first view's meta on disk (a resumed shard) and samples
    the scene again from the attempt it names -- the same scene, the same camera."""
    import pickle

    from obman_gen.dataset.layout import sample_paths

    cfg = _cfg(planned, tmp_path / "ds", n=6, extra=("render.views_per_scene=3", "render.body=false",
                                                       "render.prepass=false"))
    r = _NoBlender(cfg)
    r.script = ["hand_pixels", None, None]  # scene 1 kept at attempt 1; view 1's first camera passes
    r.begin_index(3)
    r.begin_index(4)
    meta = sample_paths(cfg.paths.out_dir, "train", 3)["meta"]
    meta.parent.mkdir(parents=True)
    meta.write_bytes(pickle.dumps({"attempt": 1}, protocol=2))  # what the resumed worker reads of view 0
    resumed = _NoBlender(cfg)
    resumed.begin_index(4)
    assert [seed for seed in resumed.sampled] == [derive_seed(cfg.seed, STAGE, 1, 1)]  # that attempt, only
    a, b = r.writes[-1], resumed.writes[-1]
    assert a["index"] == b["index"] == 4 and a["attempt"] == b["attempt"] == 1 and a["seed"] == b["seed"]
    assert _fingerprint(a["s"]) == _fingerprint(b["s"])


def _mesh_vertices(scene: SceneDescription, role: str) -> np.ndarray:
    return np.asarray(next(m for m in scene.meshes if m.role == role).vertices)


# -- 2. the visibility filter and the pre-pass margins ------------------------------------------------


def _labels(n_hand: int, n_obj: int, n_body: int = 0, side: int = 64) -> np.ndarray:
    """A label image with exactly ``n_hand`` hand pixels (all four hand labels), ``n_obj`` object
    pixels and ``n_body`` body pixels (labels 1-20), the rest background."""
    flat = np.zeros(side * side, np.uint8)
    hand = np.resize([RIGHT_HAND, RIGHT_FINGERS, LEFT_HAND, LEFT_FINGERS], n_hand)
    body = np.resize(np.arange(1, 21), n_body)
    vals = np.concatenate([hand, np.full(n_obj, OBJECT), body]).astype(np.uint8)
    assert len(vals) <= flat.size
    flat[:len(vals)] = vals
    return np.random.default_rng(len(vals)).permutation(flat).reshape(side, side)


def _reason(ho: np.ndarray, o: np.ndarray, r: RenderConfig) -> str | None:
    return visibility(ho, o).reject_reason(r.min_hand_pixels, r.min_obj_pixels, r.min_obj_visibility)


def test_visibility_filter_at_each_threshold():
    """ObMan's thresholds (DESIGN.md §6) as the config's defaults, each at threshold - 1 and at the
    threshold, counted from label images: hand labels 21-24 count as hand, body labels never."""
    r = RenderConfig()
    assert (r.min_hand_pixels, r.min_obj_pixels, r.min_obj_visibility) == (100, 100, 0.4)
    o = _labels(0, 250)  # the object alone: 250 pixels
    # hand pixels: 99 + body parts -> rejected; 100 -> passes (100 of 250 object pixels visible: 0.4)
    v = visibility(_labels(99, 100, n_body=400), o)
    assert (v.hand_pixels, v.obj_pixels_o, v.obj_pixels_ho, v.ratio) == (99, 250, 100, 0.4)
    assert hand_pixels(_labels(99, 100, n_body=400)) == 99  # the early (HO-only) check counts the same
    assert _reason(_labels(99, 100, n_body=400), o, r) == "hand_pixels"
    assert _reason(_labels(100, 100), o, r) is None
    # object pixels in O: 99 -> rejected, 100 -> passes (all visible in HO)
    assert _reason(_labels(100, 99), _labels(0, 99), r) == "obj_pixels"
    assert _reason(_labels(100, 100), _labels(0, 100), r) is None
    # visible share: 99/250 = 0.396 and 399/1000 -> rejected; 100/250 and 400/1000 = 0.4 -> passes
    assert _reason(_labels(100, 99), o, r) == "obj_occluded"
    assert _reason(_labels(100, 399), _labels(0, 1000), r) == "obj_occluded"
    assert _reason(_labels(100, 400), _labels(0, 1000), r) is None
    # the order: hand first, then object pixels, then the share
    assert _reason(_labels(99, 0), _labels(0, 99), r) == "hand_pixels"
    assert _reason(_labels(100, 0), _labels(0, 99), r) == "obj_pixels"
    # no object at all: no pixels, share 0
    v = visibility(_labels(100, 0), _labels(0, 0))
    assert (v.obj_pixels_o, v.ratio) == (0, 0.0) and v.reject_reason(100, 0, 0.4) == "obj_occluded"
    # thresholds at 0 pass everything
    assert v.reject_reason(0, 0, 0.0) is None


def test_prepass_margins_at_their_boundaries():
    """:class:`Margin`: 2 % of a pixel threshold but at least 2 pixels, 0.01 of the share. A prediction
    is rejected only below threshold - margin; from there to threshold + margin Cycles decides; a
    test passed by less than the margin leaves the later tests to Cycles too."""
    m = Margin()
    assert (m.pixels_frac, m.pixels_min, m.ratio) == (0.02, 2, 0.01)
    assert [m.pixels(t) for t in (12, 100, 150, 1000)] == [2, 2, 3.0, 20.0]
    vis = lambda h, o, r: Visibility(h, o, int(o * r), r)  # noqa: E731
    cr = lambda v, t=100: clear_rejection(v, t, t, 0.4)  # noqa: E731
    # hand pixels at threshold 100 (margin 2): 97 rejected, 98 to Cycles; passed by 1 leaves a failing
    # object test to Cycles, by 2 lets it reject
    assert cr(vis(97, 500, 0.9)) == "hand_pixels" and cr(vis(98, 500, 0.9)) is None
    assert cr(vis(101, 0, 0.0)) is None and cr(vis(102, 0, 0.0)) == "obj_pixels"
    # object pixels likewise
    assert cr(vis(500, 97, 0.9)) == "obj_pixels" and cr(vis(500, 98, 0.9)) is None
    assert cr(vis(500, 101, 0.0)) is None and cr(vis(500, 102, 0.0)) == "obj_occluded"
    # the share at 0.4 (margin 0.01)
    assert cr(vis(500, 500, 0.3899)) == "obj_occluded" and cr(vis(500, 500, 0.3901)) is None
    assert cr(vis(500, 500, 0.4)) is None and cr(vis(500, 500, 1.0)) is None
    # threshold 1000: the margin is 20 pixels
    assert cr(vis(979, 5000, 0.9), 1000) == "hand_pixels" and cr(vis(980, 5000, 0.9), 1000) is None
    assert cr(vis(1019, 0, 0.0), 1000) is None and cr(vis(1020, 0, 0.0), 1000) == "obj_pixels"
    # a prediction the filter passes is never rejected
    assert cr(vis(100, 100, 0.4)) is None


@pytest.mark.parametrize("t_pix", [12, 100, 1000])
def test_prepass_rejects_only_what_cycles_would_reject_within_the_margin(t_pix):
    """What the margins guarantee: when the pre-pass rejects a prediction for a reason, every true
    count within the margin of it (each value off by up to its margin) is rejected by the real filter
    for that same reason, so the pre-pass never changes the attempt kept nor the reason recorded."""
    m, t_ratio = Margin(), 0.4
    mp = m.pixels(t_pix)
    pix = np.unique(np.rint(np.r_[np.linspace(t_pix - 3 * mp, t_pix + 3 * mp, 25), 0, 2 * t_pix + 5])).astype(int)
    pix = pix[pix >= 0]
    ratios = np.round(np.r_[np.linspace(t_ratio - 0.03, t_ratio + 0.03, 25), 0.0, 1.0], 6)
    d_pix = np.unique(np.rint(np.linspace(-mp, mp, 5))).astype(int)
    d_ratio = np.linspace(-m.ratio, m.ratio, 5)
    n_rejected = 0
    for h in pix:
        for o in pix:
            for q in ratios:
                reason = clear_rejection(Visibility(int(h), int(o), 0, float(q)), t_pix, t_pix, t_ratio)
                if reason is None:
                    continue
                n_rejected += 1
                for dh in d_pix:
                    for do in d_pix:
                        for dq in d_ratio:
                            true = Visibility(max(int(h + dh), 0), max(int(o + do), 0), 0, float(q + dq))
                            assert true.reject_reason(t_pix, t_pix, t_ratio) == reason, (h, o, q, dh, do, dq)
    assert n_rejected > 100  # the grid reaches every rejection


def test_prepare_sends_a_near_miss_to_cycles_and_rejects_a_clear_failure(planned, tmp_path):
    """SampleRenderer._prepare on a real sampled scene, its rasterised counts P as the reference: a
    threshold just above P (within the margin) leaves the attempt to Cycles, one far above rejects
    it in the pre-pass, for each test with the configured thresholds; with ``render.prepass`` off
    nothing is rejected there."""
    def renderer(**thr):
        t = {"min_hand_pixels": 0, "min_obj_pixels": 0, "min_obj_visibility": 0.0, **thr}
        return _NoBlender(_cfg(planned, tmp_path / "ds", extra=("render.body=false",
                                                                 *(f"render.{k}={v!r}" for k, v in t.items()))))

    r = renderer()
    for attempt in range(20):  # an attempt with hand and object in view, the object partly hidden
        p = r._prepare(0, attempt)
        P = predict(p.scene.scene)
        if P.hand_pixels >= 20 and P.obj_pixels_o >= 20 and 0.1 < P.ratio < 0.9:
            break
    else:
        raise AssertionError("no attempt with a partly hidden object in 20")
    H, O, q = P.hand_pixels, P.obj_pixels_o, P.ratio

    def outcome(**thr):
        r.cfg = renderer(**thr).cfg  # the same sampler, the thresholds of this config
        return r._prepare(0, attempt).rejection

    assert outcome() is None
    assert outcome(min_hand_pixels=H + 1) is None  # a near miss: Cycles decides
    assert outcome(min_hand_pixels=2 * H + 10) == {"attempt": attempt, "reason": "hand_pixels", "by": "raster"}
    assert outcome(min_obj_pixels=O + 1) is None
    assert outcome(min_obj_pixels=2 * O + 10) == {"attempt": attempt, "reason": "obj_pixels", "by": "raster"}
    assert outcome(min_obj_visibility=q + 0.005) is None
    assert outcome(min_obj_visibility=q + 0.05) == {"attempt": attempt, "reason": "obj_occluded", "by": "raster"}
    r.cfg = _cfg(planned, tmp_path / "ds", extra=("render.body=false", "render.prepass=false",
                                                   f"render.min_hand_pixels={SIZE * SIZE + 1}"))
    assert r._prepare(0, attempt).rejection is None


# -- 3. render.max_attempts ---------------------------------------------------------------------------


def test_max_attempts_is_the_exact_budget_of_a_scene(planned, tmp_path):
    """Attempts are sampled once each, in order, up to exactly ``max_attempts``: all rejected by the
    pre-pass -> RejectedAll after N sampler calls and no filter call; k attempts failing the filter
    -> max_attempts = k gives up after k filter calls, k + 1 keeps attempt k with the k rejections
    recorded; with the next index prepared ahead (prefetch) none is sampled twice."""
    seeds = {derive_seed(0, STAGE, i, a): (i, a) for i in range(4) for a in range(8)}
    cfg = lambda *x: _cfg(planned, tmp_path / "ds", extra=("render.body=false", *x))  # noqa: E731
    r = _NoBlender(cfg("render.max_attempts=4", f"render.min_hand_pixels={SIZE * SIZE + 1}"))
    with pytest.raises(RejectedAll, match="all 4 attempts rejected"):
        r.begin_index(0)
    assert [seeds[s] for s in r.sampled] == [(0, 0), (0, 1), (0, 2), (0, 3)] and not r.filtered

    r = _NoBlender(cfg("render.max_attempts=3", "render.prepass=false"))
    r.script = ["hand_pixels", "obj_pixels", "obj_occluded"]
    with pytest.raises(RejectedAll, match=r"all 3 attempts rejected \(hand_pixels, obj_pixels, obj_occluded"):
        r.begin_index(1)
    assert [seeds[s] for s in r.sampled] == [(1, 0), (1, 1), (1, 2)] and len(r.filtered) == 3 and not r.writes

    r = _NoBlender(cfg("render.max_attempts=4", "render.prepass=false"))
    r.script = [None]
    try:
        r.begin_index(0, prefetch=1)  # index 1's first attempt is prepared while index 0 "renders"
        r.script = ["hand_pixels", "obj_pixels", "obj_occluded"]
        info = r.begin_index(1).result()
    finally:
        r.close()
    assert [seeds[s] for s in r.sampled] == [(0, 0), (1, 0), (1, 1), (1, 2), (1, 3)]
    assert info["attempt"] == 3 and len(r.filtered) == 1 + 4
    assert info["rejected"] == [{"attempt": 0, "reason": "hand_pixels", "by": "cycles"},
                                {"attempt": 1, "reason": "obj_pixels", "by": "cycles"},
                                {"attempt": 2, "reason": "obj_occluded", "by": "cycles"}]
    assert [(x["index"], x["attempt"], x["seed"]) for x in r.writes] == [
        (0, 0, derive_seed(0, STAGE, 0, 0)), (1, 3, derive_seed(0, STAGE, 1, 3))]
    assert r.writes[1]["rejected"] == info["rejected"]


def test_max_attempts_is_the_exact_budget_of_a_view(planned, tmp_path):
    """A later view resamples its camera up to exactly ``max_attempts`` times; the budget is the
    view's own (the scene's search does not use it up)."""
    cfg = lambda n: _cfg(planned, tmp_path / "ds", n=3, extra=(  # noqa: E731
        "render.views_per_scene=3", "render.body=false", "render.prepass=false", f"render.max_attempts={n}"))
    r = _NoBlender(cfg(3))
    r.script = ["hand_pixels", "hand_pixels", None]  # the scene: attempt 2
    r.begin_index(0)
    assert r.writes[-1]["attempt"] == 2
    r.script = ["obj_pixels"] * 3
    n0 = len(r.filtered)
    with pytest.raises(RejectedAll, match=r"view 1 of scene 0\): all 3 camera attempts rejected"):
        r.begin_index(1)
    assert len(r.filtered) - n0 == 3
    r.script = ["obj_pixels", "obj_pixels", None]
    n0 = len(r.filtered)
    r.begin_index(2)
    assert len(r.filtered) - n0 == 3
    w = r.writes[-1]
    assert w["index"] == 2 and w["attempt"] == 2  # the scene's attempt, not the camera's
    assert [x["attempt"] for x in w["rejected"]] == [0, 1]
    r.cfg = cfg(2)
    r.script = ["obj_pixels", "obj_pixels", None]
    with pytest.raises(RejectedAll, match="all 2 camera attempts"):
        r.begin_index(2)


# -- 4. render.z_min / z_max ---------------------------------------------------------------------------


@pytest.mark.parametrize("z_range,body", [((0.6, 0.6), True), ((0.6, 0.6), False), ((0.3, 0.35), False),
                                          ((0.5, 0.8), False)])
def test_hand_root_on_the_optical_axis_within_the_depth_range(planned, tmp_path, z_range, body):
    """The hand root (ROOT_KEYPOINT, the middle-finger MCP) at (0, 0, -z), z in [z_min, z_max] and
    recorded as ``z``; a zero-width range gives exactly its depth; the default range is spanned."""
    z_min, z_max = z_range
    r = _NoBlender(_cfg(planned, tmp_path / "ds", extra=(f"render.z_min={z_min}", f"render.z_max={z_max}",
                                                          f"render.body={str(body).lower()}", "render.prepass=false")))
    n = 6 if body else 40
    zs = []
    for i in range(n):
        s = _first_scene(r, i).scene
        root = np.asarray(s.hand_keypoints[ROOT_KEYPOINT], np.float64)
        assert np.abs(root[:2]).max() < 1e-9, root
        z = s.annotations["z"]  # the drawn depth, exactly in the range; the root's to rounding
        assert z_min <= z <= z_max and -root[2] == pytest.approx(z, abs=1e-12)
        # the root projects onto the principal point
        np.testing.assert_allclose(r.camera.project(root[None])[0], [SIZE / 2, SIZE / 2], atol=1e-6)
        zs.append(-root[2])
    if z_min == z_max:
        np.testing.assert_allclose(zs, z_min, rtol=0, atol=1e-12)
    else:
        span = z_max - z_min
        assert min(zs) < z_min + 0.1 * span and max(zs) > z_max - 0.1 * span


# -- 5. other numeric thresholds ------------------------------------------------------------------------


def test_body_at_the_camera_boundary():
    """A body vertex 0.1 m in front of the camera plane is allowed, one nearer rejects the attempt."""
    from obman_gen.body import covers_camera

    far = np.array([[0.0, 0.0, -0.7], [0.1, 0.2, -0.5]])
    assert covers_camera(np.vstack([far, [0.3, 0.0, -0.1]])) is False
    assert covers_camera(np.vstack([far, [0.3, 0.0, -0.0999]])) is True


def test_raster_near_plane_is_the_engines_clip_start():
    """The pre-pass draws what Cycles draws: a triangle at exactly the near distance (0.01 m, the
    engine camera's clip_start) is culled, one just beyond it drawn; screen_box agrees."""
    from render import raster

    assert raster.NEAR == 0.01
    cam = Camera(width=32, height=32, focal=40.0, cx=16.0, cy=16.0)
    tri = lambda d: np.array([[-0.2 * d, -0.2 * d, -d], [0.2 * d, -0.2 * d, -d], [0.0, 0.2 * d, -d]])  # noqa: E731
    f = np.array([[0, 1, 2]])
    for d, drawn in ((0.01, False), (0.0101, True), (0.5, True)):
        [(labels, depth)] = raster.rasterize([tri(d)], [f], [np.array([7])], cam)
        assert bool((labels == 7).sum() > 20) == drawn, d
        mesh = MeshSpec("m", "object", tri(d), f, [MaterialSpec("m", label=7)])
        assert (raster.screen_box([mesh], cam) is not None) is drawn, d
    assert predict(SceneDescription(meshes=[MeshSpec("o", "object", tri(0.01), f, [MaterialSpec("m")])],
                                    camera=cam)) == Visibility(0, 0, 0, 0.0)


# -- real renders (tiny frames) ---------------------------------------------------------------------------

Z_RANGE = ("render.z_min=0.52", "render.z_max=0.78")  # not the default: the renderer must pass it on


def _shard(cfg, shard: int = 0):
    from render.shard import render_shard

    return render_shard(cfg, shard, progress=False, in_process=True)


def _meta(out: Path, i: int) -> dict:
    from obman_gen.dataset.layout import sample_paths
    from obman_gen.dataset.writer import read_meta

    return read_meta(sample_paths(out, "train", i)["meta"])


def _files(out: Path, i: int) -> dict[str, bytes]:
    from obman_gen.dataset.layout import sample_paths

    return {k: p.read_bytes() for k, p in sample_paths(out, "train", i).items() if p.is_file()}


def _failures(out: Path, shard: int) -> dict[int, tuple[int, list[str]]]:
    """{index: (attempts, their last reasons)} from the shard's failure record."""
    rec = json.loads((out / "shards" / f"shard_{shard:04d}.failed.json").read_text())
    got = {}
    for k, text in rec.items():
        m = re.search(r"all (\d+) attempts rejected \(([^)]*) \.\.\.\)", text)
        assert m, text
        got[int(k)] = (int(m.group(1)), m.group(2).split(", "))
    return got


@pytest.fixture(scope="module")
def rendered(planned, tmp_path_factory):
    """Three samples of one shard, rendered for real: (out, summary)."""
    pytest.importorskip("bpy")
    out = tmp_path_factory.mktemp("thresholds") / "base"
    return out, _shard(_cfg(planned, out, n=3, extra=Z_RANGE))


@pytest.mark.slow
def test_rendered_samples_differ_and_an_index_rerenders_byte_identical(planned, rendered, tmp_path):
    """Three real samples: their images, labels and scene annotations all differ; the bpy-free
    double draws exactly the scenes the renderer rendered (the fast tests' premise) and rejects the
    same attempts before Cycles; the summary and completion record count every attempt; the sample
    with the most attempts, rendered again alone in a fresh folder (another shard size, exactly its
    attempt count as the budget), is the same bytes; one attempt less and it gives up."""
    out, summary = rendered
    cfg = _cfg(planned, out, n=3, extra=Z_RANGE)
    assert summary.rendered == 3 and not summary.failed
    metas = [_meta(out, i) for i in range(3)]
    files = [_files(out, i) for i in range(3)]
    for i in range(3):
        for j in range(i):
            for key in ("rgb", "rgb_hand", "rgb_obj", "segm", "depth"):
                assert files[i][key] != files[j][key], (i, j, key)
            for key in ("z", "hand_global_rot", "sh_coeffs", "affine_transform", "seed", "coords_2d"):
                assert not np.array_equal(np.asarray(metas[i][key]), np.asarray(metas[j][key])), (i, j, key)
    double = _NoBlender(cfg)
    for i, m in enumerate(metas):
        assert m["sample_index"] == i and m["seed"] == derive_seed(cfg.seed, STAGE, i, m["attempt"])
        assert 0.52 <= m["z"] <= 0.78
        np.testing.assert_allclose(m["coords_3d"][ROOT_KEYPOINT], [0, 0, -m["z"]], atol=1e-5)
        p = double._prepare(i, m["attempt"])
        assert p.rejection is None and p.seed == m["seed"]
        a = p.scene.annotations
        assert (a["object_id"], a["grasp_index"], a["z"]) == (m["object_id"], m["grasp_index"], m["z"])
        np.testing.assert_array_equal(a["sh_coeffs"], m["sh_coeffs"])
        np.testing.assert_allclose(p.scene.hand_keypoints, m["coords_3d"], atol=1e-6)
        assert [x["attempt"] for x in m["rejected_attempts"]] == list(range(m["attempt"]))
        for x in m["rejected_attempts"]:  # decided before Cycles: the double decides the same
            q = double._prepare(i, x["attempt"])
            assert q.rejection == (x if x["by"] in ("sampler", "raster") else None), x
    # counts: the summary and the completion record
    rejected = [x for m in metas for x in m["rejected_attempts"]]
    assert summary.rejected_attempts == len(rejected) > 0
    assert summary.rejected_by == dict(Counter(x["by"] for x in rejected))
    rec = json.loads((out / "shards" / "shard_0000.json").read_text())
    assert rec["n_attempts"] == 3 + len(rejected) == sum(m["attempt"] + 1 for m in metas)
    assert rec["rejections"] == dict(Counter(x["reason"] for x in rejected))
    assert rec["rejections_by"] == summary.rejected_by

    i = max(range(3), key=lambda k: metas[k]["attempt"])
    a = metas[i]["attempt"]
    assert a >= 1, "no sample needed a second attempt: the budget's boundary went untested"
    again = tmp_path / "again"
    s = _shard(_cfg(planned, again, n=3, shard_size=1, extra=(*Z_RANGE, f"render.max_attempts={a + 1}")), i)
    assert (s.rendered, s.failed, s.rejected_attempts) == (1, [], a)
    mine = _files(again, i)
    for key in ("meta", "segm", "depth", "depth_exr"):
        assert mine[key] == files[i][key], key
    import cv2

    for key in ("rgb", "rgb_hand", "rgb_obj"):
        x, y = (cv2.imdecode(np.frombuffer(b[key], np.uint8), cv2.IMREAD_COLOR) for b in (mine, files[i]))
        assert np.abs(x.astype(int) - y.astype(int)).max() <= 2, key
    short = tmp_path / "short"
    s = _shard(_cfg(planned, short, n=3, shard_size=1, extra=(*Z_RANGE, f"render.max_attempts={a}")), i)
    assert (s.rendered, s.failed) == (0, [i])
    assert _failures(short, i) == {i: (a, [x["reason"] for x in metas[i]["rejected_attempts"]][-5:])}


@pytest.mark.slow
def test_real_renders_land_on_each_side_of_each_threshold(planned, rendered, tmp_path):
    """A real sample's own counts as the thresholds: hand pixels H, object pixels O and visible share
    q as ``min_hand_pixels`` / ``min_obj_pixels`` / ``min_obj_visibility`` keep the same attempt
    (same labels); H + 1, O + 1 or just above q reject it (budget: up to that attempt) for that
    reason, and the shard reports the sample failed."""
    out, _ = rendered
    metas = [_meta(out, i) for i in range(3)]
    i = next((k for k in range(3) if metas[k]["obj_visibility_ratio"] < 1.0), None)
    assert i is not None, "every object fully visible: the share's boundary went untested"
    m = metas[i]
    H, O, q, a = m["hand_pixels"], m["obj_pixels"], float(m["obj_visibility_ratio"]), m["attempt"]
    assert H > 12 and O > 12 and q > 0.4  # above the tiny defaults: the variants are stricter
    budget = (*Z_RANGE, f"render.max_attempts={a + 1}")
    inside = tmp_path / "inside"
    s = _shard(_cfg(planned, inside, n=3, shard_size=1, extra=(
        *budget, f"render.min_hand_pixels={H}", f"render.min_obj_pixels={O}", f"render.min_obj_visibility={q!r}")), i)
    assert (s.rendered, s.failed) == (1, [])
    mi = _meta(inside, i)
    assert (mi["attempt"], mi["hand_pixels"], mi["obj_pixels"], mi["obj_visibility_ratio"]) == (a, H, O, q)
    assert _files(inside, i)["segm"] == _files(out, i)["segm"]
    for name, setting, reason in (("hand", f"render.min_hand_pixels={H + 1}", "hand_pixels"),
                                  ("obj", f"render.min_obj_pixels={O + 1}", "obj_pixels"),
                                  ("share", f"render.min_obj_visibility={q + 1e-9!r}", "obj_occluded")):
        d = tmp_path / name
        s = _shard(_cfg(planned, d, n=3, shard_size=1, extra=(*budget, setting)), i)
        assert (s.rendered, s.failed) == (0, [i]), name
        n, reasons = _failures(d, i)[i]
        assert n == a + 1 and reasons[-1] == reason, (name, reasons)


@pytest.mark.slow
def test_real_views_differ_and_a_view_rerenders_byte_identical(planned, tmp_path):
    """``views_per_scene`` = 3 on real renders, the depth range of width 0 (0.6 m): three views of one
    scene differ in camera and pixels, share the grasp, and put the hand root at exactly 0.6 m on
    the optical axis; view 2 rendered alone by a fresh renderer in a fresh folder (its scene found
    again) is the same bytes. The engine's camera clips at the rasteriser's near plane."""
    pytest.importorskip("bpy")
    from render import raster
    from obman_gen.dataset.card import load_or_create_plan
    from render.shard import prepare_dataset_dir

    extra = ("render.views_per_scene=3", "render.z_min=0.6", "render.z_max=0.6")
    out = tmp_path / "views"
    s = _shard(_cfg(planned, out, n=3, extra=extra))
    assert (s.rendered, s.failed) == (3, [])
    metas = [_meta(out, i) for i in range(3)]
    files = [_files(out, i) for i in range(3)]
    for i, m in enumerate(metas):
        assert (m["view_index"], m["scene_id"]) == (i, 0)
        assert (m["object_id"], m["grasp_index"], m["attempt"], m["seed"]) == (
            metas[0]["object_id"], metas[0]["grasp_index"], metas[0]["attempt"], metas[0]["seed"])
        assert m["z"] == pytest.approx(0.6, abs=1e-9)
        np.testing.assert_allclose(m["coords_3d"][ROOT_KEYPOINT], [0, 0, -0.6], atol=1e-6)
        for j in range(i):
            assert not np.allclose(m["world_to_cam"], metas[j]["world_to_cam"], atol=1e-6), (i, j)
            for key in ("rgb", "segm", "depth"):
                assert files[i][key] != files[j][key], (i, j, key)
    fresh = tmp_path / "fresh"
    cfg = _cfg(planned, fresh, n=3, extra=extra)
    prepare_dataset_dir(cfg, fresh, load_or_create_plan(cfg))
    r = SampleRenderer(cfg, "train")
    try:
        assert r.engine.scene.camera.data.clip_start == pytest.approx(raster.NEAR, rel=1e-6)
        r.render_index(2)
    finally:
        r.close()
    mine = _files(fresh, 2)
    for key in ("meta", "segm", "depth"):
        assert mine[key] == files[2][key], key
