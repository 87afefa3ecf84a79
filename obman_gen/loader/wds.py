"""Reading obman-gen's WebDataset shards (``obman-gen export --format webdataset``) into the very
samples :class:`~obman_gen.loader.read.SampleReader` and ``ObManDataset`` give.

The shards (written by :func:`obman_gen.export.webdataset.write_webdataset`) are plain tar files
``<split>-%06d.tar`` that the ``webdataset`` package streams from a local disk or object storage,
so a training job reads a dataset without a file per sample::

    from obman_gen.loader.wds import obman_webdataset, shard_urls
    ds = obman_webdataset(shard_urls("out/wds", "train"), mode="all", crop="hand", image_size=256)
    loader = torch.utils.data.DataLoader(ds, batch_size=32, num_workers=8, collate_fn=collate_obman)

Each item equals ``ObManDataset(root, split, mode, **options)[k]`` (same keys, dtypes, shapes and
values, random draws included: they come from ``default_rng([seed, epoch, sample_id, stream])``
as in the reader), in the order of the sorted sample ids when read by one process.

Format (version :data:`FORMAT_VERSION`). One sample = consecutive tar members named
``<split>/%08d.<ext>``; webdataset's key is the name up to the first dot of the basename
(``train/00000007``), the extension the rest. Members, in this order:

============================  =================================================================
``rgb.jpg``                   ``<split>/rgb/%08d.jpg``, the original bytes (no re-encoding)
``rgb_hand.jpg``              ``rgb_hand/``, original bytes
``rgb_obj.jpg``               ``rgb_obj/``, original bytes
``segm.png``                  ``segm/``, original bytes (3 channels HO, H, O as cv2 reads them)
``depth.png``                 ``depth/``, original bytes (8-bit depth)
``depth_exr.exr``             ``depth_exr/``, original bytes, only where the dataset has it
``meta.json``                 the meta's values that are not numpy: str, int, float (NaN as
                              ``NaN``), bool, None, lists (tuples become lists), dicts with str keys
``meta.npz``                  the meta's numpy arrays and numpy scalars (stored uncompressed; no
                              pickle: object arrays are never written). Scalars come back as numpy
                              scalars of their dtype; meta.json and meta.npz hold disjoint keys
``object.npz``                the sample's object in normalised model units: ``points`` (P,3)
                              float32 as ``ObjectStore.points`` gives them (outliers filtered),
                              ``vertices`` (N,3) float32 and ``faces`` (M,3) int64 (when exported
                              with the mesh). Absent when the dataset had no objects
============================  =================================================================

No member is ever a pickle, and this reader never unpickles or extracts anything to disk (member
names are only matched, never used as paths). The shards are treated as untrusted: every member's
size, every image's declared size (read from its header before decoding), every array's dtype
and declared shape (checked against its stored byte count before anything is allocated) and the
meta's fields are checked, and a bad sample raises :class:`ObManSampleError` naming the shard
member. :data:`LIMITS` holds the caps.

A plain ``webdataset.WebDataset(urls).decode()`` also reads the shards (``.json``/``.npz`` with
its built-in decoders, images as bytes or with an imagespec; decode ``segm.png`` with ``rgb8``,
which gives PIL's RGB order, i.e. channels O, H, HO), but only :class:`ObManDecoder` gives
ObManDataset's samples. Give it the raw samples (no ``.decode()`` before it).

Splitting: ``obman_webdataset`` splits shards over nodes (``webdataset.split_by_node``, by the
torch.distributed rank, or the ``RANK``/``WORLD_SIZE`` environment) and then over DataLoader
workers (``webdataset.split_by_worker``): each process reads whole shards, so each sample is read
exactly once per epoch when there are at least ``world_size × num_workers`` shards (fewer leave
processes idle, and webdataset raises "No samples found" in one with no shard; pass
``empty_check=False`` to allow that). Use ``ds.obman_decoder.set_epoch(e)`` before an epoch (with
``persistent_workers=False``, as for ObManDataset) to change the draws.

This module imports neither torch nor webdataset at import time.
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from obman_gen.dataset import decode as dataset_decode
from obman_gen.dataset.decode import DecodeError
from obman_gen.dataset.depth8 import decode_depth8
from obman_gen.dataset.npz import NpzError, read_npz
from obman_gen.dataset.layout import REQUIRED_META_KEYS
from obman_gen.loader.errors import ObManSampleError
from obman_gen.loader.index import ARRAY_FIELDS, FLOAT_FIELDS, STR_FIELDS, parse_meta
from obman_gen.loader.read import FIELDS, MODES, SampleReader, check_options

FORMAT_VERSION = 1
#: The extension of each member (without the sample key), in the order the writer puts them.
IMAGE_MEMBERS = {"rgb": "rgb.jpg", "rgb_hand": "rgb_hand.jpg", "rgb_obj": "rgb_obj.jpg",
                 "segm": "segm.png", "depth": "depth.png", "depth_exr": "depth_exr.exr"}
META_JSON, META_NPZ, OBJECT_NPZ = "meta.json", "meta.npz", "object.npz"
MEMBER_ORDER = (*IMAGE_MEMBERS.values(), META_JSON, META_NPZ, OBJECT_NPZ)
#: The sample key: ``<split>/<file number>`` (the writer writes 8 digits).
KEY_RE = re.compile(r"^(?:[A-Za-z0-9_-]+/)?(\d{1,12})$")
#: Caps on what an untrusted shard may make this reader decode or allocate.
LIMITS = {
    "member_bytes": 256 << 20,   # one tar member
    "array_bytes": 64 << 20,     # one array of an npz
    "npz_members": 512,          # arrays in one npz
    "image_side": 8192,          # an image's width or height
    "json_bytes": 16 << 20,      # meta.json
    "json_depth": 64,            # nesting of meta.json
}
#: Expected shapes of the added annotations' meta keys (None: any length; checked before use).
EXTRA_SHAPES: dict[str, tuple[int | None, ...]] = {
    "hand_obj_dist": (None,), "hand_contact": (None,), "obj_points_hand_dist": (None,),
    "keypoint_visibility": (21,), "keypoint_in_frame": (21,),
    "hand_box": (4,), "obj_box": (4,), "obj_box_amodal": (4,),
    "scene_id": (), "view_index": (), "views_per_scene": (), "world_to_cam": (4, 4),
    "sequence_id": (), "frame_index": (), "camera_index": (), "num_frames": (), "num_cameras": (), "fps": (),
    "obj_to_world": (4, 4),
}
_CODES = np.arange(256, dtype=np.uint8)


# ---------------------------------------------------------------------------------------- checks
class _Bad(Exception):
    """A member failed a check; turned into ObManSampleError with the sample and member."""


def _check_bytes(raw: dict[str, Any], ext: str, limits: dict[str, int]) -> bytes:
    data = raw[ext]
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise _Bad(f"is a {type(data).__name__}, not bytes: give the decoder raw samples (no .decode() before it)")
    if len(data) > limits["member_bytes"]:
        raise _Bad(f"{len(data)} bytes, over the {limits['member_bytes']}-byte limit")
    return bytes(data)


def decode_color(data: bytes, ext: str, limits: dict[str, int] = LIMITS) -> np.ndarray:
    """An 8-bit 3-channel image from its file bytes as ``cv2.imread(p, 1)`` (and so the reader)
    returns it: the dataset decoder's container and declared-size checks, ``limits['image_side']``."""
    try:
        return dataset_decode.decode_color(data, f".{ext}", limits["image_side"])
    except DecodeError as exc:
        raise _Bad(str(exc)) from None


