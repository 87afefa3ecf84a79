"""``--format webdataset``: the splits of an ObMan-layout dataset as tar shards of whole samples,
for ``webdataset.WebDataset(urls)`` to stream from object storage without a file per sample.

``write_webdataset(root, out_dir, split)`` (or ``splits=``, default every split) writes, per split,
``<out>/<split>-%06d.tar`` and the index ``<out>/<split>.index.json``. The member layout (one sample = consecutive members
``<split>/%08d.<ext>``: the original JPEG/PNG/EXR bytes, the meta as ``meta.json`` + ``meta.npz``,
the object as ``object.npz``; never a pickle) and its reader, whose items equal ``ObManDataset``'s,
are documented in :mod:`obman_gen.loader.wds`.

Guarantees:

- Plan: the split's sample ids (``meta/`` listing) sorted and cut into runs of
  ``samples_per_shard``; shard ``k`` holds run ``k``. Deterministic for a given dataset.
- Bytes: deterministic. Members in a fixed order, ustar headers with mtime 0, uid/gid 0, no user
  or group names, mode 0644; npz members with a fixed date. Two exports of one dataset are
  byte-identical, and so is a resumed one.
- Atomic, resumable: a shard is written to ``.<name>.tmp`` beside it, fsynced and renamed, so a
  shard under its final name is complete. A rerun with the same plan skips the complete shards
  (and deletes stale temporaries of killed runs); a different plan (dataset changed, other
  ``samples_per_shard`` or options) is refused unless ``overwrite=True``. One exporter per split
  and folder at a time (``.<split>.lock``).
- The index (``status`` ``incomplete`` until the last shard is written, then ``complete``) lists
  every shard (name, sample count, first/last id, bytes, sha256) and the source dataset's card
  (its sha256, ``plan_hash`` and ``obman_gen_version``).

Progress goes to the ``obman_gen.export.webdataset`` logger (a line per shard and a summary).
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import os
import tarfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import numpy as np

from obman_gen import __version__
from obman_gen.atomic import write_json
from obman_gen.checksums import sha256_file
from obman_gen.dataset.layout import SPLITS, sample_name, sample_paths
from obman_gen.dataset.npz import ARRAY_KINDS, npz_bytes
from obman_gen.errors import UserError
from obman_gen.loader.errors import DatasetNotFoundError, ObManSampleError
from obman_gen.confined import Confined
from obman_gen.loader.index import list_sample_ids, parse_meta, read_meta_file
from obman_gen.loader.io import read_bytes
from obman_gen.loader.objects import ObjectStore
from obman_gen.loader.wds import (FORMAT_VERSION, IMAGE_MEMBERS, META_JSON, META_NPZ, OBJECT_NPZ,
                                  index_path)
from obman_gen.locks import LockBusy, file_lock

log = logging.getLogger(__name__)

#: Fixed tar/zip header values (deterministic bytes).
TAR_MTIME, TAR_MODE = 0, 0o644
DEFAULT_SAMPLES_PER_SHARD = 1000


class ExportPlanError(UserError, ValueError):
    """The output folder holds another export of this split (a different plan)."""


class ExportBusyError(UserError, RuntimeError):
    """Another process is exporting this split into this folder."""


@dataclass
class SplitSummary:
    """What :func:`write_split` did for one split."""

    split: str
    shards: int            # in the plan
    shards_written: int    # this run
    shards_skipped: int    # complete from an earlier run
    samples: int           # in the plan
    samples_written: int   # this run
    bytes: int             # all shards
    bytes_written: int     # this run
    seconds: float
    index: str             # the index JSON

    @property
    def samples_per_s(self) -> float:
        return self.samples_written / self.seconds if self.seconds > 0 else float("nan")

    @property
    def mb_per_s(self) -> float:
        return self.bytes_written / 1e6 / self.seconds if self.seconds > 0 else float("nan")

    def line(self) -> str:
        return (f"{self.split}: {self.shards} shards ({self.shards_written} written, {self.shards_skipped} already "
                f"complete), {self.samples} samples, {self.bytes / 1e6:.1f} MB; wrote {self.samples_written} samples "
                f"in {self.seconds:.1f} s ({self.samples_per_s:.1f} samples/s, {self.mb_per_s:.1f} MB/s)")

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "samples_per_s": self.samples_per_s, "mb_per_s": self.mb_per_s}


@dataclass
class WebDatasetSummary(SplitSummary):
    """What :func:`write_webdataset` did: the totals over its splits (``split`` joins their names,
    ``index`` is the last one's) and each split's :class:`SplitSummary` in ``per_split``."""

    per_split: dict[str, SplitSummary] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        out = {k: v for k, v in super().as_dict().items() if k != "per_split"}
        return {**out, "per_split": {k: v.as_dict() for k, v in self.per_split.items()}}


# ---------------------------------------------------------------------------------------- encoding
def _plain(value: Any, where: str) -> Any:
    """A nested meta value as JSON-able Python (numpy scalars -> Python, arrays -> lists, tuples -> lists)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, np.generic):
        return _plain(value.item(), where)
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in ARRAY_KINDS - {"S"}:
            raise ValueError(f"meta{where}: a {value.dtype} array cannot be exported")
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise ValueError(f"meta{where}: key {k!r} is not a str (JSON keys are)")
            out[k] = _plain(v, f"{where}[{k!r}]")
        return out
    raise ValueError(f"meta{where}: a {type(value).__name__} cannot be exported without pickle")


