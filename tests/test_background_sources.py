"""The LSUN LMDB and ImageNet-folder background sources, from small fabricated sources: what the
renderer's library draws for each split comes from that split's images of the configured sources,
decoded to the source's own pixels."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from obman_gen.backgrounds import library_from_config
from obman_gen.backgrounds.sources import split_of
from obman_gen.config import load_config
from obman_gen.seeding import derive_rng


def _colour(k: int) -> tuple[int, int, int]:
    return (k * 37) % 256, (k * 91 + 17) % 256, (k * 53 + 101) % 256


def _png(colour, shape=(40, 60)) -> bytes:
    img = np.zeros((*shape, 3), np.uint8)
    img[:] = colour
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    import lmdb

    root = tmp_path_factory.mktemp("bg")
    colours = {}
    (root / "lsun").mkdir()
    env = lmdb.open(str(root / "lsun" / "bedroom_train_lmdb"), map_size=1 << 24)
    with env.begin(write=True) as txn:
        for k in range(30):
            key = f"{k:040x}"  # LSUN keys: hex ids
            txn.put(key.encode("ascii"), _png(_colour(k)))
            colours[f"lsun:bedroom_train_lmdb/{key}"] = _colour(k)
    env.close()
    for k in range(30, 60):
        p = root / "imagenet" / "train" / f"n{k % 3:08d}" / f"n{k % 3:08d}_{k}.JPEG"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(_png(_colour(k)))  # a PNG under a .JPEG name decodes all the same, losslessly
        colours[str(p)] = _colour(k)
    return root, colours


def test_lsun_and_imagenet_backgrounds_per_split(sources, tmp_path):
    root, colours = sources
    cfg = load_config(None, [f"paths.lsun_root={json.dumps(str(root / 'lsun'))}",
                             f"paths.imagenet_root={json.dumps(str(root / 'imagenet'))}",
                             f"paths.cache_dir={json.dumps(str(tmp_path / 'cache'))}"])
    lib = library_from_config(cfg)
    assert sorted(s.name for s in lib.sources) == ["imagenet", "lsun"]  # no embedded/procedural mixed in
    seen: dict[str, set[str]] = {}
    for split in ("train", "val", "test"):
        seen[split] = set()
        for k in range(40):
            img, path, errors = lib.sample(derive_rng(0, "bg-test", split, k), split, width=32, height=24)
            assert not errors and img.shape == (24, 32, 3) and img.dtype == np.uint8
            assert path in colours, path
            key = path[len("lsun:"):] if path.startswith("lsun:") else str(Path(path).relative_to(root / "imagenet"))
            name = "lsun" if path.startswith("lsun:") else "imagenet"
            assert split_of(f"{name}:{key}") == split, (split, path)  # split by image
            # A crop of a solid image: every pixel the source's own colour (written BGR, returned RGB).
            assert (img == np.asarray(colours[path][::-1], np.uint8)).all(), (path, img[0, 0])
            seen[split].add(path)
    train = seen["train"]
    assert any(p.startswith("lsun:") for p in train) and any(not p.startswith("lsun:") for p in train)
    assert not (seen["train"] & seen["val"]) and not (seen["train"] & seen["test"]) and not (seen["val"] & seen["test"])
    # The key list is cached for the next worker and gives the same library.
    assert list((tmp_path / "cache").glob("lsun_keys_*.txt"))
    again = library_from_config(cfg)
    img2, path2, _ = again.sample(derive_rng(0, "bg-test", "train", 0), "train", width=32, height=24)
    img1, path1, _ = lib.sample(derive_rng(0, "bg-test", "train", 0), "train", width=32, height=24)
    assert path1 == path2 and np.array_equal(img1, img2)
