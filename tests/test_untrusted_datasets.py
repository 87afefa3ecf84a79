"""A dataset from someone else: every path it names stays inside it, links and special files are
refused (unless the user asks for links), headers that lie are refused before anything is
allocated for them, and values that lie are named by key, in the loader and in ``verify``.

Datasets are fabricated (``obman_gen.dataset.fabricate``) under dataset-level files written by the
shard runner's own preparation step; each test damages a copy.
"""
from __future__ import annotations

import json
import os
import pickle
import shutil
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from obman_gen.confined import Confined, UnsafePathError
from obman_gen.config import load_config
from obman_gen.dataset.decode import DecodeError, decode_color, decode_exr, decode_pickle
from obman_gen.dataset.fabricate import fabricate_dataset
from obman_gen.dataset.layout import sample_paths
from obman_gen.dataset.plan import plan_from_config
from obman_gen.dataset.verify import verify_dataset
from obman_gen.dataset.writer import read_meta
from obman_gen.loader.errors import ObManSampleError
from obman_gen.loader.read import SampleReader

pytest.importorskip("bpy")  # the dataset-level files come from the renderer's preparation step
from render.shard import prepare_dataset_dir  # noqa: E402

N = 3


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("untrusted") / "ds"
    cfg = load_config(None, [
        f"paths.out_dir={json.dumps(str(out))}", f"paths.manifests_dir={json.dumps(str(out.parent / 'm'))}",
        f"render.n_train={N}", "render.n_val=0", "render.n_test=0", f"render.shard_size={N}",
        "render.width=64", "render.height=64", "render.min_hand_pixels=12", "render.min_obj_pixels=12",
        "render.min_obj_visibility=0.05"])
    prepare_dataset_dir(cfg, out, plan_from_config(cfg))
    fabricate_dataset(out, ids=range(N), size=64)
    rep = verify_dataset(out)
    assert rep.ok, rep.problems
    return out


@pytest.fixture()
def ds(template, tmp_path) -> Path:
    out = tmp_path / "ds"
    shutil.copytree(template, out, symlinks=True)
    return out


def _problems(root: Path, **kw) -> str:
    return "\n".join(verify_dataset(root, **kw).problems)


def _edit_meta(root: Path, i: int, **changes) -> Path:
    p = sample_paths(root, "train", i)["meta"]
    meta = read_meta(p)
    meta.update(changes)
    p.write_bytes(pickle.dumps(meta, protocol=2))
    return p


def _sample_error(root: Path, i: int, **kw) -> ObManSampleError:
    reader = SampleReader(root, "train", preload_meta=False, **kw)
    for k in range(N):  # the others read
        if k != i:
            reader[k]
    with pytest.raises(ObManSampleError) as e:
        reader[i]
    return e.value


# ------------------------------------------------------------------------------ paths
@pytest.mark.parametrize("name", ["/etc/passwd", "../../outside", "a/../../b", "", "C:\\x", "a\x00b"])
def test_names_from_data_files_must_stay_inside(tmp_path, name):
    with pytest.raises(UnsafePathError, match="leaves the folder"):
        Confined(tmp_path).join(tmp_path, name)
    assert Confined(tmp_path).join(tmp_path, "a/b.pkl") == tmp_path / "a" / "b.pkl"


def test_object_ids_that_leave_the_dataset_are_refused(ds, tmp_path):
    secret = tmp_path / "secret" / "models"
    secret.mkdir(parents=True)
    (secret / "surface_points.pkl").write_bytes(pickle.dumps(np.zeros((5, 3), np.float32)))
    meta = _edit_meta(ds, 1, class_id="../../secret", sample_id=".")
    err = _sample_error(ds, 1)
    assert f"{meta}: meta['class_id'] is '../../secret', not a folder name" in str(err)
    probs = _problems(ds)
    assert f"train/00000001: {meta}: meta['class_id'] is '../../secret'" in probs


def test_obj_path_absolute_or_elsewhere(ds):
    # An absolute obj_path (the original generator's, of its machine) is not read: the object is found
    # by class_id/sample_id as the loader finds it. A relative one that leaves the dataset is refused.
    _edit_meta(ds, 0, obj_path="/etc/passwd")
    _edit_meta(ds, 2, obj_path="../../../etc/passwd")
    probs = _problems(ds)
    assert "train/00000000" not in probs, probs
    assert "train/00000002" in probs and "obj_path" in probs and "leaves the folder" in probs


