"""``--format webdataset`` (obman_gen/export/webdataset.py, obman_gen/loader/wds.py): tar shards of
whole samples that the real ``webdataset`` package streams into exactly ObManDataset's samples.

The tar format itself (names, grouping, member order, headers, bytes) and the decoder's equality
with SampleReader are checked with ``tarfile`` alone, grouping members as webdataset 1.0.2 does,
so they hold where webdataset is not installed; only the streaming tests skip then."""
from __future__ import annotations

import importlib.util
import io
import json
import os
import re
import signal
import subprocess
import sys
import tarfile
import textwrap
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from obman_gen.atomic import write_pickle
from obman_gen.checksums import sha256_file
from obman_gen.dataset.fabricate import fabricate_dataset
from obman_gen.dataset.layout import sample_paths
from obman_gen.export.webdataset import ExportPlanError, write_webdataset
from obman_gen.loader.errors import ObManSampleError
from obman_gen.loader.read import FIELDS, SampleReader
from obman_gen.loader.wds import MEMBER_ORDER, ObManDecoder, decode_sample, read_index, shard_urls
from obman_gen.safe_pickle import safe_load



def _installed(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):  # blocked (sys.modules[name] = None) or a broken install
        return False


HAS_WDS = _installed("webdataset")
needs_wds = pytest.mark.skipif(not HAS_WDS, reason="webdataset is not installed (pip install webdataset)")
ALL_FIELDS = tuple(f for f in FIELDS if f != "sequence")  # a still dataset: every field but the clips'
IDS = [0, 1, 2, 3, 5, 8, 9]          # gaps, as the original ObMan has
ORIGINAL = (2, 5)                   # written the original generator's way: no EXR, Python 2 pickles
#: webdataset 1.0.2's split of a member name into key and extension (tariterators.base_plus_ext).
WDS_KEY = re.compile(r"^((?:.*/|)[^.]+)[.]([^/]*)$")
#: option sets every mode is compared under (crops, augmentation, draws, depth sources)
OPTIONS = [
    {},
    {"crop": "hand", "image_size": 32, "augment": True, "seed": 5, "epoch": 2, "return_obj_mesh": True,
     "n_obj_points": 50},
    {"crop": "object", "image_size": (24, 40), "segmented_depth": True, "use_exr_depth": False, "n_obj_points": 7},
    {"with_depth": False, "with_segm": False, "image_size": 40},
]


def _reader_options(opts: dict) -> tuple[dict, int]:
    opts = dict(opts)
    return opts, opts.pop("epoch", 0)


def add_fields(root: Path, ids) -> None:
    """Give fabricated samples obman-gen's added annotations (values of the right types and shapes;
    their meaning does not matter here), one box NaN as for an empty mask."""
    for i in ids:
        path = sample_paths(root, "train", i)["meta"]
        meta = safe_load(path)
        rng = np.random.default_rng(i)
        meta.update({
            "hand_obj_dist": rng.normal(size=778).astype(np.float32),
            "hand_contact": rng.uniform(size=778) < 0.1,
            "obj_points_hand_dist": rng.normal(size=3000).astype(np.float32),
            "keypoint_visibility": rng.integers(0, 5, 21).astype(np.uint8),
            "keypoint_in_frame": rng.uniform(size=21) < 0.9,
            "hand_box": np.array([3, 4, 30, 33], np.float32),
            "obj_box": np.full(4, np.nan, np.float32) if i % 2 else np.array([1, 2, 20, 21], np.float32),
            "obj_box_amodal": np.array([1, 2, 22, 25], np.float32),
            "scene_id": i // 2, "view_index": i % 2, "views_per_scene": 2,
            "world_to_cam": np.vstack([rng.normal(size=(3, 4)), [0.0, 0.0, 0.0, 1.0]]),
        })
        write_pickle(path, meta)


@pytest.fixture(scope="module")
def fab(tmp_path_factory):
    """A fabricated split mixing our samples and the original generator's, with gaps."""
    root = tmp_path_factory.mktemp("wds_fab") / "ds"
    fabricate_dataset(root, "train", IDS, size=48, original_ids=ORIGINAL)
    return root


