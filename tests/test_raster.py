"""The rasterised pre-pass: the numpy z-buffer against geometry with known answers, against
Cycles' Material Index pass on real sampled scenes (hand, object, body at 256²), and the render
loop keeping the same attempt and reasons with the pre-pass on and off."""
from __future__ import annotations

import numpy as np
import pytest

from obman_gen.dataset.layout import HAND_LABELS, LABEL_OBJECT, LABEL_RIGHT_HAND
from obman_gen.scene import Camera, MaterialSpec, MeshSpec, SceneDescription
from render.filters import Visibility
from render.prepass import Margin, clear_rejection
from render.raster import iou, rasterize, render_labels, render_views


def _quad(x0, x1, y0, y1, z):
    """Two triangles spanning [x0,x1]x[y0,y1] at camera-frame depth z (< 0)."""
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def test_quads_cover_exactly_the_pixel_centres_inside_and_the_nearest_wins():
    cam = Camera(width=64, height=48, focal=50.0, cx=30.0, cy=20.0)
    # A far quad and a nearer one overlapping it, given far-then-near and near-then-far.
    far = _quad(-0.5, 0.5, -0.3, 0.3, -2.0)
    near = _quad(-0.05, 0.25, -0.1, 0.02, -1.0)
    for (va, fa), (vb, fb), la, lb in ((far, near, 7, 9), (near, far, 9, 7)):  # far is 7, near 9
        [(labels, depth)] = rasterize([va, vb], [fa, fb], [np.full(2, la), np.full(2, lb)], cam)
        j, i = np.meshgrid(np.arange(64) + 0.5, np.arange(48) + 0.5)

        def covered(x0, x1, y0, y1, z):  # pixel centres inside the projected rectangle
            u0, u1 = 50 * x0 / -z + 30, 50 * x1 / -z + 30
            v0, v1 = -50 * y1 / -z + 20, -50 * y0 / -z + 20
            return (j >= u0) & (j <= u1) & (i >= v0) & (i <= v1)

        in_near, in_far = covered(-0.05, 0.25, -0.1, 0.02, -1.0), covered(-0.5, 0.5, -0.3, 0.3, -2.0)
        assert np.array_equal(labels == 9, in_near)
        assert np.array_equal(labels == 7, in_far & ~in_near)
        assert np.array_equal(labels == 0, ~(in_far | in_near))
        np.testing.assert_allclose(depth[in_near], 1.0, rtol=1e-6)
        np.testing.assert_allclose(depth[in_far & ~in_near], 2.0, rtol=1e-6)
        assert np.isinf(depth[labels == 0]).all()


def test_depth_is_perspective_correct_on_a_slanted_plane_and_behind_the_camera_is_culled():
    cam = Camera(width=32, height=32, focal=40.0, cx=16.0, cy=16.0)
    # The plane z = -1 - 0.5 x, seen through a quad whose corners lie on it.
    xs = np.array([-0.4, 0.4, 0.4, -0.4])
    v = np.c_[xs, [-0.4, -0.4, 0.4, 0.4], -1 - 0.5 * xs]
    behind = _quad(-1, 1, -1, 1, 0.5)  # behind the camera: never drawn
    [(labels, depth)] = rasterize([v, behind[0]], [np.array([[0, 1, 2], [0, 2, 3]]), behind[1]],
                              [np.full(2, 5), np.full(2, 6)], cam)
    assert 6 not in labels and (labels == 5).sum() > 100
    i, j = np.nonzero(labels == 5)
    # the ray through a pixel centre meets the plane at depth d with x = d (u - cx) / f
    a = (j + 0.5 - 16.0) / 40.0
    np.testing.assert_allclose(depth[i, j], 1.0 / (1.0 - 0.5 * a), rtol=1e-5)


