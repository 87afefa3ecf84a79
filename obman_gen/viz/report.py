"""``obman-gen report DATASET``: one self-contained HTML page (plus SVG charts and PNG samples
beside it) describing a dataset: counts per split and category, distributions of the meta keys
that exist, grasp types per category (meta ``grasp_type``, where present), a grid of samples
with keypoint / segmentation / depth overlays, and the dataset card.
A sequence dataset's page adds its clips: per-clip charts, and a few clips as filmstrips (a row per
camera, frames left to right) and animations.

Reads only the files of the ObMan layout (docs/dataset_format.md), so it works on any
reader-compatible dataset; a key missing from every meta is listed, not plotted. Needs only the
base install: the charts are SVG written here, the samples come from the numpy reader.
"""
from __future__ import annotations

import html
import json
import logging
import math
import os
import re
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from obman_gen.config import GRASP_TYPES
from obman_gen.confined import Confined
from obman_gen.dataset.layout import LABEL_OBJECT, SPLITS, sample_paths
from obman_gen.dataset.sequence_index import clip_indices, index_of, sequence_settings
from obman_gen.loader.index import list_sample_ids, read_meta_file
from obman_gen.loader.read import SampleReader

log = logging.getLogger(__name__)

#: Meta keys plotted as histograms: (key or derived name, title, unit).
DISTRIBUTIONS = (
    ("grasp_epsilon", "grasp ε (GWS epsilon)", ""),
    ("grasp_volume", "grasp GWS volume", ""),
    ("grasp_quality", "grasp quality G", ""),
    ("hand_pixels", "hand pixels (HO)", "px"),
    ("obj_pixels", "object pixels (O)", "px"),
    ("obj_visibility_ratio", "object visibility in HO", "share"),
    ("camera_distance", "wrist distance to the camera", "m"),
    ("shape_norm", "hand shape |β| (0: the mean hand)", ""),
    ("rejected_count", "rejected attempts per sample", ""),
)
MAX_METAS = 5000  # per split; larger splits are subsampled evenly (the page says so)
#: Joint chains of the 21 ObMan keypoints (wrist, then thumb…pinky, 4 each).
FINGERS = [[0, 1, 2, 3, 4], [0, 5, 6, 7, 8], [0, 9, 10, 11, 12], [0, 13, 14, 15, 16], [0, 17, 18, 19, 20]]
FINGER_BGR = [(60, 60, 230), (60, 200, 60), (230, 120, 40), (40, 200, 230), (200, 60, 200)]
#: Histogram fill per split (overlaid, translucent); a split not named here gets grey.
SPLIT_COLOURS = {"train": "#1f77b4", "val": "#ff7f0e", "test": "#2ca02c"}
BAR_COLOUR = "#4a7fb5"
HIST_BINS = 30
BAR_LABEL_CHARS = 40  # the tail is kept: paths differ in their file names, not their folders
_FONT = "system-ui,-apple-system,'Segoe UI',Helvetica,Arial,sans-serif"
_CHAR_W = 0.6  # mean glyph width per font-size unit, to size margins without measuring text
# Characters XML 1.0 forbids even escaped (a meta's file name could hold one): dropped from SVG text.
_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")


def _metas(split_dir: Path) -> tuple[list[dict[str, Any]], int]:
    ids = list_sample_ids(split_dir / "meta")
    pick = ids if len(ids) <= MAX_METAS else ids[np.linspace(0, len(ids) - 1, MAX_METAS).astype(int)]
    files = Confined(split_dir.parent)
    return [read_meta_file(split_dir / "meta" / f"{int(i):08d}.pkl", int(i), files) for i in pick], len(ids)


def _values(metas: list[dict[str, Any]], key: str) -> np.ndarray:
    if key == "camera_distance":  # the wrist keypoint's distance: always present
        vals = [float(np.linalg.norm(m["coords_3d"][0])) for m in metas if "coords_3d" in m]
    elif key == "shape_norm":  # the meta's MANO betas (hand.shape_std; docs/grasp_diversity.md)
        vals = [float(np.linalg.norm(np.asarray(m["shape"], np.float64))) for m in metas
                if isinstance(m.get("shape"), (list, tuple, np.ndarray)) and np.size(m["shape"]) == 10]
    elif key == "rejected_count":
        vals = [len(m["rejected_attempts"]) for m in metas if isinstance(m.get("rejected_attempts"), list)]
    else:
        vals = [float(m[key]) for m in metas if isinstance(m.get(key), (int, float, np.floating, np.integer))]
    v = np.asarray(vals, np.float64)
    return v[np.isfinite(v)]


# ---------------------------------------------------------------------- SVG charts
def _esc(text: Any) -> str:
    return html.escape(_NOT_XML.sub("", str(text)), quote=True)


