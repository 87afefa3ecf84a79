"""Reading ObMan-layout samples (ours or the original generator's) with numpy alone.

:class:`SampleReader` does all the reading, cropping and augmentation; :func:`read_sample` is one
uncropped sample. The torch ``ObManDataset`` (loader/dataset.py) is this reader plus the conversion
to tensors, so both give the same keys and values.

See docs/dataset_format.md for the files. Returned frames and units:

- 3-D values are metres. ``joints3d``, ``verts3d``, ``obj_points``, ``obj_verts`` are in the
  **Blender camera frame** as stored (x right, y up, looking down −z); the ``*_cv`` twins are
  diag(1,−1,−1) of them (x right, y down, z forward), the frame obman_train uses and the one
  ``K`` projects: ``joints2d = dehom(K · joints3d_cv)``.
- 2-D values are pixels of the returned image (edge convention, see transforms.py).

Values are numpy: arrays (scalars are 0-d arrays), ``str`` for names, ``int`` for numbers of files
and views.

Randomness: every random draw of sample ``i`` comes from
``numpy.random.default_rng([seed, epoch, sample_id, stream])`` (stream 0: object points,
1: augmentation), so a sample is identical whichever worker, process or order loads it.
``set_epoch(e)`` changes the draws; in torch it reaches DataLoader workers when they are (re)created
at the start of each epoch, i.e. with ``persistent_workers=False`` (the default).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable

import numpy as np

from obman_gen.confined import Confined
from obman_gen.loader import transforms as T
from obman_gen.loader.errors import DatasetNotFoundError, ObManSampleError
from obman_gen.loader.index import MetaTable, list_file_ids, list_sample_ids
from obman_gen.loader.io import read_color, read_exr_channel
from obman_gen.loader.objects import ObjectStore
from obman_gen.loader.records import RecordedFiles
from obman_gen.dataset.depth8 import decode_depth8
from obman_gen.dataset.layout import (BOX_KEYS, CONTACT_KEYS, LABEL_OBJECT, SEQUENCE_KEYS, SIDE_HAND_LABELS, VIEW_KEYS,
                                      VISIBILITY_KEYS, hand_model_file)

MODES = {  # mode -> (image folder, segm/depth channel as cv2.imread returns it, EXR channel, depth-key prefix)
    "all": ("rgb", 0, "HO", ""),
    "hand": ("rgb_hand", 1, "H", "hand_"),
    "obj": ("rgb_obj", 2, "O", "obj_"),
}
CROPS = ("none", "hand", "object")
#: ``fields=`` groups of obman-gen's added annotations -> the meta keys they read (docs/dataset_format.md).
FIELDS = {"contacts": CONTACT_KEYS, "visibility": VISIBILITY_KEYS, "boxes": BOX_KEYS, "views": VIEW_KEYS,
          "sequence": SEQUENCE_KEYS}
CV_FROM_BLENDER = np.array([1.0, -1.0, -1.0], np.float32)  # diag(1,-1,-1), as a per-column factor
_CODES = np.arange(256, dtype=np.uint8)


def check_options(mode: str, crop: str, fields: tuple[str, ...] | list[str]) -> None:
    """Raise ValueError naming the first of ``mode``, ``crop`` or ``fields`` a reader does not know."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {sorted(MODES)}, got {mode!r}")
    if crop not in CROPS:
        raise ValueError(f"crop must be one of {CROPS}, got {crop!r}")
    unknown = [f for f in fields if f not in FIELDS]
    if unknown:
        raise ValueError(f"fields must be among {sorted(FIELDS)}, got {unknown}")


def default_intrinsics(width: int, height: int) -> np.ndarray:
    """ObMan's K (focal 480 px, principal point at the centre for 256×256), scaled with the width."""
    f = 480.0 * width / 256.0
    return np.array([[f, 0, width / 2.0], [0, f, height / 2.0], [0, 0, 1]], np.float32)


