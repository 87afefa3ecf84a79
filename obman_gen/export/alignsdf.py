"""``obman-gen export --format alignsdf``: the layout AlignSDF (Chen et al., ECCV 2022;
zerchen/AlignSDF) reads with ``utils.data.SDFSamples`` (training) and ``ImagesInput`` / its
evaluation (test).

Written under ``OUT/data/obman/`` (AlignSDF opens ``data/obman/...`` relative to where it runs, and
needs "obman" in the path)::

    <stage>/rgb/<id>.jpg            the HO image (linked or copied)
    <stage>/meta/<id>.pkl           ObMan's meta (Blender camera frame, as stored) plus
                                    obj_corners_3d and obj_rest_corners_3d (9,3) float32 (row 0 the
                                    centre, rows 1-8 gSDF's corner order), coords_3d float32 and
                                    hand_pose as the 45 finger values (what AlignSDF's create_lmdb packs)
    <stage>/norm/<id>.npz           offset (3,), scale (1,)
    <stage>/sdf_hand/<id>.npz       SDF samples, also sdf_obj/ (obman_gen.export.sdf)
    <stage>/mesh_hand/<id>.obj      posed closed hand and posed object, OpenCV frame (test; all with --meshes all)
    splits/obman_<stage>.json       {"<stage>": [ids as 8-digit strings]} (AlignSDF's TrainSplit)
    input/obman_<stage>.json        {"filenames": ["data/obman/<stage>/rgb/<id>.jpg", ...]} (its reconstruct input)
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from obman_gen.export.posed import E, PosedSample

IMAGE_HW = (256, 256)
INTRINSICS = np.array([[480.0, 0.0, 128.0], [0.0, 480.0, 128.0], [0.0, 0.0, 1.0]])
SIDES = ("right",)


def data_dir(out: Path, stage: str) -> Path:
    return Path(out) / "data" / "obman" / stage


def sample_files(out: Path, stage: str, index: int) -> dict[str, Path]:
    d, n = data_dir(out, stage), f"{int(index):08d}"
    return {"rgb": d / "rgb" / f"{n}.jpg", "meta": d / "meta" / f"{n}.pkl", "norm": d / "norm" / f"{n}.npz",
            "sdf_hand": d / "sdf_hand" / f"{n}.npz", "sdf_obj": d / "sdf_obj" / f"{n}.npz",
            "mesh_hand": d / "mesh_hand" / f"{n}.obj", "mesh_obj": d / "mesh_obj" / f"{n}.obj"}


def meta(posed: PosedSample) -> dict[str, Any]:
    """The sample's meta for AlignSDF: ObMan's keys as stored (Blender camera frame) plus the boxes.
    AlignSDF multiplies both corner arrays by diag(1,−1,−1) itself."""
    m = {k: v for k, v in posed.meta.items()}
    T = posed.obj_transform
    centre_b = E @ T[:3, 3]
    corners_b = posed.obj_corners @ E
    rest = posed.obj_rest_corners
    m["coords_3d"] = np.asarray(posed.meta["coords_3d"], np.float32)
    m["obj_corners_3d"] = np.vstack([centre_b, corners_b]).astype(np.float32)
    m["obj_rest_corners_3d"] = np.vstack([rest.mean(0), rest]).astype(np.float32)
    m["hand_pose"] = np.asarray(posed.meta["hand_pose"], np.float32)[3:]
    return m


def index_paths(out: Path, stage: str) -> dict[str, Path]:
    return {"split": Path(out) / "splits" / f"obman_{stage}.json", "input": Path(out) / "input" / f"obman_{stage}.json"}


def index_files(stage: str, ids: list[int]) -> dict[str, Any]:
    ids = sorted(ids)
    return {"split": {stage: [f"{i:08d}" for i in ids]},
            "input": {"filenames": [f"data/obman/{stage}/rgb/{i:08d}.jpg" for i in ids]}}
