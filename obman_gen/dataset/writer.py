"""Write samples in the ObMan layout (plus lossless extras), atomically.

Every file of a sample goes to a temporary name first; the images are renamed into
place, then the meta pickle last. A sample is complete iff its meta exists, so a
killed writer leaves nothing a reader would take for a finished sample.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from obman_gen.atomic import atomic_path, write_pickle
from obman_gen.dataset.depth8 import encode_depth8
from obman_gen.dataset.layout import object_dir, sample_paths
from obman_gen.geometry.obj_io import write_obj
from obman_gen.safe_pickle import safe_load
from obman_gen.scene import VIEWS

META_PROTOCOL = 2  # readable by Python 2 era ObMan tools


def _encode_jpg(rgb: np.ndarray, quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return buf.tobytes()


def _encode_png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def stack_views(views: dict[str, np.ndarray]) -> np.ndarray:
    """(H,W,3) with channel 0 = HO, 1 = H, 2 = O *as cv2.imread(p, 1) returns it* (BGR order on disk)."""
    return np.stack([views[v] for v in VIEWS], axis=-1)


def encode_sample_files(rendered: dict[str, Any], jpeg_quality: int = 95) -> tuple[dict[str, bytes], dict[str, float]]:
    """Image files of one sample from rendered views {view: RenderedView} -> ({key: bytes}, depth ranges)."""
    import OpenEXR

    files = {
        "rgb": _encode_jpg(rendered["HO"].rgb, jpeg_quality),
        "rgb_hand": _encode_jpg(rendered["H"].rgb, jpeg_quality),
        "rgb_obj": _encode_jpg(rendered["O"].rgb, jpeg_quality),
        "segm": _encode_png(stack_views({v: rendered[v].labels.astype(np.uint8) for v in VIEWS})),
    }
    d8, ranges = {}, {}
    for view, prefix in zip(VIEWS, ("", "hand_", "obj_")):
        d8[view], near, far = encode_depth8(rendered[view].depth)
        # ObMan's key convention: *depth_min holds the far value (see depth8).
        ranges[f"{prefix}depth_min"], ranges[f"{prefix}depth_max"] = far, near
        ranges[f"{prefix}depth_near"], ranges[f"{prefix}depth_far"] = near, far
    files["depth"] = _encode_png(stack_views(d8))
    # Lossless float32 depth (metres, 0 on background), one channel per view.
    chans = {v: np.where(np.isfinite(rendered[v].depth), rendered[v].depth, 0.0).astype(np.float32) for v in VIEWS}
    tmp = Path(os.environ.get("TMPDIR", "/tmp")) / f"obman_exr_{os.getpid()}.exr"
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, chans).write(str(tmp))
    files["depth_exr"] = tmp.read_bytes()
    tmp.unlink()
    return files, ranges


def write_sample(root: str | os.PathLike, split: str, index: int, files: dict[str, bytes], meta: dict[str, Any]) -> dict[str, Path]:
    """Write one sample's files, the meta pickle last (its presence marks completion)."""
    paths = sample_paths(root, split, index)
    for key, data in files.items():
        with atomic_path(paths[key]) as tmp:
            tmp.write_bytes(data)
    write_pickle(paths["meta"], meta, protocol=META_PROTOCOL)
    return paths


def write_object_model(root: str | os.PathLike, class_id: str, sample_id: str, vertices_metric: np.ndarray,
                       faces: np.ndarray, obj_scale: float, vt: np.ndarray | None = None,
                       ft: np.ndarray | None = None, n_surface_points: int = 3000, seed: int = 0) -> Path:
    """ShapeNet-style model files for one object: model_normalized.obj/.pkl (vertices / obj_scale)
    and surface_points.pkl (points on the normalised surface). Idempotent."""
    d = object_dir(root, class_id, sample_id)
    obj_path = d / "model_normalized.obj"
    if (d / "surface_points.pkl").is_file() and obj_path.is_file():
        return obj_path
    from obman_gen.objects.surface import sample_surface
    from obman_gen.seeding import derive_seed

    v = np.asarray(vertices_metric, dtype=np.float64) / obj_scale
    write_obj(obj_path, v, faces, vt, ft)
    write_pickle(d / "model_normalized.pkl", {"vertices": np.asarray(v, np.float32).view(np.ndarray),
                                              "faces": np.asarray(faces, np.int32).view(np.ndarray)})
    pts = sample_surface(v, np.asarray(faces, np.int64), n_surface_points,
                         derive_seed(seed, "surface_points", f"{class_id}/{sample_id}") % 2**31)
    write_pickle(d / "surface_points.pkl", np.asarray(pts, dtype=np.float32).view(np.ndarray))
    return obj_path


def read_meta(path: str | os.PathLike) -> dict[str, Any]:
    """Unpickle a meta file through the restricted unpickler (a crafted one raises UnsafePickleError)."""
    return safe_load(path)
