"""``obman-gen export --format gsdf``: the layout gSDF (Chen et al., CVPR 2023; zerchen/gSDF) reads
with its ``datasets/obman/obman.py`` and ``datasets/sdf_dataset.py``.

Written under ``OUT``::

    obman_<stage>.json                COCO style: images [{id, file_name}], annotations [...] (below)
    splits/<stage>_<tag>.json         the annotation ids, as 8-digit strings
    data/<stage>/rgb/<id>.jpg         the HO image (the dataset's own file, linked or copied)
    data/<stage>/segm/<id>.png        the segmentation (read with gSDF's use_inria_aug)
    data/<stage>/sdf_hand/<id>.npz    SDF samples (obman_gen.export.sdf), also sdf_obj/
    data/<stage>/mesh_hand/<id>.obj   the closed posed hand and the posed object (OpenCV frame, m),
    data/<stage>/mesh_obj/<id>.obj    for the Chamfer / F-score evaluation (test; every stage with --meshes all)

gSDF looks for the JSON files and ``splits/`` in its own tree: copy them into
``<gSDF>/datasets/obman/`` and link ``data`` there (docs/dataset_format.md, "Exports").

An annotation (metres, OpenCV camera frame): ``id`` = ``image_id`` = the sample's number, ``bbox``
[0, 0, W, H], ``hand_joints_3d`` (21,3), ``hand_poses`` (48) (global rotation in the OpenCV frame,
then the 45 finger values), ``obj_transform`` (4,4) without the scale, ``obj_center_3d`` (3),
``obj_corners_3d`` / ``obj_rest_corners_3d`` (8,3), ``sdf_scale`` (1), ``sdf_offset`` (3).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from obman_gen.export.posed import PosedSample

#: What gSDF hard-codes: 256×256 images, fx = fy = 480, cx = cy = 128, right hands.
IMAGE_HW = (256, 256)
INTRINSICS = np.array([[480.0, 0.0, 128.0], [0.0, 480.0, 128.0], [0.0, 0.0, 1.0]])
SIDES = ("right",)


def data_dir(out: Path, stage: str) -> Path:
    return Path(out) / "data" / stage


def sample_files(out: Path, stage: str, index: int) -> dict[str, Path]:
    """Every file one sample may get (the meshes only where they are written)."""
    d, n = data_dir(out, stage), f"{int(index):08d}"
    return {"rgb": d / "rgb" / f"{n}.jpg", "segm": d / "segm" / f"{n}.png",
            "sdf_hand": d / "sdf_hand" / f"{n}.npz", "sdf_obj": d / "sdf_obj" / f"{n}.npz",
            "mesh_hand": d / "mesh_hand" / f"{n}.obj", "mesh_obj": d / "mesh_obj" / f"{n}.obj"}


def annotation(posed: PosedSample, norm: dict[str, np.ndarray], image_hw: tuple[int, int]) -> dict[str, Any]:
    """The sample's COCO annotation, as gSDF's cocoify_obman.py writes it."""
    T = posed.obj_transform
    return {
        "id": posed.index, "image_id": posed.index, "bbox": [0, 0, int(image_hw[1]), int(image_hw[0])],
        "hand_joints_3d": _list(posed.joints), "hand_poses": _list(posed.hand_pose_cv),
        "obj_transform": _list(T), "obj_center_3d": _list(T[:3, 3]),
        "obj_corners_3d": _list(posed.obj_corners), "obj_rest_corners_3d": _list(posed.obj_rest_corners),
        "sdf_scale": _list(np.asarray(norm["scale"]).reshape(1)), "sdf_offset": _list(np.asarray(norm["offset"]).reshape(3)),
    }


def _list(a: np.ndarray) -> list:
    """float32 values as JSON numbers (what gSDF reads with np.array(..., dtype=float32))."""
    return np.asarray(a, np.float32).astype(np.float64).tolist()


def index_files(annotations: list[dict[str, Any]]) -> tuple[dict[str, Any], list[str]]:
    """(the COCO document, the split list) of one stage's annotations, sorted by id."""
    anns = sorted(annotations, key=lambda a: a["id"])
    # No "categories": with it pycocotools indexes every annotation by a category_id, which gSDF's
    # own files do not have either.
    doc = {"images": [{"id": a["image_id"], "file_name": f"{a['image_id']:08d}"} for a in anns],
           "annotations": anns}
    return doc, [f"{a['id']:08d}" for a in anns]


def index_paths(out: Path, stage: str, tag: str) -> dict[str, Path]:
    return {"coco": Path(out) / f"obman_{stage}.json", "split": Path(out) / "splits" / f"{stage}_{tag}.json"}