def _f(x: float) -> str:
    return f"{x:.2f}".rstrip("0").rstrip(".")


def _text(x: float, y: float, s: Any, size: float = 10, anchor: str = "middle", extra: str = "") -> str:
    return (f'<text x="{_f(x)}" y="{_f(y)}" font-size="{_f(size)}" text-anchor="{anchor}"{extra}>'
            f"{_esc(s)}</text>")


def _svg(width: int, height: int, title: str, parts: list[str]) -> str:
    return (f'<?xml version="1.0" encoding="utf-8"?>\n'
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
            f'viewBox="0 0 {width} {height}" role="img" aria-label="{_esc(title)}" '
            f'font-family="{_esc(_FONT)}" fill="#222">'
            f'<title>{_esc(title)}</title><rect width="100%" height="100%" fill="#fff"/>'
            + "".join(parts) + "</svg>\n")


def _step(span: float, n: int) -> float:
    """A 1-2-5 step giving about ``n`` intervals over ``span``."""
    raw = span / max(n, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    return next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw * (1 - 1e-9))


def _ticks(lo: float, hi: float, n: int = 5) -> tuple[list[float], float]:
    """Round tick values within [lo, hi] and their step."""
    if not hi > lo:
        return [lo], 1.0
    step = _step(hi - lo, n)
    first = math.ceil(lo / step - 1e-9)
    ticks = [k * step for k in range(first, math.floor(hi / step + 1e-9) + 1)]
    return ticks, step


def _tick_label(v: float, step: float) -> str:
    if abs(v) < step * 1e-6:
        return "0"
    if abs(v) >= 1e5 or step < 1e-3:
        return f"{v:.3g}"
    return f"{v:.{max(0, -math.floor(math.log10(step) + 1e-9))}f}"


def histogram_svg(values: Mapping[str, np.ndarray], title: str, unit: str = "", bins: int = HIST_BINS) -> str:
    """Overlaid histograms of ``values`` (split -> 1-D array) as an SVG document.

    All splits share one set of ``bins`` bins (numpy.histogram over their pooled range) so their
    bars line up; every bin is a ``<rect class="bar" data-split=...>`` (zero-height when empty),
    in bin order, whose height is proportional to its count.
    """
    W, H, left, right, top, bottom = 420, 280, 52, 20, 30, 44
    pw, ph = W - left - right, H - top - bottom
    shown = {s: np.asarray(v, np.float64) for s, v in values.items() if len(v)}
    parts = [_text(W / 2, 18, title, 12, extra=' font-weight="600"')]
    if not shown:
        return _svg(W, H, title, parts + [_text(W / 2, H / 2, "no values", 10, extra=' fill="#777"')])
    edges = np.histogram_bin_edges(np.concatenate(list(shown.values())), bins=bins)
    counts = {s: np.histogram(v, bins=edges)[0] for s, v in shown.items()}
    ymax = max(int(c.max()) for c in counts.values())
    ystep = max(1.0, _step(max(ymax, 1), 4))  # counts: whole-number ticks
    ytop = ystep * math.ceil(max(ymax, 1) / ystep)
    # The legend goes in the top corner whose bars reach least high under it, and the count axis
    # grows by whole ticks until those bars clear it.
    labels = [f"{s} (n={len(v)})" for s, v in shown.items()]
    lw, lh = 26 + _CHAR_W * 10 * max(len(x) for x in labels), 8 + 14 * len(labels)
    reach = np.max(list(counts.values()), axis=0)  # overlaid: the tallest split's bar is what shows
    under = max(1, math.ceil((lw + 4) / pw * bins))  # bins the legend box covers
    on_left = reach[:under].max() < reach[-under:].max()
    lx, ly = (left + 4 if on_left else left + pw - lw - 4), top + 4
    covered = int(reach[:under].max() if on_left else reach[-under:].max())
    while covered > ytop * (1 - (lh + 8) / ph):  # the share of the plot's height under the legend
        ytop += ystep
    x0, x1 = float(edges[0]), float(edges[-1])
    span = (x1 - x0) or 1.0  # one value so large that numpy's ±0.5 range vanished in rounding

    def px(x: float) -> float:
        return left + (x - x0) / span * pw

    def py(c: float) -> float:
        return top + ph - c / ytop * ph

    yticks = [k * ystep for k in range(int(round(ytop / ystep)) + 1)]
    for t in yticks:  # light grid behind the bars
        parts.append(f'<line x1="{left}" x2="{left + pw}" y1="{_f(py(t))}" y2="{_f(py(t))}" stroke="#eee"/>')
    for s, c in counts.items():
        colour = SPLIT_COLOURS.get(s, "#888")
        parts.append(f'<g fill="{colour}" fill-opacity="0.55" stroke="{colour}" stroke-width="0.5">')
        for k, n in enumerate(c):
            parts.append(f'<rect class="bar" data-split="{_esc(s)}" x="{_f(px(edges[k]))}" y="{_f(py(n))}" '
                         f'width="{_f(px(edges[k + 1]) - px(edges[k]))}" height="{_f(n / ytop * ph)}"/>')
        parts.append("</g>")
    # Axes, ticks and their labels.
    parts.append(f'<path d="M{left},{top} V{top + ph} H{left + pw}" fill="none" stroke="#333"/>')
    for t in yticks:
        y = py(t)
        parts.append(f'<line x1="{left - 4}" x2="{left}" y1="{_f(y)}" y2="{_f(y)}" stroke="#333"/>')
        parts.append(_text(left - 6, y + 3.5, _tick_label(t, ystep), 10, "end"))
    xticks, xstep = _ticks(x0, x1, 5)
    for t in xticks:
        x = px(t)
        parts.append(f'<line x1="{_f(x)}" x2="{_f(x)}" y1="{top + ph}" y2="{top + ph + 4}" stroke="#333"/>')
        parts.append(_text(x, top + ph + 15, _tick_label(t, xstep), 10))
    if unit:
        parts.append(_text(left + pw / 2, H - 8, unit, 10, extra=' fill="#555"'))
    parts.append(_text(14, top + ph / 2, "count", 10, extra=f' fill="#555" transform="rotate(-90 14 {_f(top + ph / 2)})"'))
    # The legend (placed above).
    parts.append(f'<rect x="{_f(lx)}" y="{ly}" width="{_f(lw)}" height="{lh}" fill="#fff" '
                 f'fill-opacity="0.85" stroke="#ccc"/>')
    for k, (s, label) in enumerate(zip(shown, labels)):
        colour = SPLIT_COLOURS.get(s, "#888")
        parts.append(f'<rect x="{_f(lx + 6)}" y="{ly + 5 + 14 * k}" width="10" height="10" fill="{colour}" '
                     f'fill-opacity="0.55" stroke="{colour}"/>')
        parts.append(_text(lx + 20, ly + 14 + 14 * k, label, 10, "start"))
    return _svg(W, H, title, parts)


