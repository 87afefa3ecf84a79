"""Fabricated ObMan-layout samples for the loader's tests and benchmark.

Not renders: convex silhouettes of a random hand (21 joints, V vertices) and a box object
projected with the real camera, planar depth, flat colours. Every annotation is consistent
with the files (coords_2d = K·diag(1,−1,−1)·coords_3d; the object box moved by
affine_transform covers the object pixels; depth PNG/EXR from the same float depth).
Two flavours per sample:

- ``ours``: written by obman_gen's own writer (``encode_sample_files`` / ``write_sample`` /
  ``write_object_model``): all extras (EXR depth, cam_intr, tip_convention, …).
- ``original``: as the original ObMan generator left it: no EXR, no cam_intr/tip_convention/
  depth_near keys, meta pickled by Python 2 (protocol 2 with ``str`` opcodes, float64 lists,
  numpy arrays whose buffers are Python 2 strings), absolute obj_path of another machine.
"""
from __future__ import annotations

import io
import os
import pickle
import struct
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import cv2
import numpy as np

from obman_gen.dataset.depth8 import encode_depth8

BOX_DIMS = np.array([0.6, 0.45, 0.3])  # object box, normalised to a unit bbox diagonal below
SKIN, OBJ_RGB = np.array([224, 172, 140]), np.array([40, 90, 200])


class _Py2Pickler(pickle._Pickler):
    """Pickles like Python 2 did for ``str``: SHORT_BINSTRING/BINSTRING opcodes (bytes on load,
    hence ``encoding='latin1'`` in readers). Applied to str and bytes (numpy buffers)."""

    dispatch = pickle._Pickler.dispatch.copy()

    def _save_py2_str(self, obj):
        data = obj.encode("latin1") if isinstance(obj, str) else bytes(obj)
        if len(data) < 256:
            self.write(pickle.SHORT_BINSTRING + bytes([len(data)]) + data)
        else:
            self.write(pickle.BINSTRING + struct.pack("<i", len(data)) + data)
        self.memoize(obj)

    dispatch[str] = _save_py2_str
    dispatch[bytes] = _save_py2_str


def py2_pickle_dumps(obj: Any) -> bytes:
    buf = io.BytesIO()
    _Py2Pickler(buf, protocol=2).dump(obj)
    return buf.getvalue()


def box_mesh() -> tuple[np.ndarray, np.ndarray]:
    """(8,3) float64 vertices of a box with a unit bbox diagonal (as ShapeNet's normalisation), (12,3) faces."""
    c = np.array([[x, y, z] for x in (-.5, .5) for y in (-.5, .5) for z in (-.5, .5)]) * BOX_DIMS
    c /= np.linalg.norm(BOX_DIMS)
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return c, f


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _project(K: np.ndarray, X: np.ndarray) -> np.ndarray:
    cam = X * np.array([1.0, -1.0, -1.0])
    uv = cam @ K.T
    return uv[:, :2] / uv[:, 2:]


def _fill_hull(shape: tuple[int, int], uv: np.ndarray) -> np.ndarray:
    """Mask of the convex hull of points (edge-convention px), rasterised at pixel centres."""
    mask = np.zeros(shape, np.uint8)
    pts = np.round((uv - 0.5) * 16).astype(np.int32)  # cv2 draws in centre convention; 4 fractional bits
    cv2.fillConvexPoly(mask, cv2.convexHull(pts), 1, lineType=cv2.LINE_8, shift=4)
    return mask.astype(bool)


