"""Object models of a dataset: ``<objects_root>/<class_id>/<sample_id>/models/``
(our ``<out>/objects`` or a ShapeNetCore.v2 root, same layout).

Files: ``model_normalized.pkl`` ({'vertices' (N,3), 'faces' (M,3)}) or, failing that,
``model_normalized.obj``; ``surface_points.pkl`` ((P,3) points on the same surface).
All in normalised model units; ``affine_transform`` maps them into the camera frame.
"""
from __future__ import annotations

import zlib
from collections import OrderedDict
from pathlib import Path

import numpy as np

from obman_gen.confined import Confined, UnsafePathError
from obman_gen.dataset.decode import DecodeError, decode_pickle
from obman_gen.geometry.obj_io import parse_obj
from obman_gen.loader.errors import ObManSampleError
from obman_gen.loader.io import read_bytes
from obman_gen.objects.surface import sample_surface


def model_dir(objects_root: Path, class_id: str, sample_id: str, files: Confined | None = None) -> Path:
    """``<objects_root>/<class_id>/<sample_id>/models``; the ids come from a meta, so a name that
    leaves the folder (absolute, ``..``) raises UnsafePathError."""
    return (files or Confined(objects_root)).join(objects_root, class_id, sample_id, "models")


def filter_outliers(points: np.ndarray) -> np.ndarray:
    """obman_train's filter: keep points with norm < 20 × the median norm (drops stray far points)."""
    norm = np.linalg.norm(points, axis=1)
    keep = norm < 20 * np.median(norm)
    return points[keep] if keep.any() else points


class ObjectStore:
    """Loads object models on demand and keeps the last ``capacity`` of each kind in memory.

    The cache is per process (each DataLoader worker fills its own after fork); it holds
    only numpy arrays, never open files.
    """

    def __init__(self, objects_root: Path, capacity: int = 256, fallback_points: int = 3000,
                 files: Confined | None = None):
        self.root = Path(objects_root)
        self.files = files or Confined(self.root)
        self.capacity = capacity
        self.fallback_points = fallback_points
        self._points: OrderedDict[tuple[str, str], np.ndarray] = OrderedDict()
        self._meshes: OrderedDict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = OrderedDict()

    def __getstate__(self) -> dict:  # spawned workers start with empty caches
        return {**self.__dict__, "_points": OrderedDict(), "_meshes": OrderedDict()}

    def _remember(self, cache: OrderedDict, key, value):
        cache[key] = value
        if len(cache) > self.capacity:
            cache.popitem(last=False)
        return value

    def mesh(self, class_id: str, sample_id: str, index: int) -> tuple[np.ndarray, np.ndarray]:
        """(N,3) float32 normalised vertices, (M,3) int64 faces."""
        key = (class_id, sample_id)
        if key in self._meshes:
            self._meshes.move_to_end(key)
            return self._meshes[key]
        d = self._dir(class_id, sample_id, index)
        pkl, obj = d / "model_normalized.pkl", d / "model_normalized.obj"
        path = pkl if self._exists(pkl, index) else obj
        data = read_bytes(path, index, "object", self.files) if self._exists(path, index) else None
        if data is None:
            raise ObManSampleError.at(index, pkl, f"object model missing (neither {pkl.name} nor {obj.name})")
        try:
            if path is pkl:
                model = decode_pickle(data, str(pkl))
                v = np.asarray(model["vertices"], dtype=np.float32).reshape(-1, 3)
                f = np.asarray(model["faces"], dtype=np.int64).reshape(-1, 3)  # int64: upstream's int16 overflows
            else:
                v, f, _, _ = parse_obj(data.decode("utf-8", "replace"), str(obj))
                v = v.astype(np.float32)
        except Exception as exc:
            raise ObManSampleError.at(index, path, f"unreadable object model ({type(exc).__name__}: {exc})") from None
        if len(v) == 0 or not np.isfinite(v).all() or (len(f) and (f.min() < 0 or f.max() >= len(v))):
            raise ObManSampleError.at(index, path, f"bad object model ({len(v)} vertices, non-finite vertices or "
                                                   f"face indices out of range)")
        return self._remember(self._meshes, key, (v, f))

    def _dir(self, class_id: str, sample_id: str, index: int) -> Path:
        try:
            return model_dir(self.root, class_id, sample_id, self.files)
        except UnsafePathError as exc:
            raise ObManSampleError.at(index, exc.path, exc.problem) from None

    def _exists(self, path: Path, index: int) -> bool:
        try:
            return self.files.is_file(path)
        except UnsafePathError as exc:
            raise ObManSampleError.at(index, path, exc.problem) from None

    def points(self, class_id: str, sample_id: str, index: int) -> np.ndarray:
        """(P,3) float32 surface points, outliers filtered. From surface_points.pkl, or (absent) sampled
        from the mesh with a seed fixed by the object's ids (crc32, stable across processes)."""
        key = (class_id, sample_id)
        if key in self._points:
            self._points.move_to_end(key)
            return self._points[key]
        path = self._dir(class_id, sample_id, index) / "surface_points.pkl"
        if self._exists(path, index):
            data = read_bytes(path, index, "object", self.files)
            try:
                pts = np.asarray(decode_pickle(data, str(path)), dtype=np.float32).reshape(-1, 3)
            except (DecodeError, Exception) as exc:
                raise ObManSampleError.at(index, path, f"unreadable surface points ({type(exc).__name__}: {exc})") from None
            if len(pts) == 0 or not np.isfinite(pts).all():
                raise ObManSampleError.at(index, path, "no surface points, or non-finite ones")
        else:
            v, f = self.mesh(class_id, sample_id, index)
            seed = zlib.crc32(f"{class_id}/{sample_id}".encode())
            pts = sample_surface(v, f, self.fallback_points, seed) if len(f) else v
        return self._remember(self._points, key, filter_outliers(pts))