def decode_exr_channel(data: bytes, channel: str, hw: tuple[int, int]) -> np.ndarray:
    """One channel of an EXR's bytes as (H,W) float32, as the reader's ``read_exr_channel`` reads it
    from the file; its header's data window must be ``hw`` (checked before the pixels are read)."""
    try:
        return dataset_decode.decode_exr(data, (channel,), hw)[channel]
    except DecodeError as exc:
        raise _Bad(str(exc)) from None


def load_npz(data: bytes, limits: dict[str, int] = LIMITS, keys: frozenset[str] | None = None) -> dict[str, np.ndarray]:
    """The arrays of a member's npz bytes (:func:`obman_gen.dataset.npz.read_npz`, under ``limits``)."""
    try:
        return read_npz(data, keys, limits["array_bytes"], limits["npz_members"])
    except NpzError as exc:
        raise _Bad(str(exc)) from None


def _json_depth(value: Any, limit: int, depth: int = 0) -> None:
    if depth > limit:
        raise _Bad(f"nested deeper than {limit}")
    if isinstance(value, dict):
        for v in value.values():
            _json_depth(v, limit, depth + 1)
    elif isinstance(value, list):
        for v in value:
            _json_depth(v, limit, depth + 1)


def load_meta(raw: dict[str, Any], limits: dict[str, int] = LIMITS, keys: frozenset[str] | None = None) -> dict[str, Any]:
    """The sample's raw meta dict (as the meta pickle held it, modulo the conversions in the module
    docstring) from its ``meta.json`` and ``meta.npz`` members; ``keys``: only these of the npz's
    arrays (the decoder reads those :func:`parse_meta` uses)."""
    try:
        text = _check_bytes(raw, META_JSON, limits)
        if len(text) > limits["json_bytes"]:
            raise _Bad(f"{META_JSON}: {len(text)} bytes (limit {limits['json_bytes']})")
        plain = json.loads(text.decode("utf-8"))
    except _Bad:
        raise
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise _Bad(f"{META_JSON}: not JSON ({type(exc).__name__}: {exc})") from None
    if not isinstance(plain, dict):
        raise _Bad(f"{META_JSON}: a {type(plain).__name__}, expected an object")
    _json_depth(plain, limits["json_depth"])
    try:
        arrays = load_npz(_check_bytes(raw, META_NPZ, limits), limits, keys)
    except _Bad as exc:
        raise _Bad(f"{META_NPZ}: {exc}") from None
    both = sorted(set(plain) & set(arrays))
    if both:
        raise _Bad(f"keys {both} are in both {META_JSON} and {META_NPZ}")
    meta = dict(plain)
    for k, a in arrays.items():
        meta[k] = a[()] if a.ndim == 0 else a  # numpy scalars as they were
    return meta