def split_meta(meta: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """A raw meta dict -> (numpy arrays and scalars for meta.npz, the rest for meta.json).
    Raises ValueError naming a key whose value neither can hold (object arrays, non-str keys, ...)."""
    arrays: dict[str, np.ndarray] = {}
    plain: dict[str, Any] = {}
    for k, v in meta.items():
        if not isinstance(k, str):
            raise ValueError(f"meta key {k!r} is not a str")
        if isinstance(v, (np.ndarray, np.generic)) or isinstance(v, bytes):
            a = np.asarray(np.bytes_(v) if isinstance(v, bytes) else v)
            if a.dtype.hasobject or a.dtype.names is not None or a.dtype.kind not in ARRAY_KINDS:
                raise ValueError(f"meta[{k!r}]: a {a.dtype} array cannot be exported without pickle")
            arrays[k] = a
        else:
            plain[k] = _plain(v, f"[{k!r}]")
    return arrays, plain


def meta_members(meta: dict[str, Any]) -> dict[str, bytes]:
    """meta.json and meta.npz of a raw meta dict."""
    arrays, plain = split_meta(meta)
    text = json.dumps(plain, ensure_ascii=True, allow_nan=True, separators=(",", ":"))
    return {META_JSON: text.encode("ascii"), META_NPZ: npz_bytes(arrays)}


def object_member(points: np.ndarray, mesh: tuple[np.ndarray, np.ndarray] | None) -> bytes:
    arrays = {"points": np.asarray(points, np.float32)}
    if mesh is not None:
        arrays["vertices"] = np.asarray(mesh[0], np.float32)
        arrays["faces"] = np.asarray(mesh[1], np.int64)
    return npz_bytes(arrays)


def sample_members(root: Path, split: str, sid: int, objects: ObjectStore | None, include_mesh: bool = True,
                   include_exr: bool = True) -> list[tuple[str, bytes]]:
    """The (extension, bytes) members of sample ``sid`` in their tar order."""
    paths = sample_paths(root, split, sid)
    files = Confined(root)
    meta = read_meta_file(paths["meta"], sid, files)
    parsed = parse_meta(meta, sid, paths["meta"])  # refuse what the reader would refuse, now, not at training time
    members: list[tuple[str, bytes]] = []
    for name, ext in IMAGE_MEMBERS.items():
        path = paths[name]
        if name == "depth_exr" and (not include_exr or not path.is_file()):
            continue
        members.append((ext, read_bytes(path, sid, "exr" if name == "depth_exr" else "image", files)))
    try:
        members.extend(meta_members(meta).items())
    except ValueError as exc:
        raise ObManSampleError.at(sid, paths["meta"], str(exc)) from None
    if objects is not None:
        cid, oid = parsed["class_id"], parsed["sample_id"]
        pts = objects.points(cid, oid, sid)
        members.append((OBJECT_NPZ, object_member(pts, objects.mesh(cid, oid, sid) if include_mesh else None)))
    return members


def _tarinfo(name: str, size: int) -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.size, info.mtime, info.mode = size, TAR_MTIME, TAR_MODE
    info.uid = info.gid = 0
    info.uname = info.gname = ""
    info.type = tarfile.REGTYPE
    return info


# ---------------------------------------------------------------------------------------- plan
def shard_name(split: str, k: int) -> str:
    return f"{split}-{k:06d}.tar"


def plan_shards(ids: np.ndarray, samples_per_shard: int) -> list[np.ndarray]:
    """The sorted ids cut into runs of ``samples_per_shard`` (the last one shorter)."""
    ids = np.sort(np.asarray(ids, np.int64))
    return [ids[i:i + samples_per_shard] for i in range(0, len(ids), samples_per_shard)]


def _ids_sha(ids: np.ndarray) -> str:
    return hashlib.sha256(",".join(str(int(i)) for i in ids).encode()).hexdigest()


def _source(root: Path) -> dict[str, Any]:
    card = root / "dataset_card.json"
    if not card.is_file():  # the original ObMan, or a dataset whose render has not finished
        return {"dataset_card_sha256": None, "plan_hash": None, "obman_gen_version": None}
    try:
        data = json.loads(card.read_text())
    except ValueError:
        data = {}
    return {"dataset_card_sha256": sha256_file(card), "plan_hash": data.get("plan_hash"),
            "obman_gen_version": data.get("obman_gen_version")}


def _remove_stale(out_dir: Path, split: str) -> None:
    for tmp in out_dir.glob(f".{split}-*.tar.tmp"):
        log.info("removing %s (left by an export that did not finish)", tmp.name)
        tmp.unlink()


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_shard(path: Path, members: Iterator[tuple[str, bytes]]) -> tuple[int, str]:
    """Write the tar at ``path`` atomically from (member name, bytes); returns (bytes, sha256)."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "wb") as fh:
            with tarfile.open(fileobj=fh, mode="w", format=tarfile.USTAR_FORMAT) as tar:
                for name, data in members:
                    tar.addfile(_tarinfo(name, len(data)), io.BytesIO(data))
            fh.flush()
            os.fsync(fh.fileno())
        size, digest = tmp.stat().st_size, sha256_file(tmp)
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    finally:
        if tmp.exists():
            tmp.unlink()
    return size, digest


# ---------------------------------------------------------------------------------------- export
def write_webdataset(root: str | os.PathLike, out_dir: str | os.PathLike, split: str | None = None,
                     samples_per_shard: int = DEFAULT_SAMPLES_PER_SHARD, *, splits: Iterable[str] | None = None,
                     **options: Any) -> WebDatasetSummary:
    """Export splits of the dataset at ``root`` as webdataset shards in ``out_dir`` (see the module
    docstring; the reader is :func:`obman_gen.loader.wds.obman_webdataset`): ``split``, else each of
    ``splits``, else every split ``root`` has (train, val, test with a ``meta/`` folder). ``options``
    as :func:`write_split`. Returns the totals and each split's summary."""
    t0 = time.monotonic()
    root = Path(root)
    if split is not None:
        names = [split]
    elif splits is not None:
        names = list(splits)
    else:
        names = [s for s in SPLITS if sample_paths(root, s, 0)["meta"].parent.is_dir()
                 and len(list_sample_ids(sample_paths(root, s, 0)["meta"].parent))]
        if not names:
            raise DatasetNotFoundError(f"{root}: no split (train, val, test) with samples in its meta/")
    per = {name: write_split(root, out_dir, name, samples_per_shard, **options) for name in names}
    keys = ("shards", "shards_written", "shards_skipped", "samples", "samples_written", "bytes", "bytes_written")
    total = WebDatasetSummary(split="+".join(names), **{k: sum(getattr(p, k) for p in per.values()) for k in keys},
                              seconds=time.monotonic() - t0, index=per[names[-1]].index, per_split=per)
    if len(per) > 1:
        log.info("%s", total.line())
    return total


def write_split(root: str | os.PathLike, out_dir: str | os.PathLike, split: str = "train",
                samples_per_shard: int = DEFAULT_SAMPLES_PER_SHARD, *, include_mesh: bool = True,
                include_exr: bool = True, shapenet_root: str | os.PathLike | None = None,
                overwrite: bool = False, progress: Callable[[int, int], None] | None = None) -> SplitSummary:
    """Export ``split`` of the dataset at ``root`` as webdataset shards in ``out_dir``.

    ``samples_per_shard``: samples per tar (the last one holds the rest); aim for shards of
    100 MB-1 GB (a 256×256 sample with its EXR and object is ~0.2-0.4 MB) and at least
    ``nodes × workers`` of them. ``include_mesh``: put the object's mesh in each sample (needed for
    ``return_obj_mesh=True``; else only its surface points). ``include_exr``: the lossless depth
    (else readers decode the 8-bit PNG, as for the original ObMan). ``shapenet_root``: where the
    objects are when ``root`` has no ``objects/`` (as SampleReader); with neither, samples carry no
    object and the shards serve ``mode='hand'`` only. ``overwrite``: replace another export of this
    split in ``out_dir`` instead of refusing. ``progress(done, total)``: called after each shard.
    """
    t0 = time.monotonic()
    root, out_dir = Path(root), Path(out_dir)
    if samples_per_shard < 1:
        raise ValueError(f"samples_per_shard must be >= 1, got {samples_per_shard}")
    meta_dir = sample_paths(root, split, 0)["meta"].parent
    if not meta_dir.is_dir():
        raise DatasetNotFoundError(f"{meta_dir}: no such folder (dataset root {root}, split {split!r})")
    ids = list_sample_ids(meta_dir)
    if not len(ids):
        raise DatasetNotFoundError(f"{meta_dir}: no samples to export")
    objects_root = root / "objects"
    if not objects_root.is_dir():
        objects_root = Path(shapenet_root) if shapenet_root is not None else None
    if objects_root is None:
        log.warning("%s has no objects/ (and no shapenet_root): the shards carry no objects and serve mode='hand' only",
                    root)
    objects = ObjectStore(objects_root, files=Confined(root, roots=(objects_root,))) if objects_root is not None else None

    runs = plan_shards(ids, samples_per_shard)
    plan = {
        "format": "obman-gen webdataset", "format_version": FORMAT_VERSION, "split": split,
        "samples_per_shard": int(samples_per_shard), "n_samples": int(len(ids)), "key": f"{split}/%08d",
        "members": [*IMAGE_MEMBERS.values(), META_JSON, META_NPZ, *([OBJECT_NPZ] if objects else [])],
        "options": {"include_mesh": bool(include_mesh and objects is not None), "include_exr": bool(include_exr),
                    "objects": objects is not None},
        "source": _source(root),
        "shards": [{"name": shard_name(split, k), "n_samples": int(len(r)), "first_id": int(r[0]),
                    "last_id": int(r[-1]), "ids_sha256": _ids_sha(r)} for k, r in enumerate(runs)],
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    ipath = index_path(out_dir, split)
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(file_lock(out_dir / f".{split}.lock", blocking=False))
        except LockBusy as exc:
            raise ExportBusyError(f"{out_dir}: split {split!r} is being exported by {exc.holder or 'another process'}"
                                  f"; wait for it (a rerun afterwards resumes)") from None
        _remove_stale(out_dir, split)
        done: dict[str, dict[str, Any]] = {}
        old = None
        if ipath.is_file():
            try:
                old = json.loads(ipath.read_text())
            except ValueError:
                old = None
        planned_names = {s["name"] for s in plan["shards"]}
        present = sorted(p.name for p in out_dir.glob(f"{split}-*.tar"))
        same = old is not None and _plan_part(old) == _plan_part(plan)
        if not same and (old is not None or present):
            if not overwrite:
                why = "its index records another plan" if old is not None else f"it holds {len(present)} shards but no index"
                raise ExportPlanError(
                    f"{out_dir}: already holds an export of split {split!r} ({why}: the dataset, samples_per_shard "
                    f"or the options differ); use a new folder or overwrite=True (--overwrite) to replace it")
            for name in present:
                (out_dir / name).unlink()
            ipath.unlink(missing_ok=True)
            old, present = None, []
        if same:
            done = {s["name"]: s for s in old["shards"] if "sha256" in s}
        for name in present:
            if name not in planned_names:
                raise ExportPlanError(f"{out_dir / name}: a shard outside the plan of {ipath.name}")

        def save(status: str) -> None:
            shards = [{**s, **{k: done[s["name"]][k] for k in ("bytes", "sha256") if s["name"] in done}}
                      for s in plan["shards"]]
            total = sum(s.get("bytes", 0) for s in shards)
            write_json(ipath, {**plan, "status": status, "exporter_version": __version__, "bytes": total,
                               "shards": shards})

        save("incomplete")
        written = skipped = n_written = bytes_written = 0
        for k, (entry, run) in enumerate(zip(plan["shards"], runs)):
            path = out_dir / entry["name"]
            rec = done.get(entry["name"])
            if path.is_file() and rec is not None and rec["bytes"] != path.stat().st_size:
                log.warning("%s: %d bytes, its index says %d: writing it again", entry["name"], path.stat().st_size,
                            rec["bytes"])
                path.unlink()
            if path.is_file():
                if rec is None:  # renamed into place, but the run was killed before it updated the index
                    done[entry["name"]] = {"bytes": path.stat().st_size, "sha256": sha256_file(path)}
                skipped += 1
                log.info("%s: complete from an earlier run, skipped (%d/%d)", entry["name"], k + 1, len(runs))
            else:
                ts = time.monotonic()
                members = ((f"{split}/{sample_name(int(sid))}.{ext}", data)
                           for sid in run
                           for ext, data in sample_members(root, split, int(sid), objects, include_mesh, include_exr))
                size, digest = write_shard(path, members)
                done[entry["name"]] = {"bytes": size, "sha256": digest}
                written, n_written, bytes_written = written + 1, n_written + len(run), bytes_written + size
                dt = time.monotonic() - ts
                log.info("%s: %d samples, %.1f MB in %.1f s (%.0f samples/s) (%d/%d)", entry["name"], len(run),
                         size / 1e6, dt, len(run) / dt if dt > 0 else float("inf"), k + 1, len(runs))
            save("incomplete")
            if progress is not None:
                progress(k + 1, len(runs))
        save("complete")
    summary = SplitSummary(split=split, shards=len(runs), shards_written=written, shards_skipped=skipped,
                           samples=int(len(ids)), samples_written=n_written,
                           bytes=sum(d["bytes"] for d in done.values()), bytes_written=bytes_written,
                           seconds=time.monotonic() - t0, index=str(ipath))
    log.info("%s", summary.line())
    return summary


def _plan_part(index: dict[str, Any]) -> dict[str, Any]:
    """What must match for a rerun to reuse an index's complete shards."""
    keep = ("format", "format_version", "split", "samples_per_shard", "n_samples", "key", "members", "options", "source")
    shards = [{k: s.get(k) for k in ("name", "n_samples", "first_id", "last_id", "ids_sha256")}
              for s in index.get("shards", [])]
    return {**{k: index.get(k) for k in keep}, "shards": shards}