def fabricate_views(rng: np.random.Generator, size: int = 256, n_verts: int = 778) -> tuple[dict, dict]:
    """One sample's three views {HO,H,O: (rgb (S,S,3) uint8 RGB, labels (S,S) uint8, depth (S,S) m, inf bg)}
    and its geometric annotations (Blender camera frame, metres)."""
    K = np.array([[480.0 * size / 256, 0, size / 2], [0, 480.0 * size / 256, size / 2], [0, 0, 1]])
    z = rng.uniform(0.5, 0.8)
    root = np.array([rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04), -z])
    joints = root + rng.normal(scale=0.035, size=(21, 3)) * np.array([1, 1, 0.3])
    joints[0] = root
    verts = joints[rng.integers(0, 21, n_verts)] + rng.normal(scale=0.008, size=(n_verts, 3))
    bv, _ = box_mesh()
    s = rng.uniform(0.12, 0.2)
    R = _rotation(rng)
    t = root + np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), -0.03])
    A = np.eye(4)
    A[:3, :3], A[:3, 3] = s * R, t
    obj_cam = bv @ A[:3, :3].T + A[:3, 3]

    shape = (size, size)
    hand = _fill_hull(shape, _project(K, verts))
    palm = _fill_hull(shape, _project(K, joints[[0, 1, 5, 9, 13, 17]])) & hand
    obj = _fill_hull(shape, _project(K, obj_cam))
    yy, xx = np.mgrid[:size, :size].astype(np.float64)
    d_hand = np.where(hand, -joints[:, 2].mean() + 0.01 * (xx / size - 0.5), np.inf)
    d_obj = np.where(obj, -t[2] + 0.03 * (yy / size - 0.5), np.inf)
    hand_lab = np.where(palm, 22, np.where(hand, 24, 0)).astype(np.uint8)
    obj_lab = np.where(obj, 100, 0).astype(np.uint8)
    front = d_hand <= d_obj
    ho_lab = np.where(front, hand_lab, obj_lab).astype(np.uint8)
    d_ho = np.minimum(d_hand, d_obj)

    bg = np.stack([xx / size * 200 + 30, yy / size * 150 + 50, np.full_like(xx, 90.0)], -1)
    bg = (bg + rng.uniform(-20, 20, 3)).clip(0, 255)

    def paint(lab: np.ndarray) -> np.ndarray:
        img = bg.copy()
        img[lab == 100] = OBJ_RGB
        img[(lab > 0) & (lab != 100)] = SKIN
        return img.astype(np.uint8)

    views = {"HO": SimpleNamespace(rgb=paint(ho_lab), labels=ho_lab, depth=d_ho),
             "H": SimpleNamespace(rgb=paint(hand_lab), labels=hand_lab, depth=d_hand),
             "O": SimpleNamespace(rgb=paint(obj_lab), labels=obj_lab, depth=d_obj)}
    geom = {"K": K, "coords_2d": _project(K, joints), "coords_3d": joints, "verts_3d": verts, "affine_transform": A,
            "obj_scale": s, "hand_trans": root}
    return views, geom


def _meta(rng: np.random.Generator, geom: dict, class_id: str, sample_id: str, ranges: dict) -> dict:
    hand_pose = rng.normal(scale=0.3, size=48)
    meta = {
        "coords_2d": geom["coords_2d"].astype(np.float32), "coords_3d": geom["coords_3d"].astype(np.float32),
        "verts_3d": geom["verts_3d"].astype(np.float32), "side": "right",
        "hand_pose": hand_pose.astype(np.float32), "pca_pose": rng.normal(size=45).astype(np.float32),
        "mano_pose": rng.normal(size=45).astype(np.float32), "hand_trans": geom["hand_trans"].astype(np.float32),
        "hand_global_rot": hand_pose[:3].astype(np.float32), "shape": np.zeros(10, np.float32),
        "class_id": class_id, "sample_id": sample_id,
        "affine_transform": geom["affine_transform"].astype(np.float32), "obj_scale": float(geom["obj_scale"]),
        "grasp_quality": float(rng.uniform()), "grasp_epsilon": float(rng.uniform()), "grasp_volume": float(rng.uniform()),
    }
    meta.update(ranges)
    return meta


def write_ours(root: Path, split: str, index: int, views: dict, geom: dict, rng: np.random.Generator,
               class_id: str, sample_id: str) -> dict:
    """Write one sample with obman_gen's writer (all extras). Returns the meta."""
    from obman_gen.dataset.writer import encode_sample_files, write_sample

    files, ranges = encode_sample_files(views)
    meta = _meta(rng, geom, class_id, sample_id, ranges)
    meta.update({"cam_intr": geom["K"].astype(np.float32), "tip_convention": "embedded",
                 "cam_extr": np.array([[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0]], np.float32),
                 "obj_path": f"objects/{class_id}/{sample_id}/models/model_normalized.obj"})
    write_sample(root, split, index, files, meta)
    return meta


