"""``obman-gen view DATASET INDEX``: one sample as a Rerun recording (``.rrd``).

Logged in the computer-vision camera frame (x right, y down, z forward; the dataset's
``*_cv`` values): the camera (pinhole K), the RGB image, segmentation, depth, 2-D and 3-D
keypoints with the finger chains, the hand mesh and the object mesh. Open the file with the
Rerun viewer (``rerun FILE.rrd``). Needs the ``view`` extra (rerun-sdk).
"""
from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from obman_gen.loader.read import CV_FROM_BLENDER, SampleReader, load_hand_faces
from obman_gen.dataset.layout import LABEL_OBJECT, SIDE_HAND_LABELS
from obman_gen.loader.errors import DatasetNotFoundError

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
    ``<root>/view_<split>_<index>.rrd``); returns the file's path."""
    import rerun as rr

    root = Path(root)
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
