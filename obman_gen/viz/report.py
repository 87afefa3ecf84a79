"""``obman-gen report DATASET``: one self-contained HTML page (plus PNGs beside it) describing
a dataset: counts per split and category, distributions of the meta keys that exist, a grid
of samples with keypoint / segmentation / depth overlays, and the dataset card.

Reads only the files of the ObMan layout (docs/dataset_format.md), so it works on any
reader-compatible dataset; a key missing from every meta is listed, not plotted.
"""
from __future__ import annotations

import html
import json
import logging
import os
from collections import Counter
from pathlib import Path
from typing import Any

import cv2
import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from obman_gen.loader.dataset import ObManDataset  # noqa: E402
from obman_gen.dataset.layout import LABEL_OBJECT  # noqa: E402
from obman_gen.loader.index import list_sample_ids  # noqa: E402
from obman_gen.dataset.layout import SPLITS  # noqa: E402
from obman_gen.safe_pickle import safe_load  # noqa: E402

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
    ("rejected_count", "rejected attempts per sample", ""),
)
MAX_METAS = 5000  # per split; larger splits are subsampled evenly (the page says so)
#: Joint chains of the 21 ObMan keypoints (wrist, then thumb…pinky, 4 each).
FINGERS = [[0, 1, 2, 3, 4], [0, 5, 6, 7, 8], [0, 9, 10, 11, 12], [0, 13, 14, 15, 16], [0, 17, 18, 19, 20]]
FINGER_BGR = [(60, 60, 230), (60, 200, 60), (230, 120, 40), (40, 200, 230), (200, 60, 200)]


def _metas(split_dir: Path) -> tuple[list[dict[str, Any]], int]:
    ids = list_sample_ids(split_dir / "meta")
    pick = ids if len(ids) <= MAX_METAS else ids[np.linspace(0, len(ids) - 1, MAX_METAS).astype(int)]
    return [safe_load(split_dir / "meta" / f"{int(i):08d}.pkl") for i in pick], len(ids)


def _values(metas: list[dict[str, Any]], key: str) -> np.ndarray:
    if key == "camera_distance":  # the wrist keypoint's distance: always present
        vals = [float(np.linalg.norm(m["coords_3d"][0])) for m in metas if "coords_3d" in m]
    elif key == "rejected_count":
        vals = [len(m["rejected_attempts"]) for m in metas if isinstance(m.get("rejected_attempts"), list)]
    else:
        vals = [float(m[key]) for m in metas if isinstance(m.get(key), (int, float, np.floating, np.integer))]
    v = np.asarray(vals, np.float64)
    return v[np.isfinite(v)]