def load_object(raw: dict[str, Any], limits: dict[str, int] = LIMITS) -> tuple[np.ndarray, tuple | None]:
    """(points (P,3) float32, (vertices (N,3) float32, faces (M,3) int64) or None) of ``object.npz``."""
    try:
        arrays = load_npz(_check_bytes(raw, OBJECT_NPZ, limits), limits)
    except _Bad as exc:
        raise _Bad(f"{OBJECT_NPZ}: {exc}") from None
    pts = arrays.get("points")
    if pts is None or pts.dtype != np.float32 or pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise _Bad(f"{OBJECT_NPZ}: 'points' must be (P>0, 3) float32, got "
                   f"{None if pts is None else (pts.shape, str(pts.dtype))}")
    if "vertices" not in arrays and "faces" not in arrays:
        return pts, None
    v, f = arrays.get("vertices"), arrays.get("faces")
    if v is None or f is None or v.dtype != np.float32 or v.ndim != 2 or v.shape[1] != 3 or len(v) == 0 \
            or f.dtype != np.int64 or f.ndim != 2 or f.shape[1] != 3:
        raise _Bad(f"{OBJECT_NPZ}: 'vertices' must be (N>0,3) float32 and 'faces' (M,3) int64")
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise _Bad(f"{OBJECT_NPZ}: face indices out of range for {len(v)} vertices")
    return pts, (v, f)


# ---------------------------------------------------------------------------------------- decoder
class _SampleObject:
    """Stands in for ObjectStore inside the decoder: the one object the sample carries."""

    def __init__(self, points: np.ndarray | None, mesh: tuple[np.ndarray, np.ndarray] | None):
        self._points, self._mesh = points, mesh

    def points(self, class_id: str, sample_id: str, index: int) -> np.ndarray:
        return self._points

    def mesh(self, class_id: str, sample_id: str, index: int) -> tuple[np.ndarray, np.ndarray]:
        if self._mesh is None:
            raise ObManSampleError(f"sample {index:08d}: {OBJECT_NPZ} has no mesh (the shards were exported "
                                   f"without it): return_obj_mesh=True needs a mesh export", index=index)
        return self._mesh


