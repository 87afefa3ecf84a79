"""Body poses from MoCap: AMASS-style SMPL+H ``.npz`` sequences (ObMan drew CMU MoCap frames).

Each file holds one sequence: ``poses`` (T,156) SMPL+H axis-angle = 3 global + 63 body
(joints 1..21) + 90 hands (45 left, 45 right); optional ``trans`` (T,3), ``betas``,
``mocap_framerate``. Only the body part is used (the grasp supplies the right hand and the
root is solved by :func:`.smplh.fit_to_hand`).

Splits are by *sequence* (file), never by frame, so no sequence's frames straddle splits:
a file goes to train / val / test by a hash of its file name (deterministic, independent of
the file list and its order): ``u = sha256(name) / 2**64`` against ``fractions``.
"""
from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from obman_gen.errors import UserError

SPLITS = ("train", "val", "test")
POSE_WIDTH = 156
N_BODY_JOINTS = 21


class MocapFileError(UserError, ValueError):
    """A MoCap file is unreadable or not in the AMASS SMPL+H layout."""


def split_of(path: str | os.PathLike, fractions: Sequence[float] = (0.8, 0.1, 0.1)) -> str:
    """train / val / test for a sequence file, from the sha256 of its file name."""
    name = Path(path).name
    u = int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:8], "big") / 2.0**64
    total = float(sum(fractions))
    edge = 0.0
    for split, frac in zip(SPLITS, fractions):
        edge += frac / total
        if u < edge:
            return split
    return SPLITS[-1]


@dataclass
class MocapSequence:
    path: Path
    body: np.ndarray  # (T,21,3)
    framerate: float | None = None
    betas: np.ndarray | None = None


def read_sequence(path: str | os.PathLike) -> MocapSequence:
    """Read one AMASS-style npz; raises :class:`MocapFileError` naming the file."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            keys = set(z.files)
            if "poses" not in keys:
                raise MocapFileError(f"{path}: no 'poses' array (keys: {sorted(keys)}); expected an AMASS-style "
                                     f"SMPL+H npz with poses (T,{POSE_WIDTH})")
            poses = np.asarray(z["poses"], dtype=np.float64)
            rate = float(z["mocap_framerate"]) if "mocap_framerate" in keys else None
            betas = np.asarray(z["betas"], dtype=np.float64) if "betas" in keys else None
    except MocapFileError:
        raise
    except Exception as exc:
        raise MocapFileError(f"{path}: not a readable MoCap npz ({type(exc).__name__}: {exc})") from exc
    if poses.ndim != 2 or poses.shape[1] != POSE_WIDTH or len(poses) == 0:
        raise MocapFileError(f"{path}: 'poses' has shape {poses.shape}, expected (T>0,{POSE_WIDTH}) SMPL+H "
                             f"(3 global + 63 body + 90 hands)")
    if not np.all(np.isfinite(poses)):
        raise MocapFileError(f"{path}: 'poses' contains non-finite values")
    body = poses[:, 3:3 + 3 * N_BODY_JOINTS].reshape(-1, N_BODY_JOINTS, 3)
    return MocapSequence(path=path, body=body, framerate=rate, betas=betas)


@dataclass
class MocapPoses:
    """SMPL+H body poses from AMASS-style npz files, split by sequence.

    ``MocapPoses(paths)`` reads every file eagerly (body part only: 504 bytes a frame);
    ``sample(rng, split)`` draws a sequence uniformly, then a frame uniformly -> (21,3).
    Folders in ``npz_paths`` are searched recursively for ``*.npz``.
    """

    npz_paths: Iterable[str | os.PathLike]
    fractions: Sequence[float] = (0.8, 0.1, 0.1)
    sequences: dict[str, list[MocapSequence]] = field(init=False)

    def __post_init__(self) -> None:
        files: list[Path] = []
        for p in self.npz_paths:
            p = Path(p)
            if p.is_dir():
                files.extend(sorted(p.rglob("*.npz")))
            elif p.is_file():
                files.append(p)
            else:
                raise MocapFileError(f"{p}: MoCap file or folder not found")
        if not files:
            raise MocapFileError("no MoCap .npz files given")
        self.sequences = {s: [] for s in SPLITS}
        for f in sorted(set(files)):
            self.sequences[split_of(f, self.fractions)].append(read_sequence(f))

    def files(self, split: str) -> list[Path]:
        return [s.path for s in self.sequences[split]]

    def n_frames(self, split: str) -> int:
        return sum(len(s.body) for s in self.sequences[split])

    def sample(self, rng: np.random.Generator, split: str = "train") -> np.ndarray:
        """(21,3) body pose (SMPL+H joints 1..21) of a random frame of a random ``split`` sequence."""
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        seqs = self.sequences[split]
        if not seqs:
            counts = {s: len(v) for s, v in self.sequences.items()}
            raise MocapFileError(f"no MoCap sequence falls in split {split!r} (sequences per split: {counts}); "
                                 f"give more files")
        seq = seqs[int(rng.integers(len(seqs)))]
        return seq.body[int(rng.integers(len(seq.body)))].copy()