def _histogram(values: dict[str, np.ndarray], title: str, unit: str, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(4.2, 2.8), dpi=100)
    for split, v in values.items():
        if len(v):
            ax.hist(v, bins=30, alpha=0.6, label=f"{split} (n={len(v)})")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(unit, fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _bars(counts: Counter, title: str, path: Path, top: int = 15) -> Path:
    items = counts.most_common(top)[::-1]
    fig, ax = plt.subplots(figsize=(4.2, 0.3 * len(items) + 1.0), dpi=100)
    ax.barh([str(k)[-40:] for k, _ in items], [c for _, c in items], color="#4a7fb5")
    ax.set_title(title, fontsize=10)
    ax.tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _panel(sample: dict[str, Any]) -> np.ndarray:
    """RGB | keypoints | segmentation overlay | depth, side by side (BGR uint8)."""
    rgb = (sample["image"].numpy().transpose(1, 2, 0)[..., ::-1] * 255).astype(np.uint8)
    k = -(-192 // rgb.shape[0])  # small renders (tests, previews) are enlarged first, pixels kept sharp
    big = (lambda a: np.repeat(np.repeat(a, k, 0), k, 1)) if k > 1 else (lambda a: a)
    rgb = big(rgb)
    kp = rgb.copy()
    if "joints2d" in sample:
        j = (sample["joints2d"].numpy() + 0.5) * k - 0.5  # pixel centres stay centres
        for chain, colour in zip(FINGERS, FINGER_BGR):
            pts = np.round(j[chain]).astype(np.int32)
            cv2.polylines(kp, [pts], False, colour, 1, cv2.LINE_AA)
            for p in pts:
                cv2.circle(kp, tuple(int(x) for x in p), 2, colour, -1, cv2.LINE_AA)
    seg = rgb.copy()
    if "segm" in sample:
        labels = big(sample["segm"].numpy())
        colours = np.full_like(rgb, 150)  # other labelled pixels (the body): grey
        if "hand_mask" in sample:
            colours[big(sample["hand_mask"].numpy())] = (80, 80, 240)
        colours[labels == LABEL_OBJECT] = (240, 160, 40)
        shown = labels > 0
        seg[shown] = (0.45 * rgb[shown] + 0.55 * colours[shown]).astype(np.uint8)
    depth = np.zeros_like(rgb)
    if "depth" in sample:
        d = big(sample["depth"].numpy())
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


def _table(rows: list[list[Any]], head: list[str]) -> str:
    h = "".join(f"<th>{html.escape(str(x))}</th>" for x in head)
    b = "".join("<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{b}</table>"


def _img(path: Path, alt: str) -> str:
    return f'<figure><img src="{html.escape(path.name)}" alt="{html.escape(alt)}"><figcaption>{html.escape(alt)}</figcaption></figure>'


CSS = """body{font-family:system-ui,sans-serif;margin:24px;color:#222;max-width:1400px}
h1{font-size:22px}h2{font-size:17px;border-bottom:1px solid #ccc;padding-bottom:4px;margin-top:28px}
table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f0f0f0}figure{display:inline-block;margin:6px;vertical-align:top}
figcaption{font-size:11px;color:#555}img{max-width:100%}pre{background:#f6f6f6;padding:8px;font-size:11px;
overflow:auto;max-height:420px}.note{color:#777;font-size:12px}"""


def write_report(root: str | os.PathLike, out_dir: str | os.PathLike | None = None, n_samples: int = 12) -> Path:
    """Write ``out_dir/index.html`` (default ``<root>/report/``) and its PNGs; returns the page's path."""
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
            figs.append(_img(_histogram(vals, title, unit, out / f"dist_{key}.png"), title))
        else:
            absent.append(key)
    for key, title in (("bg_path", "backgrounds used"), ("rejected_attempts", "rejection reasons"),
                       ("hand_texture", "hand textures used")):
        c: Counter = Counter()
        for ms in metas.values():
            for m in ms:
                v = m.get(key)
                if key == "rejected_attempts" and isinstance(v, list):
                    c.update(str(r.get("reason", "?")) for r in v if isinstance(r, dict))
                elif key == "bg_path" and v:
                    c[Path(str(v)).parent.name + "/" + Path(str(v)).name] += 1
                elif key == "hand_texture" and v is not None:
                    c[str(v)] += 1
        if c:
            figs.append(_img(_bars(c, title, out / f"bars_{key}.png"), title))
        else:
            absent.append(key)
    body += ['<h2 id="distributions">Distributions</h2>', "".join(figs)]
    if absent:
        body.append(f'<p class="note">Not in this dataset\'s meta: {html.escape(", ".join(absent))}.</p>')

    # Sample grid (+ skin tones measured on the hand pixels of the shown samples).
    split = splits[0]
    mode = "all" if (root / "objects").is_dir() else "hand"
    ds = ObManDataset(root, split, mode=mode)
    pick = np.unique(np.linspace(0, len(ds) - 1, min(n_samples, len(ds))).astype(int)) if len(ds) else []
    cells, tones = [], []
    for k in pick:
        sample = ds[int(k)]
        path = out / f"sample_{split}_{int(sample['index']):08d}.png"
        cv2.imwrite(str(path), _panel(sample))
        cells.append(_img(path, f"{split} {int(sample['index']):08d} {sample.get('class_id', '')}: "
                                "RGB · keypoints · segmentation · depth"))
        if "hand_mask" in sample and bool(sample["hand_mask"].any()):
            px = sample["image"].numpy().transpose(1, 2, 0)[sample["hand_mask"].numpy()]
            tones.append((px.mean(0)[::-1] * 255).astype(np.uint8))
    if tones:
        body += ['<h2 id="skin">Skin tones (mean hand colour of the shown samples)</h2>',
                 _img(_skin_swatches(tones, out / "skin_tones.png"), "skin tones, sorted by luminance")]
    body += [f'<h2 id="samples">Samples ({html.escape(split)})</h2>', "".join(cells)]

    # The dataset card.
    card = root / "dataset_card.json"
    body.append('<h2 id="card">Dataset card</h2>')
    body.append(f"<pre>{html.escape(json.dumps(json.loads(card.read_text()), indent=2))}</pre>" if card.is_file()
                else '<p class="note">No dataset_card.json.</p>')
    page = out / "index.html"
    page.write_text(f'<!doctype html><html><head><meta charset="utf-8"><title>obman-gen report</title>'
                    f"<style>{CSS}</style></head><body>{''.join(body)}</body></html>\n")
    log.debug("report: %d figures, %d samples", len(figs), len(cells))
    return page