def test_a_symlinked_image_is_refused_unless_links_are_followed(ds, tmp_path):
    rgb = sample_paths(ds, "train", 1)["rgb"]
    outside = tmp_path / "elsewhere.jpg"
    shutil.copy(rgb, outside)
    rgb.unlink()
    rgb.symlink_to(outside)
    err = _sample_error(ds, 1)
    assert str(rgb) in str(err) and "symbolic link" in str(err) and "--follow-links" in str(err)
    assert "symbolic link" in _problems(ds)
    SampleReader(ds, "train", follow_links=True)[1]  # the user asked for links: it reads
    assert "symbolic link" not in _problems(ds, follow_links=True)


def test_a_symlinked_folder_is_refused(ds, tmp_path):
    segm = ds / "train" / "segm"
    moved = tmp_path / "segm_elsewhere"
    shutil.move(segm, moved)
    segm.symlink_to(moved, target_is_directory=True)
    reader = SampleReader(ds, "train")
    for k in range(N):
        with pytest.raises(ObManSampleError, match=f"passes through the symbolic link {segm};"):
            reader[k]
    assert f"passes through the symbolic link {segm};" in _problems(ds)
    SampleReader(ds, "train", follow_links=True)[0]


def test_fifos_and_devices_never_block_or_flood(ds):
    """A FIFO where a segmentation should be (nothing ever writes it: an open without O_NONBLOCK
    would hang) and a link to /dev/zero (a read would never end) are refused by name; run in a
    child with a deadline so a hang fails the test instead of stalling the suite."""
    segm = sample_paths(ds, "train", 1)["segm"]
    segm.unlink()
    os.mkfifo(segm)
    depth = sample_paths(ds, "train", 2)["depth_exr"]
    depth.unlink()
    depth.symlink_to("/dev/zero")
    code = (
        "import sys; from obman_gen.loader.read import SampleReader; from obman_gen.loader.errors import ObManSampleError\n"
        "from obman_gen.dataset.verify import verify_dataset\n"
        f"r = SampleReader({str(ds)!r}, 'train', preload_meta=False, follow_links=True)\n"
        "for k in (1, 2):\n"
        "    try: r[k]; print('read', k)\n"
        "    except ObManSampleError as e: print('ERR', e)\n"
        f"print('\\n'.join(verify_dataset({str(ds)!r}, follow_links=True).problems))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    out = res.stdout
    assert f"ERR sample 00000001: {segm}: is a FIFO, not a regular file" in out, out
    assert f"ERR sample 00000002: {depth}: is a character device, not a regular file" in out, out
    assert f"train/00000001: segm {segm}: is a FIFO" in out, out
    assert f"train/00000002: depth_exr {depth}: is a character device" in out, out


def test_oversized_files_are_refused_before_reading(ds):
    meta = sample_paths(ds, "train", 0)["meta"]
    with open(meta, "ab") as fh:  # a sparse 70 MB meta: refused by its size, never read
        fh.truncate(70 << 20)
    err = _sample_error(ds, 0)
    assert "more than the" in str(err) and str(meta) in str(err)


# ------------------------------------------------------------------------------ headers that lie
def _png_claiming(w: int, h: int) -> bytes:
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    chunk = lambda t, d: struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))  # noqa: E731
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b"")


def _jpeg_claiming(real: bytes, w: int, h: int) -> bytes:
    i = 2
    while real[i + 1] not in (0xC0, 0xC1, 0xC2):
        i += 2 + int.from_bytes(real[i + 2:i + 4], "big")
    return real[:i + 5] + struct.pack(">HH", h, w) + real[i + 9:]


def _peak_mb(reset: bool = False) -> float:
    """This process's peak resident memory (VmHWM); ``reset`` first lowers it to the current RSS (so an
    earlier test's peak cannot hide an allocation here)."""
    if reset:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) / 1024 for line in fh if line.startswith("VmHWM:"))


def test_images_claiming_65500_squared_are_refused_without_allocating(ds):
    before = _peak_mb(reset=True)
    with pytest.raises(DecodeError, match="65500×65500"):
        decode_color(_png_claiming(65500, 65500), ".png")
    rgb = sample_paths(ds, "train", 1)["rgb"]
    rgb.write_bytes(_jpeg_claiming(rgb.read_bytes(), 65500, 65500))
    err = _sample_error(ds, 1)
    assert "65500×65500" in str(err) and str(rgb) in str(err)
    assert "65500×65500" in _problems(ds)
    assert _peak_mb() - before < 200  # 65500² RGB would be 12 GB


