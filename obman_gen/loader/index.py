"""The per-split index: which samples exist and their parsed meta constants.

Built once per split (one ``listdir`` of ``meta/`` and, by default, one read of each
meta pickle), held in memory as stacked numpy arrays. Stacked arrays (not lists of
per-sample objects) matter for DataLoader workers: after ``fork`` a worker touching a
sample only reads the array's pages, so the parent's memory stays shared instead of
being copied page by page through Python reference counts.
"""
from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from obman_gen.confined import Confined
from obman_gen.dataset.decode import decode_pickle
from obman_gen.dataset.layout import REQUIRED_META_KEYS
from obman_gen.dataset.values import value_problems
from obman_gen.loader.errors import ObManSampleError
from obman_gen.loader.io import read_bytes

_META_NAME = re.compile(r"^(\d+)\.pkl$")

#: Array fields of a parsed meta: name -> (meta key, dtype, shape or None for variable).
ARRAY_FIELDS: dict[str, tuple[str, type, tuple[int, ...] | None]] = {
    "coords_2d": ("coords_2d", np.float32, (21, 2)),
    "coords_3d": ("coords_3d", np.float32, (21, 3)),
    "verts_3d": ("verts_3d", np.float32, None),
    "hand_pose": ("hand_pose", np.float32, (48,)),
    "pca_pose": ("pca_pose", np.float32, (45,)),
    "shape": ("shape", np.float32, (10,)),
    "affine_transform": ("affine_transform", np.float32, (4, 4)),
    "cam_intr": ("cam_intr", np.float32, (3, 3)),
}
FLOAT_FIELDS = ("obj_scale", "depth_min", "depth_max", "hand_depth_min", "hand_depth_max",
                "obj_depth_min", "obj_depth_max", "grasp_quality", "grasp_epsilon", "grasp_volume")
STR_FIELDS = ("side", "class_id", "sample_id")
_OPTIONAL = {"shape", "cam_intr", "grasp_quality", "grasp_epsilon", "grasp_volume"}


def list_sample_ids(folder: str | os.PathLike) -> np.ndarray:
    """Sorted sample ids (int64) of the ``<int>.pkl`` files in ``folder``.

    Other names (the writer's hidden ``.<name>.tmp`` files, stray files) are ignored;
    ids may have gaps (the original generator deleted rejected frames).
    """
    ids = [int(m.group(1)) for n in os.listdir(folder) if (m := _META_NAME.match(n))]
    return np.array(sorted(ids), dtype=np.int64)


def list_file_ids(folder: str | os.PathLike, ext: str) -> np.ndarray:
    """Sorted ids of ``<int>.<ext>`` files in ``folder`` (empty if it does not exist)."""
    if not os.path.isdir(folder):
        return np.zeros(0, dtype=np.int64)
    pat = re.compile(rf"^(\d+)\.{re.escape(ext)}$")
    return np.array(sorted(int(m.group(1)) for n in os.listdir(folder) if (m := pat.match(n))), dtype=np.int64)


def read_meta_file(path: str | os.PathLike, index: int, files: Confined | None = None) -> dict[str, Any]:
    """Unpickle one meta file (restricted: numpy and containers only; ``latin1`` reads Python 2 pickles),
    read through ``files`` (the dataset's :class:`Confined`; default: confined to the file's folder)."""
    path = Path(path)
    data = read_bytes(path, index, "meta", files)
    try:
        meta = decode_pickle(data, str(path))
    except Exception as exc:  # pickle raises many types on corrupt data
        raise ObManSampleError.at(index, path, f"meta unreadable ({type(exc).__name__}: {exc})") from None
    if not isinstance(meta, dict):
        raise ObManSampleError.at(index, path, f"meta is a {type(meta).__name__}, expected a dict")
    return meta


def _as_str(value: Any) -> str:
    return value.decode("latin1") if isinstance(value, bytes) else str(value)