def write_original(root: Path, split: str, index: int, views: dict, geom: dict, rng: np.random.Generator,
                   class_id: str, sample_id: str) -> dict:
    """Write one sample the way the original ObMan generator did (see module docstring). Returns the meta."""
    base, name = Path(root) / split, f"{index:08d}"
    for folder, view in (("rgb", "HO"), ("rgb_hand", "H"), ("rgb_obj", "O")):
        (base / folder).mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(base / folder / f"{name}.jpg"), cv2.cvtColor(views[view].rgb, cv2.COLOR_RGB2BGR),
                    [cv2.IMWRITE_JPEG_QUALITY, 95])
    ranges, d8 = {}, []
    for view, prefix in (("HO", ""), ("H", "hand_"), ("O", "obj_")):
        img, near, far = encode_depth8(views[view].depth)
        d8.append(img)
        ranges[f"{prefix}depth_min"], ranges[f"{prefix}depth_max"] = far, near  # upstream's swapped unpacking
    for folder, stack in (("segm", [views[v].labels for v in ("HO", "H", "O")]), ("depth", d8)):
        (base / folder).mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(base / folder / f"{name}.png"), np.stack(stack, -1))
    meta = _meta(rng, geom, class_id, sample_id, ranges)
    for key in ("coords_2d", "coords_3d", "verts_3d", "hand_pose", "pca_pose", "shape"):
        meta[key] = np.asarray(meta[key], np.float64).tolist()  # float64 lists
    meta["obj_scale"] = np.float64(meta["obj_scale"])
    meta.update({"obj_path": f"/sequoia/data2/dataset/shapenet/ShapeNetCore.v2/{class_id}/{sample_id}/models/"
                             f"model_normalized.obj", "z": float(-geom["coords_3d"][0, 2]),
                 "sh_coeffs": rng.normal(size=(9, 3)).astype(np.float32), "bg_path": "/lsun/bedroom/x.jpg"})
    for key in ("grasp_quality", "grasp_epsilon", "grasp_volume"):
        meta.pop(key)  # older ObMan metas lack the grasp metrics
    (base / "meta").mkdir(parents=True, exist_ok=True)
    (base / "meta" / f"{name}.pkl").write_bytes(py2_pickle_dumps(meta))
    return meta


def write_object(objects_root: Path, class_id: str, sample_id: str, style: str = "ours") -> None:
    """The box model under ``objects_root/<class_id>/<sample_id>/models/``. ``ours``: obman_gen's writer
    (.obj + .pkl + surface_points.pkl); ``shapenet``: only model_normalized.obj and a Python-2-pickled
    surface_points.pkl (what ShapeNet plus hassony2/obman's sampling script leave)."""
    v, f = box_mesh()
    if style == "ours":
        from obman_gen.dataset.writer import write_object_model

        write_object_model(Path(objects_root).parent, class_id, sample_id, v * 0.15, f, 0.15)
        return
    from obman_gen.objects.surface import sample_surface
    from obman_gen.objects.mesh_io import write_obj

    d = Path(objects_root) / class_id / sample_id / "models"
    write_obj(d / "model_normalized.obj", v, f)
    (d / "surface_points.pkl").write_bytes(py2_pickle_dumps(sample_surface(v, f, 3000, 0)))


def fabricate_dataset(root: str | os.PathLike, split: str = "train", ids: list[int] | range = range(8),
                      size: int = 256, original_ids: tuple[int, ...] = (), n_objects: int = 2, seed: int = 0,
                      shapenet_root: str | os.PathLike | None = None, n_verts: int = 778) -> dict[int, dict]:
    """Write samples ``ids`` of ``split`` (``original_ids`` the original way, the rest ours).

    ``n_verts``: hand vertices (778 as MANO, ObMan and the embedded hand).
    Objects go to ``<root>/objects`` or, with ``shapenet_root``, ShapeNet-style under it (and
    the dataset then has no objects/ folder). Returns {id: {'meta', 'views', 'geom'}}.
    """
    root = Path(root)
    objects_root = Path(shapenet_root) if shapenet_root is not None else root / "objects"
    objs = [(f"0{2876657 + k}", f"box{k:03d}") for k in range(n_objects)]
    for cid, oid in objs:
        write_object(objects_root, cid, oid, "shapenet" if shapenet_root is not None else "ours")
    truth = {}
    for i in ids:
        rng = np.random.default_rng([seed, i])
        views, geom = fabricate_views(rng, size, n_verts)
        cid, oid = objs[i % n_objects]
        writer = write_original if i in original_ids else write_ours
        truth[i] = {"meta": writer(root, split, i, views, geom, rng, cid, oid), "views": views, "geom": geom}
    return truth