def load_hand_faces(hand_model_dir: str | os.PathLike, side: str) -> tuple[np.ndarray, int]:
    """(F,3) int64 faces and the vertex count of the hand model of ``side`` in ``hand_model_dir``."""
    from obman_gen.hand.mano_pkl import read_mano_pkl

    data = read_mano_pkl(hand_model_file(hand_model_dir, side))
    return np.asarray(data["f"], dtype=np.int64), int(np.asarray(data["v_template"]).shape[0])


class SampleReader:
    """Samples of one split of an ObMan-layout dataset, as dicts of numpy arrays (``reader[k]``).

    Args:
        root: dataset root (holds ``<split>/`` and, for ours, ``objects/``).
        split: 'train' | 'val' | 'test'.
        mode: 'all' (HO image, hand + object keys), 'hand' (H image, no object keys),
            'obj' (O image, no hand keys) — obman_train's modes.
        image_size: output (H, W) or side; None keeps the source size (crops then output the source size).
        crop: 'none' | 'hand' (square around the joints2d bbox) | 'object' (around the O-view
            object mask bbox), side = 2.2 × the bbox's longer side (obman_train's get_center_scale factor;
            unlike obman_train the centre is not truncated to whole pixels, and the mask's bbox is in the
            pixel-edge convention, so crops differ from its by under a pixel).
        augment: colour jitter plus centre/scale jitter of the crop (never rotation: K stays pinhole
            and the 3-D annotations stay valid).
        n_obj_points: object surface points per sample (drawn with replacement, as obman_train).
        seed: base seed of all random draws (see module docstring).
        use_exr_depth: read depth from ``depth_exr/`` when the sample has one (lossless),
            else decode the 8-bit PNG with the consumers' formula.
        hand_model_dir: folder with the hand model files; when given, ``self.hand_faces[side]``
            holds the (F,3) faces matching ``verts3d``.
        shapenet_root: ShapeNetCore.v2-layout root for the objects, used when ``root`` has no ``objects/``.
        return_obj_mesh: add ``obj_verts`` (N,3) and ``obj_faces`` (M,3); sizes vary, use ``collate_obman``.
        with_depth / with_segm: skip reading depth / the segmentation (and masks) when not needed.
        segmented_depth: zero depth outside hand ∪ object (obman_train's default behaviour).
        preload_meta: parse every meta at construction (default) or on access (see MetaTable).
        center_jitter / scale_jitter: augmentation magnitudes (fractions of the crop side).
        fields: obman-gen's added annotations to return, any of :data:`FIELDS`: 'contacts',
            'visibility', 'boxes', 'views' (see :meth:`__getitem__`); a dataset without them (older,
            or the original ObMan) raises ObManSampleError naming the missing key. Default: none.
        follow_links: read through symbolic links inside the dataset (off: a link, like a path that
            leaves the dataset root or ``shapenet_root`` and a file that is not a regular file, makes its
            sample raise ObManSampleError naming it; see :mod:`obman_gen.confined`).
        checksums: compare every sample file with the sha256 its shard record holds (a damaged
            file raises ObManSampleError for its sample; see :mod:`obman_gen.loader.records`).
    """

    def __init__(self, root: str | os.PathLike, split: str = "train", mode: str = "all",
                 image_size: int | tuple[int, int] | None = None, crop: str = "none", augment: bool = False,
                 n_obj_points: int = 600, seed: int = 0, use_exr_depth: bool = True,
                 hand_model_dir: str | os.PathLike | None = None, shapenet_root: str | os.PathLike | None = None,
                 return_obj_mesh: bool = False, with_depth: bool = True, with_segm: bool = True,
                 segmented_depth: bool = False, preload_meta: bool = True,
                 center_jitter: float = 0.1, scale_jitter: float = 0.15,
                 fields: tuple[str, ...] | list[str] = (), follow_links: bool = False,
                 checksums: bool = False) -> None:
        check_options(mode, crop, fields)
        self.fields = tuple(fields)
        self.root, self.split, self.mode, self.crop = Path(root), split, mode, crop
        self.files = (RecordedFiles(self.root, split, follow_links, roots=(shapenet_root,)) if checksums
                      else Confined(self.root, follow_links, roots=(shapenet_root,)))
        self.split_dir = self.root / split
        meta_dir = self.split_dir / "meta"
        if not meta_dir.is_dir():
            raise DatasetNotFoundError(f"{meta_dir}: no such folder (dataset root {self.root}, split {split!r})")
        self.image_size = (image_size, image_size) if isinstance(image_size, int) else \
            (None if image_size is None else (int(image_size[0]), int(image_size[1])))
        self.augment, self.n_obj_points, self.seed, self.epoch = augment, int(n_obj_points), int(seed), 0
        self.return_obj_mesh, self.with_depth, self.with_segm = return_obj_mesh, with_depth, with_segm
        self.segmented_depth = segmented_depth
        self.center_jitter, self.scale_jitter = center_jitter, scale_jitter
        self.image_dir, self.channel, self.exr_channel, self.depth_prefix = MODES[mode]

        self.ids = list_sample_ids(meta_dir)
        self.table = MetaTable(meta_dir, self.ids, preload=preload_meta,
                               extra_keys=tuple(k for f in self.fields for k in FIELDS[f]), files=self.files)
        # One listdir decides which samples have the EXR extra (original datasets have none).
        exr_ids = list_file_ids(self.split_dir / "depth_exr", "exr") if use_exr_depth else np.zeros(0, np.int64)
        self.has_exr = np.isin(self.ids, exr_ids)

        objects_root = self.root / "objects"
        if not objects_root.is_dir():
            objects_root = Path(shapenet_root) if shapenet_root is not None else None
        if objects_root is None and mode != "hand":
            raise FileNotFoundError(f"{self.root}: no objects/ folder; pass shapenet_root= (ShapeNetCore.v2 layout) "
                                    f"to read the objects, or use mode='hand'")
        self.objects = ObjectStore(objects_root, files=self.files) if objects_root is not None else None

        self.hand_faces: dict[str, np.ndarray] = {}
        if hand_model_dir is not None and len(self.ids):
            sides, verts = self.table.column("side"), self.table.column("verts_3d")
            for side in sorted(set(sides.tolist())):
                faces, n_verts = load_hand_faces(hand_model_dir, side)
                counts = {len(v) for v, s in zip(verts, sides) if s == side}
                if counts != {n_verts}:
                    raise ValueError(f"{hand_model_file(hand_model_dir, side)}: {n_verts} vertices, but the {side} "
                                     f"hands of {self.split_dir} have {sorted(counts)}")
                self.hand_faces[side] = faces

    # ------------------------------------------------------------------ basics
    def __len__(self) -> int:
        return len(self.ids)

    def set_epoch(self, epoch: int) -> None:
        """Select the random draws of an epoch (object points, augmentation)."""
        self.epoch = int(epoch)

    def rng(self, sample_id: int, stream: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, self.epoch, int(sample_id), stream])

    def paths(self, sample_id: int) -> dict[str, Path]:
        n = f"{int(sample_id):08d}"
        d = self.split_dir
        return {"image": d / self.image_dir / f"{n}.jpg", "segm": d / "segm" / f"{n}.png",
                "depth": d / "depth" / f"{n}.png", "depth_exr": d / "depth_exr" / f"{n}.exr",
                "meta": d / "meta" / f"{n}.pkl"}

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({str(self.root)!r}, split={self.split!r}, mode={self.mode!r}, n={len(self)}, "
                f"image_size={self.image_size}, crop={self.crop!r}, augment={self.augment})")

    # ------------------------------------------------------------------ reading
    def _read_depth(self, k: int, sid: int, paths: dict[str, Path], meta: dict[str, Any],
                    shape: tuple[int, int]) -> np.ndarray:
        if self.has_exr[k]:
            depth = read_exr_channel(paths["depth_exr"], self.exr_channel, sid, shape, self.files)
            where = paths["depth_exr"]
        else:
            p = self.depth_prefix
            img = read_color(paths["depth"], sid, self.files)[..., self.channel]
            # The consumers' formula (decode_depth8) tabulated over the 256 codes: same values, fewer passes.
            lut = decode_depth8(_CODES, meta[f"{p}depth_min"], meta[f"{p}depth_max"]).astype(np.float32)
            depth = lut[img]
            where = paths["depth"]
        if depth.shape != shape:
            raise ObManSampleError.at(sid, where, f"depth is {depth.shape}, the image {shape}")
        return depth

    def _crop_matrix(self, meta: dict[str, Any], segm3: np.ndarray | None, hw: tuple[int, int],
                     sid: int) -> tuple[np.ndarray | None, tuple[int, int]]:
        """The source -> output pixel map, or None when the output is the untouched source."""
        out_hw = self.image_size or hw
        if self.crop == "none" and not self.augment and out_hw == hw:
            return None, hw
        # Default: the full frame (a non-square source is letterboxed to keep its aspect).
        center, scale = np.array([hw[1] / 2.0, hw[0] / 2.0]), float(max(hw))
        if self.crop == "hand":
            center, scale = T.center_scale_from_points(meta["coords_2d"].astype(np.float64))
        elif self.crop == "object":
            cs = T.center_scale_from_mask(segm3[..., 2] == LABEL_OBJECT)
            if cs is not None:  # no object pixels: keep the full frame
                center, scale = cs
        scale = max(scale, 1.0)
        if self.augment:
            center, scale = T.jitter_center_scale(center, scale, self.rng(sid, 1), self.center_jitter, self.scale_jitter)
        return T.crop_matrix(center, scale, out_hw), out_hw

    def __getitem__(self, k: int) -> dict[str, Any]:
        """One sample as a dict (shapes for output size (H,W), V hand vertices, P = n_obj_points):

        image (3,H,W) float32 [0,1] RGB; segm (H,W) int64 labels of the mode's view;
        hand_mask / obj_mask (H,W) bool; depth (H,W) float32 m, 0 = background; K (3,3) float32;
        joints2d (21,2) px; joints3d, joints3d_cv (21,3) m; verts3d, verts3d_cv (V,3) m;
        hand_pose (48,), pca_pose (45,), shape (10,); side str; obj_points, obj_points_cv (P,3) m;
        affine_transform (4,4) (normalised model -> Blender camera frame, includes obj_scale);
        obj_scale () float32; class_id, sample_id str; grasp_quality/epsilon/volume () (NaN if absent);
        index int (the file number); [obj_verts (N,3) m, obj_faces (M,3) int64 with return_obj_mesh].
        Mode 'hand' drops the object keys, mode 'obj' the hand keys.
        ``fields`` add: 'contacts': hand_obj_dist (V,) float32 m (signed, negative inside the object),
        hand_contact (V,) bool, [obj_points_hand_dist (P,) float32 m of the returned obj_points];
        'visibility': joints_visibility (21,) int64 codes of the HO image (0 visible, 1 occluded by the
        object, 2 by the body, 3 self-occluded, 4 out of frame), joints_in_frame (21,) bool (inside
        the returned image); 'boxes': hand_box, obj_box, obj_box_amodal (4,) float32 x0,y0,x1,y1 px of
        the returned image (NaN: empty); 'views': scene_id, view_index int, world_to_cam (4,4) float64;
        'sequence' (clips, docs/sequences.md): sequence_id, frame_index, camera_index, num_frames,
        num_cameras int, fps float, world_to_cam and obj_to_world (4,4) float64 (the clip's world),
        phase str.
        """
        n = len(self)
        if not -n <= k < n:
            raise IndexError(f"index {k} out of range for {n} samples")
        k = k % n
        sid = int(self.ids[k])
        paths = self.paths(sid)
        return self.build_sample(sid, self.table[k], color=lambda name: read_color(paths[name], sid, self.files),
                                 depth=lambda meta, hw: self._read_depth(k, sid, paths, meta, hw),
                                 where=paths.__getitem__)

    def build_sample(self, sid: int, meta: dict[str, Any], color: Callable[[str], np.ndarray],
                     depth: Callable[[dict[str, Any], tuple[int, int]], np.ndarray],
                     where: Callable[[str], Any]) -> dict[str, Any]:
        """The sample dict of file number ``sid`` from its parsed meta (:func:`parse_meta`) and its
        images, whatever holds them (files here, shard members in loader/wds.py): ``color(name)``
        -> (H,W,3) uint8 as ``cv2.imread(p, 1)`` for name 'image' (the mode's view) or 'segm';
        ``depth(meta, hw)`` -> (H,W) float32 metres of the mode's view; ``where(name)`` names the
        file or member in errors. Everything after the reads (crops, augmentation, random draws,
        keys) is here, so every source gives the same samples."""
        bgr = color("image")
        hw = bgr.shape[:2]
        K = meta["cam_intr"] if np.isfinite(meta["cam_intr"]).all() else default_intrinsics(hw[1], hw[0])
        need_segm = self.with_segm or self.crop == "object" or self.segmented_depth
        segm3 = color("segm") if need_segm else None
        if segm3 is not None and segm3.shape[:2] != hw:
            raise ObManSampleError.at(sid, where("segm"), f"segm is {segm3.shape[:2]}, the image {hw}")
        depth = depth(meta, hw) if self.with_depth else None

        joints2d = meta["coords_2d"]
        M, out_hw = self._crop_matrix(meta, segm3, hw, sid)
        segm = segm3[..., self.channel] if segm3 is not None else None
        if M is not None:
            bgr = T.warp(bgr, M, out_hw)
            segm = T.warp(np.ascontiguousarray(segm), M, out_hw, nearest=True) if segm is not None else None
            depth = T.warp(depth, M, out_hw, nearest=True) if depth is not None else None
            joints2d = T.transform_points(M, joints2d.astype(np.float64)).astype(np.float32)
            K = (M @ K.astype(np.float64)).astype(np.float32)
        if self.augment:
            rgb = T.color_jitter(bgr[..., ::-1].astype(np.float32) * np.float32(1.0 / 255.0), self.rng(sid, 1))
            chw = np.ascontiguousarray(rgb.transpose(2, 0, 1))
        else:  # reorder the uint8 planes first: the float pass then runs over contiguous memory (3-4× faster)
            chw = np.multiply(np.ascontiguousarray(bgr.transpose(2, 0, 1)[::-1]), np.float32(1.0 / 255.0),
                              dtype=np.float32)

        out: dict[str, Any] = {"image": chw, "K": K, "index": sid}
        if segm is not None:
            palm, fingers = SIDE_HAND_LABELS[meta["side"]]
            hand_mask = (segm == palm) | (segm == fingers)  # np.isin is ~5× slower here
            obj_mask = segm == LABEL_OBJECT
            if self.with_segm:
                out["segm"] = segm.astype(np.int64)
                if self.mode != "obj":
                    out["hand_mask"] = hand_mask
                if self.mode != "hand":
                    out["obj_mask"] = obj_mask
            if depth is not None and self.segmented_depth:
                depth = depth * (hand_mask | obj_mask)
        if depth is not None:
            out["depth"] = np.ascontiguousarray(depth, dtype=np.float32)
        if self.mode != "obj":
            self._hand_keys(out, meta, joints2d)
        if self.mode != "hand":
            self._object_keys(out, meta, sid)
        self._added_keys(out, meta, sid, joints2d, M, out_hw)
        return out

    def _added_keys(self, out: dict[str, Any], meta: dict[str, Any], sid: int, joints2d: np.ndarray,
                    M: np.ndarray | None, out_hw: tuple[int, int]) -> None:
        """The requested ``fields`` (see :meth:`__getitem__`); 2-D values follow the crop ``M``."""
        if "contacts" in self.fields:
            if self.mode != "obj":
                out["hand_obj_dist"] = meta["hand_obj_dist"].astype(np.float32)
                out["hand_contact"] = meta["hand_contact"].astype(bool)
            if self.mode != "hand":  # the same draw as obj_points (stream 0), so they stay aligned
                d = meta["obj_points_hand_dist"].astype(np.float32)
                pick = self.rng(sid, 0).integers(0, len(d), self.n_obj_points)
                out["obj_points_hand_dist"] = d[pick]
        if "visibility" in self.fields:
            j = np.asarray(joints2d, np.float64)
            inside = (j[:, 0] >= 0) & (j[:, 0] < out_hw[1]) & (j[:, 1] >= 0) & (j[:, 1] < out_hw[0])
            out["joints_visibility"] = meta["keypoint_visibility"].astype(np.int64)
            out["joints_in_frame"] = inside & meta["keypoint_in_frame"].astype(bool)
        if "boxes" in self.fields:
            for key in BOX_KEYS:
                box = meta[key].astype(np.float64).reshape(2, 2)
                if M is not None:  # crops scale and translate (no rotation): corners map to corners
                    box = T.transform_points(M, box)
                out[key] = box.reshape(4).astype(np.float32)
        if "views" in self.fields:
            out["scene_id"], out["view_index"] = int(meta["scene_id"]), int(meta["view_index"])
            out["world_to_cam"] = meta["world_to_cam"].astype(np.float64)
        if "sequence" in self.fields:
            for key in ("sequence_id", "frame_index", "camera_index", "num_frames", "num_cameras"):
                out[key] = int(meta[key])
            out["fps"], out["phase"] = float(meta["fps"]), str(meta["phase"])
            out["world_to_cam"] = meta["world_to_cam"].astype(np.float64)
            out["obj_to_world"] = meta["obj_to_world"].astype(np.float64)

    def _hand_keys(self, out: dict[str, Any], meta: dict[str, Any], joints2d: np.ndarray) -> None:
        # Copies: the meta table keeps its arrays, and a caller may edit a sample in place.
        j3, v3 = meta["coords_3d"].copy(), meta["verts_3d"].copy()
        out.update({
            "joints2d": np.array(joints2d, dtype=np.float32),
            "joints3d": j3, "joints3d_cv": j3 * CV_FROM_BLENDER,
            "verts3d": v3, "verts3d_cv": v3 * CV_FROM_BLENDER,
            "hand_pose": meta["hand_pose"].copy(), "pca_pose": meta["pca_pose"].copy(),
            "shape": meta["shape"].copy(), "side": meta["side"],
        })

    def _object_keys(self, out: dict[str, Any], meta: dict[str, Any], sid: int) -> None:
        A = meta["affine_transform"].astype(np.float64)
        cid, oid = meta["class_id"], meta["sample_id"]
        pts = self.objects.points(cid, oid, sid)
        pick = self.rng(sid, 0).integers(0, len(pts), self.n_obj_points)  # = np.random.choice with replacement
        cam = (pts[pick] @ A[:3, :3].T + A[:3, 3]).astype(np.float32)
        out.update({
            "obj_points": cam, "obj_points_cv": cam * CV_FROM_BLENDER,
            "affine_transform": meta["affine_transform"].copy(),
            "obj_scale": np.asarray(meta["obj_scale"], np.float32),
            "class_id": cid, "sample_id": oid,
        })
        if self.mode == "all":
            for key in ("grasp_quality", "grasp_epsilon", "grasp_volume"):
                out[key] = np.asarray(meta[key], np.float32)
        if self.return_obj_mesh:
            v, f = self.objects.mesh(cid, oid, sid)
            out["obj_verts"] = (v @ A[:3, :3].T + A[:3, 3]).astype(np.float32)
            out["obj_faces"] = f.copy()


def read_sample(root: str | os.PathLike, split: str, index: int, fields: tuple[str, ...] | list[str] = (),
                mode: str = "all", **options: Any) -> dict[str, Any]:
    """Sample ``index`` (its position in the split, as ``ObManDataset[index]``; the file number is the
    returned ``"index"``) as a dict of numpy arrays, uncropped and unaugmented: the keys and values of
    :meth:`SampleReader.__getitem__`, which ``ObManDataset`` turns into tensors.

    ``fields`` and ``mode`` as for :class:`SampleReader`; ``options`` are its other reading
    arguments (``n_obj_points``, ``seed``, ``use_exr_depth``, ``return_obj_mesh``, ``with_depth``,
    ``with_segm``, ``segmented_depth``, ``shapenet_root``, ``hand_model_dir``). Parses only this
    sample's meta; to read many samples, make one :class:`SampleReader` and index it.
    """
    for name in ("crop", "augment", "image_size"):
        if name in options:
            raise TypeError(f"read_sample reads uncropped samples; for {name}= use SampleReader")
    options.setdefault("preload_meta", False)
    return SampleReader(root, split, mode=mode, fields=fields, **options)[index]