@pytest.fixture(scope="module")
def fab_fields(tmp_path_factory):
    """Fabricated samples (ours) carrying the added annotations."""
    root = tmp_path_factory.mktemp("wds_fields") / "ds"
    fabricate_dataset(root, "train", range(5), size=40, seed=3)
    add_fields(root, range(5))
    return root


@pytest.fixture(scope="module")
def fab_shards(fab, tmp_path_factory):
    out = tmp_path_factory.mktemp("wds_fab_out")
    summary = write_webdataset(fab, out, "train", samples_per_shard=3)
    return out, summary


def read_tar_samples(path: Path) -> list[dict]:
    """The samples of a shard grouped as webdataset groups them (key = name up to the first dot of
    the basename, a new sample when the key changes), asserting each key's members are consecutive."""
    samples: list[dict] = []
    seen: set[str] = set()
    with tarfile.open(path) as tar:
        for m in tar:
            key, ext = WDS_KEY.match(m.name).groups()
            if not samples or samples[-1]["__key__"] != key:
                assert key not in seen, f"{m.name}: members of {key} are not consecutive"
                seen.add(key)
                samples.append({"__key__": key, "__url__": str(path)})
            assert ext not in samples[-1], f"{m.name}: repeated member"
            samples[-1][ext] = tar.extractfile(m).read()
    return samples


def assert_same(got: dict, want: dict) -> None:
    """Same keys, types, dtypes, shapes and values (NaN = NaN), numpy or torch."""
    assert set(got) == set(want), set(got) ^ set(want)
    for k, w in want.items():
        g = got[k]
        assert type(g) is type(w), (k, type(g), type(w))
        if hasattr(w, "numpy") and not isinstance(w, np.ndarray):  # a tensor
            assert g.dtype == w.dtype and tuple(g.shape) == tuple(w.shape), k
            g, w = g.numpy(), w.numpy()
        if isinstance(w, np.ndarray):
            assert g.dtype == w.dtype and g.shape == w.shape, (k, g.dtype, w.dtype, g.shape, w.shape)
            assert np.array_equal(g, w, equal_nan=w.dtype.kind == "f"), k
        else:
            assert g == w, k