def bar_chart_svg(counts: Counter, title: str, top: int = 15) -> str:
    """Horizontal bars of the ``top`` most common entries of ``counts``, largest first, as SVG.

    Labels keep their last :data:`BAR_LABEL_CHARS` characters; every bar is a ``<rect class="bar">``
    whose width is proportional to its count, its count written at its end.
    """
    items = counts.most_common(top)
    W, row, top_m, bottom = 480, 20, 30, 30
    labels = [str(k)[-BAR_LABEL_CHARS:] for k, _ in items]
    left = 10 + _CHAR_W * 10 * max([len(x) for x in labels] + [1])
    right = 10 + _CHAR_W * 10 * max([len(str(c)) for _, c in items] + [1])
    pw, ph = W - left - right, row * len(items)
    H = top_m + ph + bottom
    parts = [_text(W / 2, 18, title, 12, extra=' font-weight="600"')]
    cmax = max([c for _, c in items] + [1])
    xticks, xstep = _ticks(0, cmax, 4)
    xticks = [t for t in xticks if t == int(t)]  # counts: whole numbers only
    for t in xticks:
        x = left + t / cmax * pw
        parts.append(f'<line x1="{_f(x)}" x2="{_f(x)}" y1="{top_m}" y2="{top_m + ph}" stroke="#eee"/>')
        parts.append(f'<line x1="{_f(x)}" x2="{_f(x)}" y1="{top_m + ph}" y2="{top_m + ph + 4}" stroke="#333"/>')
        parts.append(_text(x, top_m + ph + 15, _tick_label(t, max(xstep, 1.0)), 10))
    parts.append(f'<g fill="{BAR_COLOUR}">')
    for k, (label, (_, c)) in enumerate(zip(labels, items)):
        y = top_m + row * k
        parts.append(f'<rect class="bar" x="{_f(left)}" y="{y + 3}" width="{_f(c / cmax * pw)}" height="{row - 6}"/>')
    parts.append("</g>")
    for k, (label, (_, c)) in enumerate(zip(labels, items)):
        y = top_m + row * k + row / 2 + 3.5
        parts.append(_text(left - 6, y, label, 10, "end"))
        parts.append(_text(left + c / cmax * pw + 4, y, c, 10, "start", ' fill="#555"'))
    parts.append(f'<path d="M{_f(left)},{top_m} V{top_m + ph} H{_f(left + pw)}" fill="none" stroke="#333"/>')
    return _svg(W, H, title, parts)


#: Segment colours of the grasp-type chart; a value not named here (a newer type) gets grey.
TYPE_COLOURS = {"power": "#4a7fb5", "intermediate": "#f0a030", "precision": "#2ca02c", "unknown": "#bbbbbb"}


