"""Paths of the ObMan on-disk layout (see docs/dataset_format.md)."""
from __future__ import annotations

from pathlib import Path

IMAGE_DIRS = {"HO": "rgb", "H": "rgb_hand", "O": "rgb_obj"}
SPLITS = ("train", "val", "test")


def sample_name(index: int) -> str:
    return f"{index:08d}"


def sample_paths(root: str | Path, split: str, index: int) -> dict[str, Path]:
    """Every file of one sample; 'meta' is written last and marks the sample complete."""
    base = Path(root) / split
    n = sample_name(index)
    return {
        "rgb": base / "rgb" / f"{n}.jpg",
        "rgb_hand": base / "rgb_hand" / f"{n}.jpg",
        "rgb_obj": base / "rgb_obj" / f"{n}.jpg",
        "segm": base / "segm" / f"{n}.png",
        "depth": base / "depth" / f"{n}.png",
        "depth_exr": base / "depth_exr" / f"{n}.exr",
        "meta": base / "meta" / f"{n}.pkl",
    }


def object_dir(root: str | Path, class_id: str, sample_id: str) -> Path:
    return Path(root) / "objects" / class_id / sample_id / "models"
