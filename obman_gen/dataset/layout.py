"""Paths of the ObMan on-disk layout (see docs/dataset_format.md)."""
from __future__ import annotations

from pathlib import Path

IMAGE_DIRS = {"HO": "rgb", "H": "rgb_hand", "O": "rgb_obj"}
SPLITS = ("train", "val", "test")

#: The 21 rows of ``coords_3d`` / ``coords_2d``: the wrist, then per finger (thumb, index, middle,
#: ring, pinky) its joints 1-3 and its tip vertex. Written out, not derived from the hand schema, so
#: that ``verify`` holds the schema to the format.
KEYPOINT_ORDER: tuple[str, ...] = (
    "wrist",
    "thumb1", "thumb2", "thumb3", "thumb_tip",
    "index1", "index2", "index3", "index_tip",
    "middle1", "middle2", "middle3", "middle_tip",
    "ring1", "ring2", "ring3", "ring_tip",
    "pinky1", "pinky2", "pinky3", "pinky_tip",
)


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


def hand_model_file(root: str | Path, side: str) -> Path | None:
    """The hand model file a dataset was rendered with (``hand_model/``): the embedded hand's copy,
    a MANO file, or the file a ``MANO_<SIDE>.pkl.source.txt`` names (MANO is referenced, not copied);
    None when the dataset has none."""
    d = Path(root) / "hand_model"
    for cand in (d / f"EMBEDDED_{side.upper()}.pkl", d / f"MANO_{side.upper()}.pkl"):
        if cand.is_file():
            return cand
    ref = d / f"MANO_{side.upper()}.pkl.source.txt"
    if ref.is_file():
        lines = ref.read_text().splitlines()
        return Path(lines[0].strip()) if lines else None
    return None
