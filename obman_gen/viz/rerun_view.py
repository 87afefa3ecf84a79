"""``obman-gen view DATASET INDEX``: one sample as a Rerun recording (``.rrd``).

Logged in the computer-vision camera frame (x right, y down, z forward; the dataset's
``*_cv`` values): the camera (pinhole K), the RGB image, segmentation, depth, 2-D and 3-D
keypoints with the finger chains, the hand mesh and the object mesh. Open the file with the
Rerun viewer (``rerun FILE.rrd``). Needs the ``view`` extra (rerun-sdk).

A sequence dataset's sample is logged with its whole clip (:func:`write_clip_recording`): in the clip's
world frame (metres, z up), on a ``frame`` timeline (sequence: the frame number) and a ``time`` one
(the frame's time at the clip's fps).
"""
from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from obman_gen.confined import Confined
from obman_gen.dataset.decode import MAX_BYTES, decode_pickle
from obman_gen.dataset.layout import LABEL_OBJECT, SIDE_HAND_LABELS, sample_paths
from obman_gen.dataset.sequence_index import clip_indices, clip_of, index_of, sequence_settings
from obman_gen.loader.errors import DatasetNotFoundError
from obman_gen.loader.index import read_meta_file
from obman_gen.loader.objects import model_dir
from obman_gen.loader.read import CV_FROM_BLENDER, SampleReader, default_intrinsics, load_hand_faces

log = logging.getLogger(__name__)

#: Joint chains of the 21 ObMan keypoints (wrist, then thumb…pinky, 4 each).
FINGERS = [[0, 1, 2, 3, 4], [0, 5, 6, 7, 8], [0, 9, 10, 11, 12], [0, 13, 14, 15, 16], [0, 17, 18, 19, 20]]


def _hand_faces(root: Path, side: str, n_verts: int) -> np.ndarray | None:
    """The dataset's own hand faces, else the shipped hand's when the vertex count matches."""
    try:
        faces, n = load_hand_faces(root / "hand_model", side)
    except FileNotFoundError:
        from obman_gen.hand import load_hand_model

        model = load_hand_model(side)
        faces, n = np.asarray(model.faces, np.int64), model.n_verts
    return faces if n == n_verts else None


def write_recording(root: str | os.PathLike, index: int, split: str = "train",
                    out: str | os.PathLike | None = None) -> Path:
    """Log sample ``index`` (the file number) of ``split`` to ``out`` (default
    ``<root>/view_<split>_<index>.rrd``); returns the file's path. In a sequence dataset, the clip
    that holds the sample (:func:`write_clip_recording`)."""
    import rerun as rr

    root = Path(root)
    seq = _sequence(root, split, int(index))
    if seq is not None:
        return write_clip_recording(root, index, split, out, seq)
    mode = "all" if (root / "objects").is_dir() else "hand"
    ds = SampleReader(root, split, mode=mode, return_obj_mesh=mode == "all")
    where = np.flatnonzero(np.asarray(ds.ids) == int(index))
    if not len(where):
        raise DatasetNotFoundError(f"{root / split}: no sample {int(index)} (it has {len(ds)}: "
                                   f"{int(ds.ids[0]) if len(ds) else '-'}..{int(ds.ids[-1]) if len(ds) else '-'})")
    s = ds[int(where[0])]
    path = Path(out) if out is not None else root / f"view_{split}_{int(index):08d}.rrd"
    path.parent.mkdir(parents=True, exist_ok=True)

    rec = rr.RecordingStream("obman-gen", recording_id=f"{root.name}/{split}/{int(index):08d}")
    rec.save(str(path))
    rec.log("world", rr.ViewCoordinates.RDF, static=True)
    rgb = (s["image"].transpose(1, 2, 0) * 255).round().astype(np.uint8)
    h, w = rgb.shape[:2]
    rec.log("world/camera", rr.Pinhole(image_from_camera=s["K"], width=w, height=h,
                                       camera_xyz=rr.ViewCoordinates.RDF), static=True)
    rec.log("world/camera/image/rgb", rr.Image(rgb), static=True)
    if "segm" in s:
        side = s.get("side", "right")
        palm, fingers = SIDE_HAND_LABELS[side]
        rec.log("world/camera/image/segm", rr.AnnotationContext(
            [(0, "background", (0, 0, 0)), (palm, "palm", (240, 80, 80)), (fingers, "fingers", (240, 160, 80)),
             (LABEL_OBJECT, "object", (40, 160, 240))]), static=True)
        rec.log("world/camera/image/segm", rr.SegmentationImage(s["segm"].astype(np.uint16)), static=True)
    if "depth" in s:
        rec.log("world/camera/image/depth", rr.DepthImage(s["depth"], meter=1.0), static=True)
    if "joints2d" in s:
        j2 = s["joints2d"]
        rec.log("world/camera/image/keypoints", rr.Points2D(j2, radii=1.5), static=True)
        rec.log("world/camera/image/skeleton", rr.LineStrips2D([j2[c] for c in FINGERS]), static=True)
        j3 = s["joints3d_cv"]
        rec.log("world/hand/keypoints", rr.Points3D(j3, radii=0.002), static=True)
        rec.log("world/hand/skeleton", rr.LineStrips3D([j3[c] for c in FINGERS]), static=True)
        verts = s["verts3d_cv"]
        faces = _hand_faces(root, s["side"], len(verts))
        rec.log("world/hand/mesh", rr.Mesh3D(vertex_positions=verts, triangle_indices=faces,
                                             albedo_factor=(224, 172, 140)) if faces is not None
                else rr.Points3D(verts, radii=0.001), static=True)
    if "obj_verts" in s:
        rec.log("world/object/mesh", rr.Mesh3D(vertex_positions=s["obj_verts"] * CV_FROM_BLENDER,
                                               triangle_indices=s["obj_faces"], albedo_factor=(40, 160, 240)),
                static=True)
    rec.flush()
    rec.disconnect()
    log.debug("view: %s", path)
    return path