# ---------------------------------------------------------------------------------------- the format
def test_tar_format_is_pinned_without_webdataset(fab, fab_shards):
    out, summary = fab_shards
    assert (summary.shards, summary.shards_written, summary.samples) == (3, 3, len(IDS))
    index = read_index(out, "train")
    assert index["status"] == "complete" and index["n_samples"] == len(IDS) and index["format_version"] == 1
    assert [s["name"] for s in index["shards"]] == [f"train-{k:06d}.tar" for k in range(3)]
    assert [s["n_samples"] for s in index["shards"]] == [3, 3, 1]
    assert index["source"]["dataset_card_sha256"] is None  # fabricated: no card
    assert index["bytes"] == sum(s["bytes"] for s in index["shards"])
    grouped_ids = []
    for entry, url in zip(index["shards"], shard_urls(out, "train")):
        path = Path(url)
        assert path.stat().st_size == entry["bytes"] and sha256_file(path) == entry["sha256"]
        with tarfile.open(path) as tar:
            members = tar.getmembers()
        for m in members:  # plain, deterministic, harmless entries
            assert m.isreg() and m.mtime == 0 and m.uid == m.gid == 0 and m.uname == m.gname == "" and m.mode == 0o644
            assert not m.name.startswith("/") and ".." not in m.name.split("/")
            assert re.fullmatch(r"train/\d{8}\.[a-z_]+\.(jpg|png|exr|json|npz)", m.name), m.name
        raw = path.read_bytes()
        assert raw[257:263] == b"ustar\x00"  # POSIX ustar headers (no pax records with times)
        samples = read_tar_samples(path)
        ids = [int(s["__key__"].split("/")[1]) for s in samples]
        assert (ids[0], ids[-1], len(ids)) == (entry["first_id"], entry["last_id"], entry["n_samples"])
        grouped_ids += ids
        for s in samples:
            sid = int(s["__key__"].split("/")[1])
            paths = sample_paths(fab, "train", sid)
            exts = [e for e in s if not e.startswith("__")]
            want = [e for e in MEMBER_ORDER if e != "depth_exr.exr" or paths["depth_exr"].is_file()]
            assert exts == want, (sid, exts)
            assert ("depth_exr.exr" in s) == (sid not in ORIGINAL)
            for name in ("rgb", "rgb_hand", "rgb_obj", "segm", "depth", "depth_exr"):
                ext = f"{name}.{paths[name].suffix[1:]}"
                if ext in s:  # the original bytes, not re-encoded
                    assert s[ext] == paths[name].read_bytes(), (sid, ext)
            # meta.json + meta.npz (np.load without pickle) are the meta pickle's content
            meta = safe_load(paths["meta"])
            plain = json.loads(s["meta.json"])
            with np.load(io.BytesIO(s["meta.npz"]), allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            assert set(plain) | set(arrays) == set(meta) and not set(plain) & set(arrays)
            for k, a in arrays.items():
                assert np.array_equal(a, np.asarray(meta[k]), equal_nan=a.dtype.kind == "f") and a.dtype == np.asarray(meta[k]).dtype, k
            for k, v in plain.items():
                assert json.dumps(v, sort_keys=True) == json.dumps(meta[k], sort_keys=True, default=list), k
            with np.load(io.BytesIO(s["object.npz"]), allow_pickle=False) as z:
                assert sorted(z.files) == ["faces", "points", "vertices"]
                assert z["points"].dtype == np.float32 and z["faces"].dtype == np.int64
    assert grouped_ids == IDS  # every sample once, in sorted order, shard k = run k


@pytest.mark.parametrize("mode", ["all", "hand", "obj"])
def test_decoded_shards_equal_sample_reader(fab, fab_shards, mode):
    """Each sample of the shards, grouped with tarfile and decoded by decode_sample, is exactly
    SampleReader's (numpy): every mode and option set, random draws included."""
    out, _ = fab_shards
    raws = [s for url in shard_urls(out, "train") for s in read_tar_samples(Path(url))]
    for opts in OPTIONS:
        ropts, epoch = _reader_options(opts)
        reader = SampleReader(fab, "train", mode=mode, **ropts)
        reader.set_epoch(epoch)
        decoder = ObManDecoder(mode, **opts)
        assert len(raws) == len(reader)
        for k, raw in enumerate(raws):
            assert_same(decoder(raw), reader[k])


def test_added_fields_decode_equal(fab_fields, tmp_path):
    write_webdataset(fab_fields, tmp_path, "train", samples_per_shard=2)
    raws = [s for url in shard_urls(tmp_path, "train") for s in read_tar_samples(Path(url))]
    for mode in ("all", "hand", "obj"):
        for opts in OPTIONS[:3]:
            ropts, epoch = _reader_options(opts)
            reader = SampleReader(fab_fields, "train", mode=mode, fields=ALL_FIELDS, **ropts)
            reader.set_epoch(epoch)
            for k, raw in enumerate(raws):
                got = decode_sample(raw, mode, fields=ALL_FIELDS, **opts)
                assert_same(got, reader[k])
                assert "joints_visibility" in got and "world_to_cam" in got


def test_hand_only_export_without_objects(fab, tmp_path):
    """A dataset whose objects are elsewhere (shapenet_root) or absent: with shapenet_root the
    object comes along; with neither, the shards serve mode='hand' and say so for the others."""
    ds = tmp_path / "ds"
    fabricate_dataset(ds, "train", range(2), size=40, shapenet_root=tmp_path / "ShapeNetCore.v2")
    write_webdataset(ds, tmp_path / "a", "train", shapenet_root=tmp_path / "ShapeNetCore.v2")
    raw = read_tar_samples(Path(shard_urls(tmp_path / "a", "train")[0]))[1]
    reader = SampleReader(ds, "train", shapenet_root=tmp_path / "ShapeNetCore.v2", return_obj_mesh=True)
    assert_same(decode_sample(raw, "all", return_obj_mesh=True), reader[1])
    write_webdataset(ds, tmp_path / "b", "train", include_mesh=False)
    raw = read_tar_samples(Path(shard_urls(tmp_path / "b", "train")[0]))[0]
    assert "object.npz" not in raw
    assert_same(decode_sample(raw, "hand"), SampleReader(ds, "train", mode="hand")[0])
    with pytest.raises(ObManSampleError, match="without objects"):
        decode_sample(raw, "all")


# ---------------------------------------------------------------------------------------- determinism, resume
def _tree(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if not p.name.startswith(".")}


def test_two_exports_are_byte_identical(fab, fab_shards, tmp_path):
    out, _ = fab_shards
    for p in (fab / "train").rglob("*"):  # file times must not reach the bytes
        os.utime(p, (1_000_000, 1_000_000))
    write_webdataset(fab, tmp_path, "train", samples_per_shard=3)
    a, b = _tree(out), _tree(tmp_path)
    assert list(a) == ["train-000000.tar", "train-000001.tar", "train-000002.tar", "train.index.json"]
    assert a == b
    again = write_webdataset(fab, tmp_path, "train", samples_per_shard=3)  # nothing to do
    assert (again.shards_written, again.shards_skipped, again.samples_written) == (0, 3, 0)
    assert _tree(tmp_path) == a


_KILLED_RUN = textwrap.dedent("""
    import sys, time
    import obman_gen.export.webdataset as w
    real = w.sample_members
    def slow(root, split, sid, *a):
        if sid == int(sys.argv[3]):
            time.sleep(120)  # killed here, in the middle of the shard
        return real(root, split, sid, *a)
    w.sample_members = slow
    w.write_webdataset(sys.argv[1], sys.argv[2], "train", samples_per_shard=3)
""")


def test_killed_export_resumes_to_identical_bytes(fab, fab_shards, tmp_path):
    ref, _ = fab_shards
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_RUN, str(fab), str(out), "5"])  # 5: 2nd sample of shard 1
    tmp = out / ".train-000001.tar.tmp"
    try:
        deadline = time.monotonic() + 120
        while not tmp.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.3)
        assert proc.poll() is None and tmp.exists(), "the export did not reach shard 1"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert tmp.exists() and (out / "train-000000.tar").is_file() and not (out / "train-000001.tar").exists()
    assert read_index(out, "train")["status"] == "incomplete"
    summary = write_webdataset(fab, out, "train", samples_per_shard=3)
    assert (summary.shards_skipped, summary.shards_written, summary.samples_written) == (1, 2, 4)
    assert not tmp.exists()
    assert _tree(out) == _tree(ref)

    # a shard renamed into place whose index entry was never written (killed in between) is kept
    index = json.loads((out / "train.index.json").read_text())
    for s in index["shards"][2:]:
        s.pop("bytes"), s.pop("sha256")
    index["status"] = "incomplete"
    (out / "train.index.json").write_text(json.dumps(index))
    (out / "train-000001.tar").unlink()
    summary = write_webdataset(fab, out, "train", samples_per_shard=3)
    assert (summary.shards_skipped, summary.shards_written) == (2, 1)
    assert _tree(out) == _tree(ref)