def _type_order(values: set[str], known: tuple[str, ...] = GRASP_TYPES) -> list[str]:
    """The ``known`` values found, in their order, then any other value sorted, "unknown" last."""
    rest = sorted(values - set(known) - {"unknown"}) + (["unknown"] if "unknown" in values else [])
    return [t for t in known if t in values] + rest


def grasp_types_svg(per_category: Mapping[str, Counter], title: str) -> str:
    """One 100 % stacked bar per category (keys in order) of its grasp types' shares, as SVG.

    Every segment is a ``<rect class="bar" data-category=... data-type=...>`` whose width is its
    share of the category's samples (the bar's full width: all of them), types in
    :func:`_type_order`; each row's sample count is written at its end, the legend above.
    """
    types = _type_order({t for c in per_category.values() for t in c})
    W, row, top_m, bottom = 480, 22, 48, 12
    labels = [str(k)[-BAR_LABEL_CHARS:] for k in per_category]
    left = 10 + _CHAR_W * 10 * max([len(x) for x in labels] + [1])
    right = 10 + _CHAR_W * 10 * (4 + max([len(str(sum(c.values()))) for c in per_category.values()] + [1]))
    pw = W - left - right
    H = top_m + row * len(per_category) + bottom
    parts = [_text(W / 2, 18, title, 12, extra=' font-weight="600"')]
    x = left
    for t in types:  # legend, one line above the bars
        parts.append(f'<rect x="{_f(x)}" y="26" width="10" height="10" fill="{TYPE_COLOURS.get(t, "#888")}"/>')
        parts.append(_text(x + 14, 35, t, 10, "start"))
        x += 24 + _CHAR_W * 10 * len(t)
    for k, (cat, counts) in enumerate(per_category.items()):
        y, n, x = top_m + row * k, sum(counts.values()), left
        for t in types:
            w = counts.get(t, 0) / max(n, 1) * pw
            parts.append(f'<rect class="bar" data-category="{_esc(cat)}" data-type="{_esc(t)}" x="{_f(x)}" '
                         f'y="{y + 3}" width="{_f(w)}" height="{row - 6}" fill="{TYPE_COLOURS.get(t, "#888")}"/>')
            x += w
        parts.append(_text(left - 6, y + row / 2 + 3.5, labels[k], 10, "end"))
        parts.append(_text(left + pw + 4, y + row / 2 + 3.5, f"n={n}", 10, "start", ' fill="#555"'))
    return _svg(W, H, title, parts)


def _grasp_types_section(metas: Mapping[str, list[dict[str, Any]]], out: Path) -> list[str]:
    """The page's grasp-type section: per category (all splits' shown metas), the samples of each
    grasp type and thumb position (meta ``grasp_type``, ``grasp_thumb``), as a table and a chart; nothing
    for a dataset whose metas have no ``grasp_type`` (rendered before the labels)."""
    kinds: dict[str, Counter] = {}
    thumbs: dict[str, Counter] = {}
    for ms in metas.values():
        for m in ms:
            if isinstance(m.get("grasp_type"), str):
                cat = str(m.get("category", m.get("class_id", "?")))
                kinds.setdefault(cat, Counter())[m["grasp_type"]] += 1
                thumbs.setdefault(cat, Counter())[str(m.get("grasp_thumb", "unknown"))] += 1
    if not kinds:
        return []
    kinds = {c: kinds[c] for c in sorted(kinds)}
    kinds["all"] = sum(kinds.values(), Counter())
    thumbs["all"] = sum(thumbs.values(), Counter())
    types = _type_order({t for c in kinds.values() for t in c})
    sides = _type_order({t for c in thumbs.values() for t in c}, ("abducted", "adducted"))

    def cell(n: int, total: int) -> str:
        return f"{n} ({100 * n / max(total, 1):.0f}%)"

    rows = [[c, *(cell(k[t], sum(k.values())) for t in types), *(cell(thumbs[c][t], sum(k.values())) for t in sides),
             sum(k.values())] for c, k in kinds.items()]
    svg = _write_svg(grasp_types_svg(kinds, "grasp types per category"), out / "grasp_types.svg")
    return ['<h2 id="grasp_types">Grasp types per category</h2>',
            '<p class="note">Samples by their grasp\'s coarse type (GRASP taxonomy: power / intermediate / '
            'precision) and thumb position, from the meta\'s grasp_type and grasp_thumb.</p>',
            _table(rows, ["category", *types, *(f"thumb {t}" for t in sides), "samples"]),
            _img(svg, "grasp types per category")]