def _sequence(root: Path, split: str, index: int) -> tuple[int, int, float] | None:
    """(frames, cameras, fps) when ``root`` is a sequence dataset (its card, else the sample's meta)."""
    import json

    try:
        card = json.loads((root / "dataset_card.json").read_text())
    except (OSError, ValueError):
        card = None
    try:
        meta = read_meta_file(sample_paths(root, split, index)["meta"], int(index), Confined(root))
    except Exception:  # noqa: BLE001 - a missing sample is named by the still path's reader
        meta = None
    return sequence_settings(card, meta if isinstance(meta, dict) else None)


def _cv_camera_to_world(world_to_cam: np.ndarray) -> np.ndarray:
    """(4,4) the OpenCV camera frame (x right, y down, z forward) -> the clip's world, from the meta's
    ``world_to_cam`` (world -> Blender camera frame)."""
    return np.linalg.inv(np.asarray(world_to_cam, np.float64)) @ np.diag([1.0, -1.0, -1.0, 1.0])


def _transform(M: np.ndarray):
    import rerun as rr

    return rr.Transform3D(translation=M[:3, 3], mat3x3=M[:3, :3])


def write_clip_recording(root: str | os.PathLike, index: int, split: str = "train",
                         out: str | os.PathLike | None = None,
                         seq: tuple[int, int, float] | None = None) -> Path:
    """Log the clip holding sample ``index`` of a sequence dataset to ``out`` (default
    ``<root>/view_<split>_<index>.rrd``); returns the file's path.

    Entities, in the clip's world (metres, z up; ``world_to_cam`` and ``obj_to_world`` of the metas):
    ``world/cam<k>`` each camera's pose (OpenCV camera -> world: ``inv(world_to_cam) · diag(1,-1,-1,1)``;
    static when it is the same in every frame, else per frame) and pinhole (``cam_intr``), with
    ``image/rgb`` (the frame's JPEG) and ``image/keypoints`` (``coords_2d``) per frame;
    ``world/hand/{mesh,keypoints,skeleton}`` per frame (``inv(world_to_cam)`` applied to ``verts_3d`` and
    ``coords_3d`` of the frame's first camera); ``world/object`` the object's pose per frame
    (``obj_to_world``) over its static ``world/object/mesh`` (the model scaled by ``obj_scale``: metres,
    the object's frame); ``clip/phase`` the phase per frame. Timelines: ``frame`` (sequence) and ``time``
    (seconds at the clip's fps). ``seq``: (frames, cameras, fps), read from the dataset when None.
    """
    import rerun as rr
    from PIL import Image

    root = Path(root)
    seq = seq if seq is not None else _sequence(root, split, int(index))
    if seq is None:
        raise DatasetNotFoundError(f"{root / split}: sample {int(index)} is not a frame of a sequence dataset")
    T, K, fps = seq
    c = clip_of(int(index), T, K)[0]
    metas: dict[tuple[int, int], dict] = {}
    for i in clip_indices(c, T, K):
        p = sample_paths(root, split, i)["meta"]
        if p.is_file():
            _, k, t = clip_of(i, T, K)
            metas[(k, t)] = read_meta_file(p, i, Confined(root))
    if not metas:
        span = clip_indices(c, T, K)
        raise DatasetNotFoundError(f"{root / split}: no sample {int(index)} (nor any frame of its clip {c}, samples "
                                   f"{span.start}..{span.stop - 1})")
    path = Path(out) if out is not None else root / f"view_{split}_{int(index):08d}.rrd"
    path.parent.mkdir(parents=True, exist_ok=True)
    first = metas[min(metas)]
    rec = rr.RecordingStream("obman-gen", recording_id=f"{root.name}/{split}/clip{c:06d}")
    rec.save(str(path))
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    side = str(first.get("side", "right"))
    verts0 = np.asarray(first["verts_3d"], np.float32)
    faces = _hand_faces(root, side, len(verts0))
    # The object: its mesh once, in its own metric frame; its pose per frame.
    files = Confined(root)
    obj_pkl = model_dir(root / "objects", str(first["class_id"]), str(first["sample_id"]), files) / "model_normalized.pkl"
    if files.is_file(obj_pkl):
        model = decode_pickle(files.read(obj_pkl, MAX_BYTES["object"]), str(obj_pkl))
        rec.log("world/object/mesh", rr.Mesh3D(
            vertex_positions=np.asarray(model["vertices"], np.float64) * float(first["obj_scale"]),
            triangle_indices=np.asarray(model["faces"], np.int64), albedo_factor=(40, 160, 240)), static=True)
    moving = set()  # cameras whose pose changes over the clip (an orbit): logged per frame
    for k in range(K):
        frames = [metas[(k, t)] for t in range(T) if (k, t) in metas]
        if not frames:
            continue
        m0 = frames[0]
        rgb = sample_paths(root, split, index_of(c, k, min(t for t in range(T) if (k, t) in metas), T, K))["rgb"]
        try:
            with Image.open(rgb) as im:  # reads the header only
                w, h = im.size
        except OSError:  # no image: ObMan's size (the pinhole still places the camera)
            w, h = 256, 256
        K_cam = np.asarray(m0["cam_intr"] if "cam_intr" in m0 else default_intrinsics(w, h), np.float64)
        rec.log(f"world/cam{k}", rr.Pinhole(image_from_camera=K_cam, width=w, height=h,
                                            camera_xyz=rr.ViewCoordinates.RDF), static=True)
        if all(np.array_equal(np.asarray(m["world_to_cam"]), np.asarray(m0["world_to_cam"])) for m in frames):
            rec.log(f"world/cam{k}", _transform(_cv_camera_to_world(m0["world_to_cam"])), static=True)
        else:
            moving.add(k)
    for t in range(T):
        here = [(k, metas[(k, t)]) for k in range(K) if (k, t) in metas]
        if not here:
            continue
        rec.set_time("frame", sequence=t)
        rec.set_time("time", duration=t / fps)
        for k, m in here:
            if k in moving:
                rec.log(f"world/cam{k}", _transform(_cv_camera_to_world(m["world_to_cam"])))
            rgb = sample_paths(root, split, index_of(c, k, t, T, K))["rgb"]
            if rgb.is_file():
                rec.log(f"world/cam{k}/image/rgb", rr.EncodedImage(contents=rgb.read_bytes(), media_type="image/jpeg"))
            j2 = np.asarray(m["coords_2d"], np.float32)
            rec.log(f"world/cam{k}/image/keypoints", rr.Points2D(j2, radii=1.5))
            rec.log(f"world/cam{k}/image/skeleton", rr.LineStrips2D([j2[q] for q in FINGERS]))
        k, m = here[0]
        Wi = np.linalg.inv(np.asarray(m["world_to_cam"], np.float64))
        verts = np.asarray(m["verts_3d"], np.float64) @ Wi[:3, :3].T + Wi[:3, 3]
        j3 = np.asarray(m["coords_3d"], np.float64) @ Wi[:3, :3].T + Wi[:3, 3]
        rec.log("world/hand/mesh", rr.Mesh3D(vertex_positions=verts, triangle_indices=faces,
                                             albedo_factor=(224, 172, 140)) if faces is not None
                else rr.Points3D(verts, radii=0.001))
        rec.log("world/hand/keypoints", rr.Points3D(j3, radii=0.002))
        rec.log("world/hand/skeleton", rr.LineStrips3D([j3[q] for q in FINGERS]))
        rec.log("world/object", _transform(np.asarray(m["obj_to_world"], np.float64)))
        rec.log("clip/phase", rr.TextLog(str(m.get("phase", "?"))))
    rec.flush()
    rec.disconnect()
    log.debug("view: clip %d of %s -> %s", c, split, path)
    return path