def test_another_plan_is_refused_unless_overwrite(fab, fab_shards, tmp_path):
    write_webdataset(fab, tmp_path, "train", samples_per_shard=3)
    with pytest.raises(ExportPlanError, match="another plan"):
        write_webdataset(fab, tmp_path, "train", samples_per_shard=2)
    with pytest.raises(ExportPlanError, match="another plan"):
        write_webdataset(fab, tmp_path, "train", samples_per_shard=3, include_mesh=False)
    summary = write_webdataset(fab, tmp_path, "train", samples_per_shard=5, overwrite=True)
    assert summary.shards == 2 and sorted(p.name for p in tmp_path.glob("*.tar")) == ["train-000000.tar",
                                                                                      "train-000001.tar"]
    (tmp_path / "train.index.json").unlink()
    with pytest.raises(ExportPlanError, match="no index"):
        write_webdataset(fab, tmp_path, "train", samples_per_shard=5)


def test_every_split_and_the_summary(tmp_path):
    """splits=None exports every split with samples (as `obman-gen export --format webdataset` does);
    the summary has totals, each split's numbers, and is JSON; a second exporter of a split waits its turn."""
    from obman_gen.export.webdataset import ExportBusyError
    from obman_gen.locks import file_lock

    ds = tmp_path / "ds"
    fabricate_dataset(ds, "train", range(3), size=40)
    fabricate_dataset(ds, "test", range(2), size=40, seed=1)
    (ds / "val" / "meta").mkdir(parents=True)  # present but empty: skipped
    summary = write_webdataset(ds, tmp_path / "out", samples_per_shard=2)
    assert summary.split == "train+test" and list(summary.per_split) == ["train", "test"]
    assert (summary.shards, summary.samples) == (3, 5) and summary.samples_per_s > 0
    assert summary.bytes == sum(read_index(tmp_path / "out", s)["bytes"] for s in ("train", "test"))
    d = json.loads(json.dumps(summary.as_dict()))
    assert d["per_split"]["test"]["samples"] == 2 and d["samples_written"] == 5
    test_urls = shard_urls(tmp_path / "out", "test", base="s3://bucket/obman")
    assert test_urls == ["s3://bucket/obman/test-000000.tar"]
    with file_lock(tmp_path / "out" / ".train.lock"):
        with pytest.raises(ExportBusyError, match="being exported by pid"):
            write_webdataset(ds, tmp_path / "out", "train", samples_per_shard=2)


