"""Visibility decided before path tracing: the rasterised label images of an attempt
(:mod:`render.raster`) predict ObMan's filter (:mod:`render.filters`), and an attempt that
clearly fails it is rejected without a Cycles render.

The raster samples pixel centres as Cycles' first sample does, so its labels match the Material
Index pass pixel for pixel on the renders we checked (``tests/test_raster.py``). Rejections keep
a margin all the same: only an attempt whose failing test fails by more than ``margin`` (and
whose earlier tests pass by more than it) is rejected here; a near miss is path traced and
Cycles' labels decide, as without the pre-pass. So the pre-pass changes which attempts are
rendered, never which attempt is kept, nor the reasons recorded.
"""
from __future__ import annotations

from dataclasses import dataclass

from obman_gen.scene import SceneDescription
from render.filters import Visibility, visibility
from render.raster import render_views, screen_box


@dataclass(frozen=True)
class Margin:
    """How clearly a predicted value must fail (or pass) before the pre-pass trusts it."""

    pixels_frac: float = 0.02  # of the pixel threshold
    pixels_min: int = 2
    ratio: float = 0.01

    def pixels(self, threshold: int) -> float:
        return max(self.pixels_min, self.pixels_frac * threshold)


def predict(scene: SceneDescription) -> Visibility:
    """The visibility counts of ``scene`` from its rasterised HO and O label images.

    Every count is of hand or object pixels, so only the pixels the hand and object span are drawn:
    most of the body's triangles fall outside them and cost nothing."""
    box = screen_box([m for m in scene.meshes if m.role != "body"], scene.camera)
    if box is None or box[1] < box[0] or box[3] < box[2]:  # nothing of the hand or object in the image
        return Visibility(0, 0, 0, 0.0)
    v = render_views(scene, ("HO", "O"), window=box)
    return visibility(v["HO"][0], v["O"][0])


def clear_rejection(vis: Visibility, min_hand: int, min_obj: int, min_ratio: float,
                    margin: Margin = Margin()) -> str | None:
    """The reason :meth:`Visibility.reject_reason` would give, when the prediction ``vis`` leaves no doubt
    (the failing test fails, and the tests checked before it pass, by more than ``margin``); else None."""
    tests = ((vis.hand_pixels, min_hand, margin.pixels(min_hand), "hand_pixels"),
             (vis.obj_pixels_o, min_obj, margin.pixels(min_obj), "obj_pixels"),
             (vis.ratio, min_ratio, margin.ratio, "obj_occluded"))
    for value, threshold, m, reason in tests:
        if value < threshold - m:
            return reason
        if value < threshold + m:
            return None  # too close to call: Cycles decides
    return None
