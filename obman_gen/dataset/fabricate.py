"""Fabricated ObMan-layout samples for the loader's tests and benchmark.

Not renders: the embedded hand in a random pose and a box object, rasterised with the real camera
(labels and planar depth at the pixel centres, as Cycles' passes), flat colours. Every annotation
is the geometry's (verts_3d and coords_3d are the hand posed by hand_pose and hand_trans;
coords_2d = K·diag(1,−1,−1)·coords_3d; the box moved by affine_transform covers the object pixels;
depth PNG/EXR from the same float depth), so ``verify`` passes on them.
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


_HAND: dict[str, Any] = {}


def _hand():
    """The shipped embedded right hand (loaded once)."""
    if "right" not in _HAND:
        from obman_gen.hand.model import load_hand_model

        _HAND["right"] = load_hand_model("right")
    return _HAND["right"]


class _Cam:
    def __init__(self, K: np.ndarray, size: int):
        self.width = self.height = size
        self.focal, self.cx, self.cy = float(K[0, 0]), float(K[0, 2]), float(K[1, 2])


def fabricate_views(rng: np.random.Generator, size: int = 256, n_verts: int = 778) -> tuple[dict, dict]:
    """One sample's three views {HO,H,O: (rgb (S,S,3) uint8 RGB, labels (S,S) uint8, depth (S,S) m, inf bg)}
    and its geometric annotations (Blender camera frame, metres).

    The embedded hand posed by a random pose, its middle MCP on a random point 0.5-0.8 m in front of the
    camera, and a box beside it, rasterised at the pixel centres (labels and planar depth, as Cycles'
    passes): every annotation is what the geometry gives. ``n_verts`` other than the hand's 778 pads
    (or cuts) ``verts_3d``, for a dataset whose hand is not the model's.
    """
    from obman_gen.geometry.raster import rasterize
    from obman_gen.hand.schema import ROOT_KEYPOINT

    hand = _hand()
    K = np.array([[480.0 * size / 256, 0, size / 2], [0, 480.0 * size / 256, size / 2], [0, 0, 1]])
    z = rng.uniform(0.5, 0.8)
    root = np.array([rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04), -z])
    R = _rotation(rng)
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    rotvec = axis / max(np.linalg.norm(axis), 1e-12) * angle
    pose = np.concatenate([rotvec, rng.normal(scale=0.15, size=45)])
    rest = hand.forward(pose=pose[None])
    trans = root - rest.keypoints[0, ROOT_KEYPOINT]
    verts, joints = rest.verts[0] + trans, rest.keypoints[0] + trans
    bv, bf = box_mesh()
    s = rng.uniform(0.12, 0.2)
    t = root + np.array([rng.choice([-1.0, 1.0]) * rng.uniform(0.05, 0.08), rng.uniform(-0.05, 0.05), -0.03])
    A = np.eye(4)
    A[:3, :3], A[:3, 3] = s * _rotation(rng), t
    obj_cam = bv @ A[:3, :3].T + A[:3, 3]

    faces = np.asarray(hand.faces)
    palm = (hand.part_labels[faces] == 0).all(axis=1)
    hand_faces_lab = np.where(palm, 22, 24)
    (ho_lab, d_ho), (hand_lab, d_hand), (obj_lab, d_obj) = rasterize(
        [verts, obj_cam], [faces, bf], [hand_faces_lab, np.full(len(bf), 100)], _Cam(K, size),
        [[True, True], [True, False], [False, True]])
    if n_verts != len(verts):
        verts = np.resize(verts, (n_verts, 3))

    yy, xx = np.mgrid[:size, :size].astype(np.float64)
    bg = np.stack([xx / size * 200 + 30, yy / size * 150 + 50, np.full_like(xx, 90.0)], -1)
    bg = (bg + rng.uniform(-20, 20, 3)).clip(0, 255)

    def paint(lab: np.ndarray) -> np.ndarray:
        img = bg.copy()
        img[lab == 100] = OBJ_RGB
        img[(lab > 0) & (lab != 100)] = SKIN
        return img.astype(np.uint8)

    depth = {k: d.astype(np.float64) for k, d in (("HO", d_ho), ("H", d_hand), ("O", d_obj))}
    views = {"HO": SimpleNamespace(rgb=paint(ho_lab), labels=ho_lab, depth=depth["HO"]),
             "H": SimpleNamespace(rgb=paint(hand_lab), labels=hand_lab, depth=depth["H"]),
             "O": SimpleNamespace(rgb=paint(obj_lab), labels=obj_lab, depth=depth["O"])}
    geom = {"K": K, "coords_2d": _project(K, joints), "coords_3d": joints, "verts_3d": verts, "affine_transform": A,
            "obj_scale": s, "hand_trans": trans, "hand_pose": pose,
            "pca_pose": pose[3:] @ np.linalg.inv(hand.hands_components)}
    return views, geom


def _meta(rng: np.random.Generator, geom: dict, class_id: str, sample_id: str, ranges: dict) -> dict:
    hand_pose = geom["hand_pose"]
    meta = {
        "coords_2d": geom["coords_2d"].astype(np.float32), "coords_3d": geom["coords_3d"].astype(np.float32),
        "verts_3d": geom["verts_3d"].astype(np.float32), "side": "right",
        "hand_pose": hand_pose.astype(np.float32), "pca_pose": geom["pca_pose"].astype(np.float32),
        "mano_pose": geom["pca_pose"].astype(np.float32), "hand_trans": geom["hand_trans"].astype(np.float32),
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
    from obman_gen.geometry.obj_io import write_obj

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