# ---------------------------------------------------------------------------------------- untrusted shards
def _npy(header: dict, body: bytes) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    return buf.getvalue() + body


def _npz(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return buf.getvalue()


def test_hostile_members_are_refused_without_allocating_or_unpickling(fab_shards, tmp_path):
    out, _ = fab_shards
    good = read_tar_samples(Path(shard_urls(out, "train")[0]))[0]
    decode_sample(good)  # the untouched sample decodes

    def refused(match: str, **members) -> None:
        with pytest.raises(ObManSampleError, match=match):
            decode_sample({**good, **members})

    # an array header claiming 4 TB: refused from the header, nothing allocated
    huge = _npy({"descr": "<f4", "fortran_order": False, "shape": (10 ** 12,)}, b"\0" * 16)
    refused("needs 4000000000000 bytes", **{"object.npz": _npz({"points.npy": huge})})
    # a pickled object array that would run code: refused by dtype, never unpickled
    marker = tmp_path / "pwned"
    import pickle

    class Boom:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    payload = pickle.dumps(Boom())
    obj = _npy({"descr": "|O", "fortran_order": False, "shape": (1,)}, payload)
    refused("not allowed", **{"meta.npz": _npz({"coords_2d.npy": obj})})
    assert not marker.exists()
    # a member that is not an array file, and a duplicate/odd name
    refused("unexpected npz member", **{"object.npz": _npz({"../../evil.npy": huge})})
    # a JPEG declaring 60000×60000 pixels: refused from its header, before decoding
    jpg = bytearray(good["rgb.jpg"])
    i = next(i for i in range(2, len(jpg) - 1) if jpg[i] == 0xFF and jpg[i + 1] in (0xC0, 0xC2))
    jpg[i + 5:i + 9] = (60000).to_bytes(2, "big") * 2
    refused("60000×60000", **{"rgb.jpg": bytes(jpg)})
    refused("truncated JPEG", **{"rgb.jpg": good["rgb.jpg"][:-100]})
    refused("not JSON", **{"meta.json": b"{not json"})
    refused("expected an object", **{"meta.json": b"[1, 2]"})
    deep: list = []
    for _ in range(100):
        deep = [deep]
    refused("nested deeper", **{"meta.json": json.dumps({"x": deep}).encode()})
    meta_bad = json.loads(good["meta.json"])
    meta_bad["side"] = "middle"
    refused("expected 'right' or 'left'", **{"meta.json": json.dumps(meta_bad).encode()})
    refused("not bytes", **{"segm.png": np.zeros((4, 4, 3), np.uint8)})
    small = ObManDecoder(limits={"member_bytes": 1000})
    with pytest.raises(ObManSampleError, match="limit"):
        small(good)
    for key in ("../../etc/passwd", "/abs/00000001", "train/0000x"):
        with pytest.raises(ObManSampleError, match="is not <split>/<number>"):
            decode_sample({**good, "__key__": key})
    missing = {k: v for k, v in good.items() if k != "segm.png"}
    with pytest.raises(ObManSampleError, match="segm.png: member missing"):
        decode_sample(missing)
    assert_same(decode_sample(missing, with_segm=False), decode_sample(good, with_segm=False))


def test_missing_webdataset_is_one_line_naming_the_install(fab_shards, monkeypatch):
    from obman_gen.extras import MissingExtraError
    from obman_gen.loader.wds import obman_webdataset

    monkeypatch.setitem(sys.modules, "webdataset", None)  # as where it is not installed

    with pytest.raises(MissingExtraError, match=r"pip install 'obman-gen\[webdataset\]'"):
        obman_webdataset(shard_urls(fab_shards[0], "train"))


def test_reader_module_imports_neither_torch_nor_webdataset():
    code = ("import sys, obman_gen.loader.wds, obman_gen.export.webdataset; "
            "print(sorted(m for m in ('torch', 'webdataset') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


# ---------------------------------------------------------------------------------------- webdataset streaming
@needs_wds
@pytest.mark.parametrize("mode", ["all", "hand", "obj"])
def test_webdataset_streams_every_sample_equal_to_obman_dataset(fab, fab_shards, mode):
    pytest.importorskip("torch")
    from obman_gen.loader.dataset import ObManDataset
    from obman_gen.loader.wds import obman_webdataset

    out, _ = fab_shards
    for opts in OPTIONS:
        ropts, epoch = _reader_options(opts)
        ds = ObManDataset(fab, "train", mode=mode, **ropts)
        ds.set_epoch(epoch)
        stream = list(obman_webdataset(shard_urls(out, "train"), mode=mode, **opts))
        assert len(stream) == len(ds)
        for k, got in enumerate(stream):
            assert_same(got, ds[k])
    # also numpy items, and a brace pattern as object storage is addressed
    reader = SampleReader(fab, "train", mode=mode)
    stream = obman_webdataset(str(out / "train-{000000..000002}.tar"), mode=mode, to_torch=False)
    items = list(stream)
    assert len(items) == len(reader) and all(assert_same(x, reader[k]) is None for k, x in enumerate(items))


@needs_wds
def test_added_fields_stream_equal(fab_fields, tmp_path):
    pytest.importorskip("torch")
    from obman_gen.loader.dataset import ObManDataset
    from obman_gen.loader.wds import obman_webdataset

    write_webdataset(fab_fields, tmp_path, "train", samples_per_shard=2)
    for mode in ("all", "hand", "obj"):
        ds = ObManDataset(fab_fields, "train", mode=mode, fields=ALL_FIELDS, crop="hand", image_size=32)
        stream = list(obman_webdataset(shard_urls(tmp_path, "train"), mode=mode, fields=ALL_FIELDS, crop="hand",
                                       image_size=32))
        assert len(stream) == len(ds)
        for k, got in enumerate(stream):
            assert_same(got, ds[k])


@needs_wds
def test_dataloader_workers_and_nodes_read_every_sample_once(fab, fab_shards, monkeypatch):
    """Two DataLoader workers split the shards (split_by_worker); two nodes (RANK/WORLD_SIZE, as
    torch.distributed sets them) split them first (split_by_node): together every sample once."""
    torch = pytest.importorskip("torch")
    from obman_gen.loader.collate import collate_obman
    from obman_gen.loader.dataset import ObManDataset
    from obman_gen.loader.wds import obman_webdataset

    out, _ = fab_shards
    opts = {"crop": "hand", "image_size": 32, "augment": True, "seed": 1, "return_obj_mesh": True}
    ds = ObManDataset(fab, "train", **opts)
    want = {int(ds.ids[k]): ds[k] for k in range(len(ds))}
    stream = obman_webdataset(shard_urls(out, "train"), **opts)
    loader = torch.utils.data.DataLoader(stream, batch_size=None, num_workers=2)
    got = [s for s in loader]
    assert sorted(s["index"] for s in got) == sorted(want)
    for s in got:
        assert_same(s, want[s["index"]])
    # batches through collate_obman, as ObManDataset.loader gives them
    loader = torch.utils.data.DataLoader(stream, batch_size=2, num_workers=2, collate_fn=collate_obman)
    n = 0
    for batch in loader:
        for j, sid in enumerate(batch["index"].tolist()):
            assert torch.equal(batch["image"][j], want[sid]["image"])
            assert torch.equal(batch["obj_verts"][j], want[sid]["obj_verts"])
            n += 1
    assert n == len(want)
    # nodes
    seen = []
    for rank in (0, 1):
        monkeypatch.setenv("RANK", str(rank))
        monkeypatch.setenv("WORLD_SIZE", "2")
        part = [s["index"] for s in obman_webdataset(shard_urls(out, "train"), **opts)]
        assert part and not set(part) & set(seen)
        seen += part
    assert sorted(seen) == sorted(want)


@needs_wds
def test_epochs_change_draws_as_in_obman_dataset(fab, fab_shards):
    pytest.importorskip("torch")
    from obman_gen.loader.dataset import ObManDataset
    from obman_gen.loader.wds import obman_webdataset

    out, _ = fab_shards
    ds = ObManDataset(fab, "train", augment=True, crop="hand", image_size=32)
    stream = obman_webdataset(shard_urls(out, "train"), augment=True, crop="hand", image_size=32)
    first = next(iter(stream))["obj_points"]
    for epoch in (0, 3):
        ds.set_epoch(epoch)
        stream.obman_decoder.set_epoch(epoch)
        for k, got in enumerate(stream):
            assert_same(got, ds[k])
    assert not np.array_equal(next(iter(stream))["obj_points"].numpy(), first.numpy())


# ---------------------------------------------------------------------------------------- a real render
@pytest.mark.slow
@pytest.mark.timeout(900)
@needs_wds
def test_rendered_dataset_streams_equal_with_fields(planned, tmp_path):
    """A tiny Blender render (EXR depth, every added annotation): every sample, every mode, with
    fields, streams equal to ObManDataset."""
    pytest.importorskip("bpy")
    pytest.importorskip("torch")
    from obman_gen.loader.dataset import ObManDataset
    from obman_gen.loader.wds import obman_webdataset
    from tiny_pipeline import render_shard0, shard_cfg

    out = tmp_path / "ds"
    summary = render_shard0(shard_cfg(planned, out, n=3))
    assert summary.rendered == 3 and not summary.failed
    write_webdataset(out, tmp_path / "wds", "train", samples_per_shard=2)
    index = read_index(tmp_path / "wds", "train")
    assert index["source"]["dataset_card_sha256"] == sha256_file(out / "dataset_card.json")
    assert index["source"]["plan_hash"] == json.loads((out / "dataset_card.json").read_text())["plan_hash"]
    for mode in ("all", "hand", "obj"):
        for opts in ({"fields": ALL_FIELDS}, {"fields": ALL_FIELDS, "crop": "object", "image_size": 32,
                                                "augment": True, "return_obj_mesh": True}):
            ds = ObManDataset(out, "train", mode=mode, **opts)
            stream = list(obman_webdataset(shard_urls(tmp_path / "wds", "train"), mode=mode, **opts))
            assert len(stream) == len(ds) == 3
            for k, got in enumerate(stream):
                assert_same(got, ds[k])


def test_clip_frames_stream_with_their_sequence_keys(tmp_path):
    """A sequence dataset's frames through webdataset shards: the 'sequence' field (ints, fps, the
    clip's poses, the phase string) decodes exactly as SampleReader reads it."""
    from obman_gen.dataset.fabricate import fabricate_sequence_dataset

    root = tmp_path / "clips"
    fabricate_sequence_dataset(root, clips=2, frames=3, cameras=2, size=64)
    write_webdataset(root, tmp_path / "wds", "train", samples_per_shard=5)
    raws = [s for url in shard_urls(tmp_path / "wds", "train") for s in read_tar_samples(Path(url))]
    reader = SampleReader(root, "train", fields=("sequence",))
    assert len(raws) == len(reader) == 12
    for k, raw in enumerate(raws):
        got = decode_sample(raw, "all", fields=("sequence",))
        assert_same(got, reader[k])
        assert (got["sequence_id"], got["camera_index"], got["frame_index"]) == (k // 6, (k // 3) % 2, k % 3)
        assert isinstance(got["phase"], str) and got["obj_to_world"].shape == (4, 4)