def _exr_window(data: bytes, w: int, h: int) -> bytes:
    key = b"dataWindow\x00box2i\x00"
    i = data.index(key) + len(key) + 4  # after the attribute's size
    return data[:i] + struct.pack("<iiii", 0, 0, w - 1, h - 1) + data[i + 16:]


def test_an_exr_data_window_of_10e6_squared_is_refused_before_reading_pixels(ds):
    exr = sample_paths(ds, "train", 2)["depth_exr"]
    exr.write_bytes(_exr_window(exr.read_bytes(), 10 ** 6, 10 ** 6))
    before = _peak_mb(reset=True)
    with pytest.raises(DecodeError, match="1000000×1000000"):
        decode_exr(exr.read_bytes(), ("HO",))
    err = _sample_error(ds, 2)
    assert str(exr) in str(err) and "1000000×1000000" in str(err)
    assert f"{exr}: EXR data window declares 1000000×1000000" in _problems(ds)
    assert _peak_mb() - before < 200


class _Claims1e9:
    """Pickles as an ndarray whose state claims 10⁹ float64 elements but carries 32 bytes."""

    def __reduce__(self):
        from numpy.core import multiarray

        return (multiarray._reconstruct, (np.ndarray, (0,), b"b"),
                (1, (10 ** 9,), np.dtype("f8"), False, b"\0" * 32))


def test_pickled_arrays_that_lie_are_refused(ds):
    with pytest.raises(DecodeError, match="Python objects"):
        decode_pickle(pickle.dumps({"a": np.array([1, "x"], dtype=object)}), "t")
    before = _peak_mb(reset=True)
    with pytest.raises(ValueError, match="buffer size does not match"):
        decode_pickle(pickle.dumps({"coords_3d": _Claims1e9()}, protocol=2), "t")
    assert _peak_mb() - before < 100  # 10⁹ float64 would be 8 GB
    meta = _edit_meta(ds, 0, coords_3d=np.array([[0.1] * 3] * 21, dtype=object))
    err = _sample_error(ds, 0)
    assert str(meta) in str(err) and "Python objects" in str(err)
    assert "Python objects" in _problems(ds)
    deep: list = []
    for _ in range(60):
        deep = [deep]
    _edit_meta(ds, 0, coords_3d=np.zeros((21, 3), np.float32), extra=deep)
    assert "nested deeper" in str(_sample_error(ds, 0))


# ------------------------------------------------------------------------------ values that lie
@pytest.mark.parametrize("key, value, says", [
    ("coords_3d", "nan", "holds NaN or infinite values"),
    ("verts_3d", "inf", "holds NaN or infinite values"),
    ("verts_3d", "far", "beyond the physical range"),
    ("cam_intr", np.array([[-480.0, 0, 32], [0, 480, 32], [0, 0, 1]], np.float32), "focal lengths -480"),
    ("cam_intr", np.array([[480.0, 3, 32], [0, 480, 32], [0, 0, 2]], np.float32), "is not a pinhole camera"),
    ("affine_transform", "row", "last row"),
    ("obj_scale", -1.0, "must be positive"),
])
def test_values_that_lie_are_named_by_key(ds, key, value, says):
    meta = read_meta(sample_paths(ds, "train", 1)["meta"])
    if isinstance(value, str):
        arr = np.array(meta[key], np.float32)
        if value == "nan":
            arr[3, 1] = np.nan
        elif value == "inf":
            arr[7, 0] = np.inf
        elif value == "far":
            arr[0, 0] = 1e6
        elif value == "row":
            arr[3, 0] = 0.5
        value = arr
    path = _edit_meta(ds, 1, **{key: value})
    err = _sample_error(ds, 1)
    assert str(path) in str(err) and f"meta[{key!r}]" in str(err) and says in str(err)
    probs = _problems(ds)
    assert f"train/00000001: {path}: meta[{key!r}]" in probs and says in probs


def test_a_segmentation_value_no_label_has_is_named(ds):
    import cv2

    segm = sample_paths(ds, "train", 0)["segm"]
    img = cv2.imread(str(segm), cv2.IMREAD_UNCHANGED)
    img[0, 0, 0] = 77
    cv2.imwrite(str(segm), img)
    assert "train/00000000: segmentation has labels outside the ObMan set: [77]" in _problems(ds)
