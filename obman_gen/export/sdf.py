"""A sample's DeepSDF-style signed-distance samples, as gSDF and AlignSDF read them.

Computed from the sample's own posed meshes (:mod:`obman_gen.export.posed`, OpenCV camera frame)
with the project's exact signed distance (:mod:`obman_gen.geometry.sdf_sampling`), so there is no
OpenGL and no watertightness failure. The draws of sample ``index`` of ``split`` come from
``derive_rng(base_seed, "sdf", "<split>/<index>")``: the same files whether they are written at
render time (``render.sdf_samples``) or by ``obman-gen export``.

Files (docs/dataset_format.md, "SDF samples"): ``sdf_hand`` and ``sdf_obj`` with ``pos``/``neg``
(N,4) float32 [x, y, z, sdf to the file's own mesh], ``pos_other``/``neg_other`` (N,1) the sdf to the
other mesh, ``lab_*`` (N,4) int32 labels of the nearest hand face [finger, part, contact, seal];
``sdf_norm`` with ``offset`` (3,) and ``scale`` (1,) float32: p_norm = (p_cv + offset) · scale.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from obman_gen.atomic import write_bytes
from obman_gen.dataset.layout import sdf_paths
from obman_gen.dataset.npz import npz_bytes, read_npz
from obman_gen.export.posed import PosedSample
from obman_gen.geometry.sdf_sampling import sample_pair
from obman_gen.seeding import derive_rng

#: Points per mesh, as DeepSDF's and AlignSDF's PreprocessMesh draw them.
DEFAULT_POINTS = 20000


@dataclass
class SdfFiles:
    """The three arrays-dicts of one sample: ``hand``, ``obj`` (the samples) and ``norm``."""

    hand: dict[str, np.ndarray]
    obj: dict[str, np.ndarray]
    norm: dict[str, np.ndarray]

    def as_bytes(self) -> dict[str, bytes]:
        """{'sdf_hand', 'sdf_obj', 'sdf_norm'} -> deterministic .npz bytes (the samples deflated: the
        label columns are mostly zeros, so the files are about 40% of their plain size)."""
        return {"sdf_hand": npz_bytes(self.hand, compress=True), "sdf_obj": npz_bytes(self.obj, compress=True),
                "sdf_norm": npz_bytes(self.norm)}


def sdf_rng(base_seed: int, split: str, index: int) -> np.random.Generator:
    """The generator of sample ``index``'s SDF draws (the same at render time and at export)."""
    return derive_rng(base_seed, "sdf", f"{split}/{int(index)}")


def sample_sdf(posed: PosedSample, base_seed: int, n_points: int = DEFAULT_POINTS) -> SdfFiles:
    """The SDF samples of one posed sample (normalised OpenCV-frame coordinates)."""
    hand, obj, norm = sample_pair(posed.hand_verts, posed.hand_faces, posed.hand_labels, posed.obj_verts,
                                  posed.obj_faces, sdf_rng(base_seed, posed.split, posed.index), n_points=n_points)
    return SdfFiles(hand, obj, {"offset": np.asarray(norm["offset"], np.float32).reshape(3),
                                "scale": np.asarray(norm["scale"], np.float32).reshape(1)})


def write_sdf(root: str | Path, split: str, index: int, files: SdfFiles) -> None:
    """Write a sample's SDF files into a dataset (``sdf_norm`` last: it marks them complete)."""
    paths = sdf_paths(root, split, index)
    for key, data in files.as_bytes().items():
        write_bytes(paths[key], data)


def read_sdf(root: str | Path, split: str, index: int) -> SdfFiles | None:
    """A dataset's render-time SDF files of a sample, or None when it has none (or not all three)."""
    paths = sdf_paths(root, split, index)
    if not paths["sdf_norm"].is_file():
        return None
    return SdfFiles(read_npz(paths["sdf_hand"]), read_npz(paths["sdf_obj"]), read_npz(paths["sdf_norm"]))


def points_of(files: SdfFiles) -> int:
    """How many samples the hand file holds (pos + neg), to tell whether stored files match a request."""
    return int(len(files.hand["pos"]) + len(files.hand["neg"]))