class _ShardReader(SampleReader):
    """SampleReader's per-sample code (crops, augmentation, random draws, the key builders) run on
    a sample decoded from shard bytes instead of files. Never reads a file."""

    def __init__(self, mode: str = "all", image_size: int | tuple[int, int] | None = None, crop: str = "none",
                 augment: bool = False, n_obj_points: int = 600, seed: int = 0, use_exr_depth: bool = True,
                 return_obj_mesh: bool = False, with_depth: bool = True, with_segm: bool = True,
                 segmented_depth: bool = False, center_jitter: float = 0.1, scale_jitter: float = 0.15,
                 fields: tuple[str, ...] | list[str] = (), epoch: int = 0) -> None:
        # The same validation and attributes as SampleReader.__init__, minus everything that touches files.
        check_options(mode, crop, fields)
        self.fields, self.mode, self.crop = tuple(fields), mode, crop
        self.image_size = (image_size, image_size) if isinstance(image_size, int) else \
            (None if image_size is None else (int(image_size[0]), int(image_size[1])))
        self.augment, self.n_obj_points, self.seed, self.epoch = augment, int(n_obj_points), int(seed), int(epoch)
        self.return_obj_mesh, self.with_depth, self.with_segm = return_obj_mesh, with_depth, with_segm
        self.segmented_depth, self.use_exr_depth = segmented_depth, use_exr_depth
        self.center_jitter, self.scale_jitter = center_jitter, scale_jitter
        self.image_dir, self.channel, self.exr_channel, self.depth_prefix = MODES[mode]
        self.extra_keys = tuple(k for f in self.fields for k in FIELDS[f])
        #: the meta keys parse_meta reads (the npz's other arrays are skipped unread)
        self.meta_keys = frozenset((*(key for key, _, _ in ARRAY_FIELDS.values()), *FLOAT_FIELDS, *STR_FIELDS,
                                    *REQUIRED_META_KEYS, *self.extra_keys))
        self.objects = None
        self.hand_faces = {}

    def __len__(self) -> int:  # a stream: no length
        raise TypeError("a shard stream has no length")

    def __repr__(self) -> str:
        return (f"ObManDecoder(mode={self.mode!r}, image_size={self.image_size}, crop={self.crop!r}, "
                f"augment={self.augment}, fields={self.fields})")

    def build(self, raw: dict[str, Any], limits: dict[str, int]) -> dict[str, Any]:
        """The sample dict of one raw webdataset sample (``{'__key__': ..., '<ext>': bytes}``)."""
        key = raw.get("__key__")
        m = KEY_RE.match(key) if isinstance(key, str) else None
        if m is None:
            raise ObManSampleError(f"{raw.get('__url__', '<shard>')}: sample key {key!r} is not <split>/<number>")
        sid = int(m.group(1))
        where = f"{raw.get('__url__', '<shard>')}:{key}"
        try:
            meta = parse_meta(load_meta(raw, limits, self.meta_keys), sid, f"{where}.meta", self.extra_keys)
            for k in self.extra_keys:
                want, a = EXTRA_SHAPES.get(k), meta[k]
                if want is not None and (a.dtype.kind not in "biuf" or a.ndim != len(want) or any(
                        w is not None and s != w for s, w in zip(a.shape, want))):
                    raise _Bad(f"meta[{k!r}] is {a.dtype} {a.shape}, expected numbers of shape {want}")
            if self.mode != "hand":
                if OBJECT_NPZ not in raw:
                    raise _Bad(f"{OBJECT_NPZ} missing (the dataset was exported without objects; mode={self.mode!r} "
                               f"needs them)")
                self.objects = _SampleObject(*load_object(raw, limits))
            return self._assemble(raw, sid, meta, limits, where)
        except _Bad as exc:
            raise ObManSampleError.at(sid, where, str(exc)) from None  # the message names the member
        finally:
            self.objects = None

    def _member(self, raw: dict[str, Any], ext: str, sid: int, where: str, limits: dict[str, int]) -> bytes:
        if ext not in raw:
            raise ObManSampleError.at(sid, f"{where}.{ext}", "member missing")
        try:
            return _check_bytes(raw, ext, limits)
        except _Bad as exc:
            raise ObManSampleError.at(sid, f"{where}.{ext}", str(exc)) from None

    def _color(self, raw: dict[str, Any], ext: str, sid: int, where: str, limits: dict[str, int]) -> np.ndarray:
        data = self._member(raw, ext, sid, where, limits)
        try:
            return decode_color(data, ext.rsplit(".", 1)[1], limits)
        except _Bad as exc:
            raise ObManSampleError.at(sid, f"{where}.{ext}", str(exc)) from None

    def _depth(self, raw: dict[str, Any], sid: int, meta: dict[str, Any], shape: tuple[int, int], where: str,
               limits: dict[str, int]) -> np.ndarray:
        exr = IMAGE_MEMBERS["depth_exr"]
        if self.use_exr_depth and exr in raw:
            data = self._member(raw, exr, sid, where, limits)
            try:
                return decode_exr_channel(data, self.exr_channel, shape)
            except _Bad as exc:
                raise ObManSampleError.at(sid, f"{where}.{exr}", str(exc)) from None
        p = self.depth_prefix
        img = self._color(raw, IMAGE_MEMBERS["depth"], sid, where, limits)[..., self.channel]
        lut = decode_depth8(_CODES, meta[f"{p}depth_min"], meta[f"{p}depth_max"]).astype(np.float32)
        depth = lut[img]
        if depth.shape != shape:
            raise ObManSampleError.at(sid, f"{where}.{IMAGE_MEMBERS['depth']}", f"depth is {depth.shape}, the image {shape}")
        return depth

    def _assemble(self, raw: dict[str, Any], sid: int, meta: dict[str, Any], limits: dict[str, int],
                  where: str) -> dict[str, Any]:
        images = {"image": IMAGE_MEMBERS[self.image_dir], "segm": IMAGE_MEMBERS["segm"]}
        return self.build_sample(sid, meta, color=lambda name: self._color(raw, images[name], sid, where, limits),
                                 depth=lambda m, hw: self._depth(raw, sid, m, hw, where, limits),
                                 where=lambda name: f"{where}.{images[name]}")