def test_clear_rejection_only_beyond_the_margin_and_in_the_filters_order():
    m = Margin(pixels_frac=0.02, pixels_min=2, ratio=0.01)
    vis = lambda h, o, r: Visibility(hand_pixels=h, obj_pixels_o=o, obj_pixels_ho=int(o * r), ratio=r)  # noqa: E731
    assert clear_rejection(vis(50, 500, 0.9), 100, 100, 0.4, m) == "hand_pixels"
    assert clear_rejection(vis(99, 500, 0.9), 100, 100, 0.4, m) is None  # a near miss: Cycles decides
    assert clear_rejection(vis(500, 20, 0.9), 100, 100, 0.4, m) == "obj_pixels"
    assert clear_rejection(vis(101, 20, 0.9), 100, 100, 0.4, m) is None  # the hand test before it is close
    assert clear_rejection(vis(500, 500, 0.2), 100, 100, 0.4, m) == "obj_occluded"
    assert clear_rejection(vis(500, 500, 0.395), 100, 100, 0.4, m) is None
    assert clear_rejection(vis(500, 500, 0.9), 100, 100, 0.4, m) is None


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_raster_masks_match_cycles_material_index(planned_objects, tmp_path):
    """Hand, object (HO and O views) and body masks of real sampled scenes (body on) at 256², IoU >= 0.98."""
    pytest.importorskip("bpy")
    from tiny_pipeline import shard_cfg as _cfg

    from obman_gen.seeding import derive_rng, derive_seed
    from render.body_scene import BodyCoversCamera
    from render.sample import SampleRenderer

    cfg = _cfg(planned_objects, tmp_path / "ds", n=1, extra=("render.width=256", "render.height=256"))
    r = SampleRenderer(cfg, "train")
    checked = 0
    try:
        for attempt in range(10):
            try:
                s = r.sampler.sample(derive_rng(0, "t", attempt), derive_seed(0, "t", attempt))
            except BodyCoversCamera:
                continue
            assert {m.role for m in s.scene.meshes} == {"hand", "object", "body"}
            views = r.engine.render(s.scene, views=("HO", "O"))
            ho, o = render_labels(s.scene, "HO")[0], render_labels(s.scene, "O")[0]
            c_ho, c_o = views["HO"].labels, views["O"].labels
            masks = {"hand": (np.isin(c_ho, HAND_LABELS), np.isin(ho, HAND_LABELS)),
                     "object HO": (c_ho == LABEL_OBJECT, ho == LABEL_OBJECT),
                     "object O": (c_o == LABEL_OBJECT, o == LABEL_OBJECT),
                     "body": ((c_ho > 0) & (c_ho < 21), (ho > 0) & (ho < 21))}
            for name, (a, b) in masks.items():
                if a.sum() >= 100:
                    assert iou(a, b) >= 0.98, (attempt, name, iou(a, b), a.sum(), b.sum())
            checked += 1
            if checked == 2:
                break
    finally:
        r.close()
    assert checked == 2


def test_render_labels_hides_roles_per_view():
    cam = Camera(width=32, height=32, focal=40.0, cx=16.0, cy=16.0)
    mat = lambda lab: [MaterialSpec("m", label=lab)]  # noqa: E731
    v, f = _quad(-0.2, 0.2, -0.2, 0.2, -1.0)
    vb, fb = _quad(-0.1, 0.1, -0.1, 0.1, -0.5)
    scene = SceneDescription(meshes=[MeshSpec("object", "object", v, f, mat(LABEL_OBJECT)),
                                     MeshSpec("hand", "hand", vb, fb, mat(LABEL_RIGHT_HAND))], camera=cam)
    ho, o = render_labels(scene, "HO")[0], render_labels(scene, "O")[0]
    both = render_views(scene, ("HO", "O"))  # one rasterisation, the same images
    assert np.array_equal(both["HO"][0], ho) and np.array_equal(both["O"][0], o)
    assert (ho == LABEL_RIGHT_HAND).sum() > 0 and LABEL_RIGHT_HAND not in o
    assert (o == LABEL_OBJECT).sum() == ((ho == LABEL_OBJECT) | (ho == LABEL_RIGHT_HAND)).sum()