# ---------------------------------------------------------------------- sample pictures
def _panel(sample: dict[str, Any]) -> np.ndarray:
    """RGB | keypoints | segmentation overlay | depth, side by side (BGR uint8)."""
    rgb = (sample["image"].transpose(1, 2, 0)[..., ::-1] * 255).astype(np.uint8)
    k = -(-192 // rgb.shape[0])  # small renders (tests, previews) are enlarged first, pixels kept sharp
    big = (lambda a: np.repeat(np.repeat(a, k, 0), k, 1)) if k > 1 else (lambda a: a)
    rgb = big(rgb)
    kp = rgb.copy()
    if "joints2d" in sample:
        j = (np.asarray(sample["joints2d"], np.float64) + 0.5) * k - 0.5  # pixel centres stay centres
        for chain, colour in zip(FINGERS, FINGER_BGR):
            pts = np.round(j[chain]).astype(np.int32)
            cv2.polylines(kp, [pts], False, colour, 1, cv2.LINE_AA)
            for p in pts:
                cv2.circle(kp, tuple(int(x) for x in p), 2, colour, -1, cv2.LINE_AA)
    seg = rgb.copy()
    if "segm" in sample:
        labels = big(sample["segm"])
        colours = np.full_like(rgb, 150)  # other labelled pixels (the body): grey
        if "hand_mask" in sample:
            colours[big(sample["hand_mask"])] = (80, 80, 240)
        colours[labels == LABEL_OBJECT] = (240, 160, 40)
        shown = labels > 0
        seg[shown] = (0.45 * rgb[shown] + 0.55 * colours[shown]).astype(np.uint8)
    depth = np.zeros_like(rgb)
    if "depth" in sample:
        d = big(sample["depth"])
        fg = d > 0
        if fg.any():
            lo, hi = float(d[fg].min()), float(d[fg].max())
            norm = np.zeros(d.shape, np.uint8)
            norm[fg] = (255 * (1 - (d[fg] - lo) / max(hi - lo, 1e-6))).astype(np.uint8)
            depth = cv2.applyColorMap(norm, cv2.COLORMAP_VIRIDIS)
            depth[~fg] = 0
    return np.hstack([rgb, kp, seg, depth])


def _skin_swatches(tones: list[np.ndarray], path: Path) -> Path:
    """Mean hand colours of the sampled images, sorted by luminance, as a strip of squares."""
    tones = sorted(tones, key=lambda c: float(c @ np.array([0.114, 0.587, 0.299])))
    size, per_row = 24, 24
    rows = max(1, -(-len(tones) // per_row))
    img = np.full((rows * size, per_row * size, 3), 255, np.uint8)
    for k, c in enumerate(tones):
        r, q = divmod(k, per_row)
        img[r * size:(r + 1) * size, q * size:(q + 1) * size] = c
    cv2.imwrite(str(path), img)
    return path


# ---------------------------------------------------------------------- clips (sequence datasets)
#: A filmstrip shows at most this many frames of a clip (evenly spaced, the first and last among them).
FILMSTRIP_FRAMES = 8
FILMSTRIP_CELL = 128  # px: a frame's height in a filmstrip and an animation
_LABEL_W, _HEADER_H = 56, 18  # the camera labels' column and the frames' header row (px)
#: Per-clip values plotted (from the clip dict every frame carries): (key, title, unit).
CLIP_DISTRIBUTIONS = (
    ("lift_displacement_mm", "object slip over the lift, per clip", "mm"),
    ("max_penetration_mm", "worst hand-object penetration, per clip", "mm"),
)


def filmstrip_frames(frames: int, max_frames: int = FILMSTRIP_FRAMES) -> list[int]:
    """The frame numbers a filmstrip shows: at most ``max_frames`` of ``frames``, evenly spaced,
    the first and the last among them."""
    return sorted(set(np.linspace(0, frames - 1, min(frames, max_frames)).round().astype(int).tolist()))


def _frame_cell(root: Path, split: str, index: int, cell: int) -> tuple[np.ndarray, dict[str, Any] | None]:
    """One frame's HO image (BGR, ``cell`` px high) with its 2-D keypoints drawn, and its meta; a grey
    cell saying 'missing' (and None) when the frame's files cannot be read."""
    p = sample_paths(root, split, index)
    img = cv2.imread(str(p["rgb"]), cv2.IMREAD_COLOR) if p["rgb"].is_file() else None
    try:
        meta = read_meta_file(p["meta"], index, Confined(root))
    except Exception:  # noqa: BLE001 - a damaged frame is shown as missing; verify names it
        meta = None
    if img is None:
        out = np.full((cell, cell, 3), 200, np.uint8)
        cv2.putText(out, "missing", (8, cell // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (80, 80, 80), 1, cv2.LINE_AA)
        return out, meta
    f = cell / img.shape[0]
    out = cv2.resize(img, (max(1, round(img.shape[1] * f)), cell), interpolation=cv2.INTER_AREA if f < 1 else
                     cv2.INTER_NEAREST)
    kp = np.asarray(meta.get("coords_2d", np.zeros((0, 2))), np.float64) if isinstance(meta, dict) else np.zeros((0, 2))
    if kp.shape == (21, 2) and np.isfinite(kp).all():
        j = (kp + 0.5) * f - 0.5  # pixel centres stay centres
        for chain, colour in zip(FINGERS, FINGER_BGR):
            cv2.polylines(out, [np.round(j[chain]).astype(np.int32)], False, colour, 1, cv2.LINE_AA)
    return out, meta


def _label(img: np.ndarray, text: str, x: int, y: int, scale: float = 0.4) -> None:
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (40, 40, 40), 1, cv2.LINE_AA)


def filmstrip(root: str | os.PathLike, split: str, clip: int, frames: int, cameras: int,
              max_frames: int = FILMSTRIP_FRAMES, cell: int = FILMSTRIP_CELL) -> np.ndarray:
    """One clip as a BGR uint8 image: a row per camera, its frames left to right (at most
    ``max_frames``, :func:`filmstrip_frames`), each the HO image ``cell`` px high with its keypoints;
    a header names each column's frame and phase, a left column each row's camera."""
    root = Path(root)
    ts = filmstrip_frames(frames, max_frames)
    rows, phases = [], {}
    for k in range(cameras):
        cells = []
        for t in ts:
            img, meta = _frame_cell(root, split, index_of(clip, k, t, frames, cameras), cell)
            cells.append(img)
            if isinstance(meta, dict) and isinstance(meta.get("phase"), str):
                phases.setdefault(t, meta["phase"])
        rows.append(cells)
    width = max(c.shape[1] for r in rows for c in r)
    sheet = np.full((_HEADER_H + cameras * (cell + 2), _LABEL_W + len(ts) * (width + 2), 3), 255, np.uint8)
    for q, t in enumerate(ts):
        _label(sheet, f"t={t} {phases.get(t, '')}".strip(), _LABEL_W + q * (width + 2) + 3, _HEADER_H - 5)
    for k, cells in enumerate(rows):
        y = _HEADER_H + k * (cell + 2)
        _label(sheet, f"cam {k}", 6, y + cell // 2 + 4, 0.45)
        for q, img in enumerate(cells):
            x = _LABEL_W + q * (width + 2)
            sheet[y:y + cell, x:x + img.shape[1]] = img
    return sheet


def clip_animation(root: str | os.PathLike, split: str, clip: int, frames: int, cameras: int, fps: float,
                   path: str | os.PathLike, cell: int = FILMSTRIP_CELL) -> Path:
    """Every frame of one clip as an animation at ``fps`` (its cameras side by side), looping; written
    to ``path`` as animated WebP (``.webp``) or GIF (any other suffix); returns ``path``."""
    from PIL import Image

    root, path = Path(root), Path(path)
    pics = []
    for t in range(frames):
        row = np.hstack([_frame_cell(root, split, index_of(clip, k, t, frames, cameras), cell)[0]
                         for k in range(cameras)])
        pics.append(Image.fromarray(np.ascontiguousarray(row[..., ::-1])))
    ms = 1000.0 / fps
    if path.suffix.lower() == ".webp":
        pics[0].save(path, save_all=True, append_images=pics[1:], duration=max(1, round(ms)), loop=0, quality=80)
    else:  # GIF delays are whole hundredths of a second; no dithering (the renders' gradients would crawl)
        pal = [im.quantize(256, dither=Image.Dither.NONE) for im in pics]
        pal[0].save(path, save_all=True, append_images=pal[1:], duration=max(20, round(ms / 10) * 10), loop=0)
    return path


def _clip_dicts(split_dir: Path, frames: int, cameras: int) -> tuple[dict[int, dict[str, Any]], int]:
    """{clip: its clip dict} read from each clip's first frame present (at most MAX_METAS clips, evenly
    spaced), and how many clips the split has."""
    ids = list_sample_ids(split_dir / "meta")
    clips = np.unique(np.asarray(ids, np.int64) // (frames * cameras)) if len(ids) else np.zeros(0, np.int64)
    pick = clips if len(clips) <= MAX_METAS else clips[np.linspace(0, len(clips) - 1, MAX_METAS).astype(int)]
    have = set(int(i) for i in ids)
    out = {}
    for c in pick.tolist():
        first = next((i for i in clip_indices(c, frames, cameras) if i in have), None)
        try:
            meta = read_meta_file(split_dir / "meta" / f"{first:08d}.pkl", first, Confined(split_dir.parent))
        except Exception:  # noqa: BLE001 - a damaged meta is verify's to name, the report skips it
            continue
        if isinstance(meta, dict) and isinstance(meta.get("clip"), dict):
            out[c] = meta["clip"]
    return out, len(clips)


def _clip_values(clips: dict[int, dict[str, Any]], key: str) -> np.ndarray:
    v = np.asarray([float(d[key]) for d in clips.values()
                    if isinstance(d.get(key), (int, float, np.floating, np.integer)) and not isinstance(d[key], bool)],
                   np.float64)
    return v[np.isfinite(v)]


def _clips_section(root: Path, out: Path, splits: list[str], seq: tuple[int, int, float], n_clips: int) -> list[str]:
    """The page's section of a sequence dataset: clips per split, per-clip charts, filmstrips and
    animations of ``n_clips`` clips of the first split."""
    T, K, fps = seq
    body = [f'<h2 id="clips">Clips ({T} frames x {K} cameras at {fps:g} fps)</h2>']
    dicts, counts = {}, {}
    for s in splits:
        dicts[s], counts[s] = _clip_dicts(root / s, T, K)
    paths = {s: Counter(str(d.get("camera_path", "?")) for d in dicts[s].values()) for s in splits}
    lifts = {s: sum(bool(d.get("lift")) for d in dicts[s].values()) for s in splits}
    body.append(_table([[s, counts[s], lifts[s], ", ".join(f"{k} {v}" for k, v in sorted(paths[s].items()))]
                        for s in splits], ["split", "clips", "lifted", "camera paths"]))
    figs = []
    for key, title, unit in CLIP_DISTRIBUTIONS:
        vals = {s: _clip_values(dicts[s], key) for s in splits}
        if any(len(v) for v in vals.values()):
            figs.append(_img(_write_svg(histogram_svg(vals, title, unit), out / f"clip_{key}.svg"), title))
    body.append("".join(figs) if figs else '<p class="note">No clip records lift_displacement_mm or '
                                           'max_penetration_mm.</p>')
    split = splits[0]
    shown = sorted(dicts[split])
    shown = [shown[k] for k in np.unique(np.linspace(0, len(shown) - 1, min(n_clips, len(shown))).astype(int))] \
        if shown else []
    strips = []
    for c in shown:
        d = dicts[split][c]
        what = f"{split} clip {c}: {d.get('object_id', '')}, camera path {d.get('camera_path', '?')}"
        strip = out / f"clip_{split}_{c:06d}.png"
        cv2.imwrite(str(strip), filmstrip(root, split, c, T, K))
        strips.append(_img(strip, f"{what}; frames {', '.join(map(str, filmstrip_frames(T)))} of {T}"))
        anim = clip_animation(root, split, c, T, K, fps, out / f"clip_{split}_{c:06d}.webp")
        strips.append(_img(anim, f"{what}; every frame, animated"))
    body += [f'<h3 id="filmstrips">Filmstrips ({html.escape(split)})</h3>', "".join(strips)]
    return body


# ---------------------------------------------------------------------- the page
def _table(rows: list[list[Any]], head: list[str]) -> str:
    h = "".join(f"<th>{html.escape(str(x))}</th>" for x in head)
    b = "".join("<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{b}</table>"


def _img(path: Path, alt: str) -> str:
    return f'<figure><img src="{html.escape(path.name)}" alt="{html.escape(alt)}"><figcaption>{html.escape(alt)}</figcaption></figure>'


def _write_svg(svg: str, path: Path) -> Path:
    path.write_text(svg, encoding="utf-8")
    return path


CSS = """body{font-family:system-ui,sans-serif;margin:24px;color:#222;max-width:1400px}
h1{font-size:22px}h2{font-size:17px;border-bottom:1px solid #ccc;padding-bottom:4px;margin-top:28px}
table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f0f0f0}figure{display:inline-block;margin:6px;vertical-align:top}
figcaption{font-size:11px;color:#555}img{max-width:100%}pre{background:#f6f6f6;padding:8px;font-size:11px;
overflow:auto;max-height:420px}.note{color:#777;font-size:12px}"""


def write_report(root: str | os.PathLike, out_dir: str | os.PathLike | None = None, n_samples: int = 12,
                 n_clips: int = 3) -> Path:
    """Write ``out_dir/index.html`` (default ``<root>/report/``), its SVG charts and sample PNGs;
    returns the page's path. A sequence dataset (its card's ``settings.sequence``, else its metas'
    ``num_frames``) adds a section of clips: per-clip charts, and ``n_clips`` clips of the first split
    as filmstrips (PNG) and animations (animated WebP)."""
    root = Path(root)
    out = Path(out_dir) if out_dir is not None else root / "report"
    splits = [s for s in SPLITS if (root / s / "meta").is_dir()]
    if not splits:
        from obman_gen.loader.errors import DatasetNotFoundError

        raise DatasetNotFoundError(f"{root}: no <split>/meta folder (train, val or test); not an ObMan-layout dataset")
    out.mkdir(parents=True, exist_ok=True)
    metas, totals = {}, {}
    for s in splits:
        metas[s], totals[s] = _metas(root / s)
    body = [f"<h1>Dataset report: {html.escape(str(root.resolve()))}</h1>"]

    # Counts per split and category.
    cats = sorted({m.get("category", m.get("class_id", "?")) for ms in metas.values() for m in ms})
    per = {s: Counter(m.get("category", m.get("class_id", "?")) for m in metas[s]) for s in splits}
    rows = [[c] + [per[s][c] for s in splits] for c in cats] + [["all"] + [totals[s] for s in splits]]
    body += ['<h2 id="counts">Samples per split and category</h2>', _table(rows, ["category", *splits])]
    if any(totals[s] > len(metas[s]) for s in splits):
        body.append(f'<p class="note">Distributions use at most {MAX_METAS} samples per split, evenly spaced.</p>')

    # Distributions.
    figs, absent = [], []
    for key, title, unit in DISTRIBUTIONS:
        vals = {s: _values(metas[s], key) for s in splits}
        if any(len(v) for v in vals.values()):
            figs.append(_img(_write_svg(histogram_svg(vals, title, unit), out / f"dist_{key}.svg"), title))
        else:
            absent.append(key)
    for key, title in (("bg_path", "backgrounds used"), ("rejected_attempts", "rejection reasons"),
                       ("hand_texture", "hand textures used"), ("side", "hand sides")):
        c: Counter = Counter()
        for ms in metas.values():
            for m in ms:
                v = m.get(key)
                if key == "rejected_attempts" and isinstance(v, list):
                    c.update(str(r.get("reason", "?")) for r in v if isinstance(r, dict))
                elif key == "bg_path" and v:
                    c[Path(str(v)).parent.name + "/" + Path(str(v)).name] += 1
                elif key in ("hand_texture", "side") and v is not None:
                    c[str(v)] += 1
        if c:
            figs.append(_img(_write_svg(bar_chart_svg(c, title), out / f"bars_{key}.svg"), title))
        else:
            absent.append(key)
    body += ['<h2 id="distributions">Distributions</h2>', "".join(figs)]
    if absent:
        body.append(f'<p class="note">Not in this dataset\'s meta: {html.escape(", ".join(absent))}.</p>')
    body += _grasp_types_section(metas, out)

    # Sample grid (+ skin tones measured on the hand pixels of the shown samples).
    split = splits[0]
    mode = "all" if (root / "objects").is_dir() else "hand"
    reader = SampleReader(root, split, mode=mode)
    pick = np.unique(np.linspace(0, len(reader) - 1, min(n_samples, len(reader))).astype(int)) if len(reader) else []
    cells, tones = [], []
    for k in pick:
        sample = reader[int(k)]
        path = out / f"sample_{split}_{int(sample['index']):08d}.png"
        cv2.imwrite(str(path), _panel(sample))
        cells.append(_img(path, f"{split} {int(sample['index']):08d} {sample.get('class_id', '')}: "
                                "RGB · keypoints · segmentation · depth"))
        if "hand_mask" in sample and bool(sample["hand_mask"].any()):
            px = sample["image"].transpose(1, 2, 0)[sample["hand_mask"]]
            tones.append((px.mean(0)[::-1] * 255).astype(np.uint8))
    if tones:
        body += ['<h2 id="skin">Skin tones (mean hand colour of the shown samples)</h2>',
                 _img(_skin_swatches(tones, out / "skin_tones.png"), "skin tones, sorted by luminance")]
    body += [f'<h2 id="samples">Samples ({html.escape(split)})</h2>', "".join(cells)]

    # Clips, for a sequence dataset.
    card = root / "dataset_card.json"
    try:
        card_data = json.loads(card.read_text()) if card.is_file() else None
    except (OSError, ValueError):
        card_data = None
    seq = sequence_settings(card_data, next((m for ms in metas.values() for m in ms), None))
    if seq is not None:
        body += _clips_section(root, out, splits, seq, n_clips)

    # The dataset card.
    body.append('<h2 id="card">Dataset card</h2>')
    body.append(f"<pre>{html.escape(json.dumps(json.loads(card.read_text()), indent=2))}</pre>" if card.is_file()
                else '<p class="note">No dataset_card.json.</p>')
    page = out / "index.html"
    page.write_text(f'<!doctype html><html><head><meta charset="utf-8"><title>obman-gen report</title>'
                    f"<style>{CSS}</style></head><body>{''.join(body)}</body></html>\n", encoding="utf-8")
    log.debug("report: %d figures, %d samples", len(figs), len(cells))
    return page