class ObManDecoder:
    """Callable: one raw webdataset sample -> the dict ``SampleReader`` (numpy) gives for it.

    Arguments as :class:`~obman_gen.loader.read.SampleReader` (``mode``, ``image_size``, ``crop``,
    ``augment``, ``n_obj_points``, ``seed``, ``use_exr_depth``, ``return_obj_mesh``, ``with_depth``,
    ``with_segm``, ``segmented_depth``, ``center_jitter``, ``scale_jitter``, ``fields``), plus
    ``epoch`` (as ``set_epoch``) and ``limits`` (overrides of :data:`LIMITS`). The dataset-level
    options (``root``, ``split``, ``hand_model_dir``, ``shapenet_root``, ``preload_meta``) have no
    meaning here: the shards hold everything a sample needs. Picklable (spawned workers).
    """

    def __init__(self, mode: str = "all", *, epoch: int = 0, limits: dict[str, int] | None = None,
                 **options: Any) -> None:
        self.reader = _ShardReader(mode=mode, epoch=epoch, **options)
        unknown = set(limits or {}) - set(LIMITS)
        if unknown:
            raise ValueError(f"limits must be among {sorted(LIMITS)}, got {sorted(unknown)}")
        self.limits = {**LIMITS, **(limits or {})}

    def set_epoch(self, epoch: int) -> None:
        self.reader.set_epoch(epoch)

    @property
    def epoch(self) -> int:
        return self.reader.epoch

    def __call__(self, raw: dict[str, Any]) -> dict[str, Any]:
        return self.reader.build(raw, self.limits)

    def __repr__(self) -> str:
        return repr(self.reader)


def decode_sample(raw: dict[str, Any], mode: str = "all", **options: Any) -> dict[str, Any]:
    """One raw webdataset sample (``__key__`` plus ``<ext>: bytes``; e.g. an item of
    ``webdataset.WebDataset(urls, shardshuffle=False)``) as the dict of numpy arrays
    :class:`SampleReader` gives; ``options`` as :class:`ObManDecoder`. To decode many, make one
    ObManDecoder."""
    return ObManDecoder(mode, **options)(raw)


class _DecodeStage:
    """A pipeline stage: raw samples -> decoded ones (tensors with ``to_torch``), picklable. Not
    ``.map``: webdataset's map adds ``__key__`` to each result, and the items are to be exactly
    ObManDataset's (``index`` holds the file number)."""

    def __init__(self, decoder: ObManDecoder, to_torch: bool, handler: Callable[[Exception], bool] | None):
        self.decoder, self.to_torch, self.handler = decoder, to_torch, handler

    def __call__(self, source: Iterable[dict[str, Any]]) -> Iterable[dict[str, Any]]:
        convert = None
        if self.to_torch:
            from obman_gen.loader.dataset import to_torch as convert
        for raw in source:
            try:
                out = self.decoder(raw)
            except Exception as exc:
                if self.handler is None:
                    raise
                if self.handler(exc):  # webdataset's convention: True skips the sample, False ends the stream
                    continue
                break
            yield convert(out) if convert is not None else out