def parse_meta(meta: dict[str, Any], index: int, path: str | os.PathLike,
               extra_keys: tuple[str, ...] = ()) -> dict[str, Any]:
    """Normalise one raw meta dict (ours or the original generator's) to fixed dtypes.

    Returns float32 arrays for ARRAY_FIELDS (``shape`` defaults to zeros; ``cam_intr``
    to NaNs, meaning "use the default K for the image size"), Python floats for
    FLOAT_FIELDS (grasp metrics default to NaN) and str for STR_FIELDS.
    ``extra_keys``: obman-gen's added keys to keep too, as numpy arrays (missing ones are an error:
    the dataset predates them or is the original ObMan).
    Raises ObManSampleError naming the key when a required key is missing or mis-shaped.
    """
    missing = [k for k in REQUIRED_META_KEYS if k not in meta]
    if missing:
        raise ObManSampleError.at(index, path, f"meta lacks keys {missing}")
    missing = [k for k in extra_keys if k not in meta]
    if missing:
        raise ObManSampleError.at(index, path, f"meta lacks the added annotations {missing} (a dataset rendered "
                                               f"before they existed, or the original ObMan): leave them out of fields=")
    out: dict[str, Any] = {}
    try:
        for name, (key, dtype, shape) in ARRAY_FIELDS.items():
            if key not in meta:
                out[name] = np.zeros(shape, dtype) if name == "shape" else np.full(shape, np.nan, dtype)
                continue
            arr = np.asarray(meta[key], dtype=dtype)
            if name == "hand_pose" or name == "pca_pose" or name == "shape":
                arr = arr.reshape(-1)
            if name == "verts_3d":
                ok = arr.ndim == 2 and arr.shape[1] == 3
            else:
                ok = arr.shape == shape
            if not ok:
                raise ValueError(f"meta[{key!r}] has shape {arr.shape}, expected {shape or '(V, 3)'}")
            out[name] = arr
        for key in FLOAT_FIELDS:
            out[key] = float(meta[key]) if key in meta else float("nan")
        for key in STR_FIELDS:
            out[key] = _as_str(meta[key])
        for key in extra_keys:
            out[key] = np.asarray(meta[key])
    except (TypeError, ValueError) as exc:
        raise ObManSampleError.at(index, path, f"bad meta value ({exc})") from exc
    if out["side"] not in ("right", "left"):
        raise ObManSampleError.at(index, path, f"meta['side'] is {out['side']!r}, expected 'right' or 'left'")
    problems = value_problems(meta)
    if problems:
        raise ObManSampleError.at(index, path, problems[0])
    return out


class MetaTable:
    """Parsed meta of every sample of a split: ``table[i]`` -> dict as from :func:`parse_meta`.

    ``preload=True`` reads every meta once at construction and stacks each field
    (variable-size ``verts_3d`` falls back to an object array); ``preload=False``
    keeps only the paths and parses on access (instant start, no memory, one small
    file read per sample). A meta that cannot be read fails its own sample only: with
    ``preload`` its row holds another sample's values and ``table[k]`` raises its error.
    """

    def __init__(self, meta_dir: Path, ids: np.ndarray, preload: bool = True, extra_keys: tuple[str, ...] = (),
                 files: Confined | None = None):
        self.meta_dir = Path(meta_dir)
        self.ids = ids
        self.preload = preload
        self.extra_keys = tuple(extra_keys)
        self.files = files or Confined(self.meta_dir)
        self._cols: dict[str, np.ndarray] = {}
        self.errors: dict[int, ObManSampleError] = {}  # row -> why its meta is unreadable (preloaded tables)
        if preload:
            rows: list[dict[str, Any] | None] = []
            for k in range(len(ids)):
                try:
                    rows.append(self._load(k))
                except ObManSampleError as exc:
                    self.errors[k] = exc
                    rows.append(None)
            filler = next((r for r in rows if r is not None), None)
            if filler is not None:
                rows = [r if r is not None else filler for r in rows]
                for name in (*ARRAY_FIELDS, *FLOAT_FIELDS, *STR_FIELDS, *self.extra_keys):
                    self._cols[name] = _stack([r[name] for r in rows])

    def path(self, k: int) -> Path:
        return self.meta_dir / f"{int(self.ids[k]):08d}.pkl"

    def _load(self, k: int) -> dict[str, Any]:
        p = self.path(k)
        return parse_meta(read_meta_file(p, int(self.ids[k]), self.files), int(self.ids[k]), p, self.extra_keys)

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, k: int) -> dict[str, Any]:
        if not self.preload:
            return self._load(k)
        if k in self.errors:
            raise self.errors[k]
        row = {}
        for name, col in self._cols.items():
            v = col[k]
            # Copies: callers own what they get; the shared columns stay untouched.
            row[name] = v.item() if col.dtype.kind in "fU" and col.ndim == 1 else np.array(v)
        return row

    def column(self, name: str) -> np.ndarray:
        """One field for all samples (preloaded tables only)."""
        if not self.preload:
            return _stack([self[k][name] for k in range(len(self))])
        return self._cols.get(name, np.zeros(0))  # no column: no meta could be read


def _stack(values: list[Any]) -> np.ndarray:
    """Stack a column: equal-shape arrays -> one array; str -> fixed-width 'U' array; floats -> float64."""
    if not values:
        return np.zeros(0)
    first = values[0]
    if isinstance(first, str):
        return np.array(values, dtype=str)
    if isinstance(first, float):
        return np.array(values, dtype=np.float64)
    if all(v.shape == first.shape for v in values):
        return np.stack(values)
    col = np.empty(len(values), dtype=object)
    col[:] = values
    return col
