"""``obman-gen report``: the page's structure on a fabricated dataset (every image it references
exists beside it and decodes; the sections are there; absent meta keys are named, not plotted)."""
from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path

import cv2
import pytest

from obman_gen.atomic import write_pickle
from obman_gen.cli import main
from obman_gen.dataset.fabricate import fabricate_dataset
from obman_gen.safe_pickle import safe_load


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.images, self.ids, self.links = [], set(), []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a["src"])
        if "id" in a:
            self.ids.add(a["id"])
        if tag in ("link", "script") and (a.get("href") or a.get("src")):
            self.links.append(a.get("href") or a.get("src"))


@pytest.fixture(scope="module")
def ds(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("report") / "ds"
    fabricate_dataset(root, "train", range(5))
    fabricate_dataset(root, "val", range(2), seed=1)
    (root / "dataset_card.json").write_text(json.dumps({"obman_gen_version": "test", "base_seed": 7}))
    # The renderer's provenance keys (docs/dataset_format.md) on the train metas.
    for k, meta_path in enumerate(sorted((root / "train" / "meta").glob("*.pkl"))):
        meta = safe_load(meta_path)
        meta.update(hand_pixels=900 + 100 * k, obj_pixels=1500 - 50 * k, obj_visibility_ratio=0.5 + 0.1 * k,
                    bg_path=f"backgrounds/bg_{k % 2}.jpg",
                    rejected_attempts=[{"attempt": a, "reason": "hand_pixels" if a else "obj_visibility"}
                                       for a in range(k % 3)])
        write_pickle(meta_path, meta)
    return root


def test_report_page_structure(ds, tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", str(ds), "--out", str(out), "--samples", "4", "--json"]) == 0
    page = Path(json.loads(capsys.readouterr().out)["page"])
    assert page == out / "index.html"
    text = page.read_text()
    p = _Page()
    p.feed(text)
    assert {"counts", "distributions", "samples", "card", "skin"} <= p.ids
    assert not p.links  # self-contained: no external stylesheet or script
    assert len([s for s in p.images if s.startswith("sample_")]) == 4
    assert {"dist_grasp_epsilon.png", "dist_grasp_volume.png", "dist_grasp_quality.png",
            "dist_camera_distance.png", "dist_hand_pixels.png", "dist_obj_pixels.png", "dist_obj_visibility_ratio.png",
            "dist_rejected_count.png", "bars_bg_path.png", "bars_rejected_attempts.png"} <= set(p.images)
    for src in p.images:
        img = cv2.imread(str(out / src), cv2.IMREAD_COLOR)
        assert img is not None and img.size, src
    panel = cv2.imread(str(out / next(s for s in p.images if s.startswith("sample_"))))
    assert panel.shape[1] == 4 * panel.shape[0]  # RGB, keypoints, segmentation, depth
    assert "Not in this dataset's meta: hand_texture" in text.replace("&#x27;", "'")  # named, not plotted
    assert "&quot;base_seed&quot;: 7" in text  # the card
    assert ">5<" in text and ">2<" in text  # split totals


def test_report_on_a_missing_dataset_is_one_line(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not an ObMan-layout dataset" in err[0]
    assert not (tmp_path / "nope").exists()