def obman_webdataset(urls: str | Iterable[str], mode: str = "all", to_torch: bool = True, *,
                     shardshuffle: int | bool = False, nodesplitter: Callable | None | str = "split_by_node",
                     workersplitter: Callable | None | str = "split_by_worker", handler: Callable | None = None,
                     webdataset_options: dict[str, Any] | None = None, **options: Any):
    """A ``webdataset.WebDataset`` over obman-gen shards whose items equal ``ObManDataset``'s
    (tensors via :func:`obman_gen.loader.dataset.to_torch`) or, with ``to_torch=False``,
    ``SampleReader``'s (numpy).

    ``urls``: shard paths/URLs, a list or a brace pattern (``"s3://b/train-{000000..000099}.tar"``,
    ``"pipe:aws s3 cp ... -"``; :func:`shard_urls` reads them from an export's index).
    ``options``: as :class:`ObManDecoder` (mode, crop, image_size, augment, fields, seed, epoch, ...).
    ``shardshuffle``: False keeps the shard order (items then come in the sorted sample-id order
    ObManDataset has, per process); a number shuffles shards with that buffer (webdataset's
    ``seed`` / ``detshuffle`` go in ``webdataset_options``). ``nodesplitter``/``workersplitter``:
    webdataset's splitters, by name or callable (see the module docstring; None: no split).
    ``handler``: an exception handler for the decoding step, as webdataset's (``wds.warn_and_continue``
    skips a bad sample; returning False or raising stops); default: raise.
    ``webdataset_options``: more ``WebDataset(...)`` arguments (``cache_dir``, ``empty_check``, ...).

    The returned pipeline has ``.obman_decoder`` (its :class:`ObManDecoder`: ``set_epoch``).
    Sizes vary with ``return_obj_mesh``: batch with ``collate_fn=collate_obman``.
    """
    from obman_gen.extras import require

    require("webdataset", "obman_webdataset")
    import webdataset as wds

    split_node = getattr(wds, nodesplitter) if isinstance(nodesplitter, str) else nodesplitter
    split_worker = getattr(wds, workersplitter) if isinstance(workersplitter, str) else workersplitter
    if isinstance(urls, (str, os.PathLike)):
        urls = os.fspath(urls)
    else:
        urls = [os.fspath(u) for u in urls]
    decoder = ObManDecoder(mode, **options)
    ds = wds.WebDataset(urls, shardshuffle=shardshuffle, nodesplitter=split_node, workersplitter=split_worker,
                        **(webdataset_options or {}))
    ds = ds.compose(_DecodeStage(decoder, to_torch, handler))
    ds.obman_decoder = decoder
    return ds


def index_path(out_dir: str | os.PathLike, split: str) -> Path:
    """The index JSON of ``split``'s shards in an export folder."""
    return Path(out_dir) / f"{split}.index.json"


def read_index(out_dir: str | os.PathLike, split: str) -> dict[str, Any]:
    """The parsed index JSON of an export (see :func:`obman_gen.export.webdataset.write_webdataset`)."""
    path = index_path(out_dir, split)
    index = json.loads(path.read_text())
    if index.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{path}: format_version {index.get('format_version')!r}, this reader reads {FORMAT_VERSION}")
    return index


def shard_urls(out_dir: str | os.PathLike, split: str, base: str | None = None) -> list[str]:
    """The shards of ``split`` listed by a complete export's index, as paths in ``out_dir`` or, with
    ``base`` (e.g. ``"s3://bucket/obman"`` or an ``https://`` prefix), as ``base/<name>``."""
    index = read_index(out_dir, split)
    if index.get("status") != "complete":
        raise ValueError(f"{index_path(out_dir, split)}: the export is {index.get('status')!r}; rerun it to finish")
    names = [s["name"] for s in index["shards"]]
    for n in names:
        if not re.fullmatch(r"[A-Za-z0-9_.-]+\.tar", n):
            raise ValueError(f"{index_path(out_dir, split)}: bad shard name {n!r}")
    if base is not None:
        return [f"{base.rstrip('/')}/{n}" for n in names]
    return [str(Path(out_dir) / n) for n in names]
