"""``obman-gen verify``: check a dataset against the ObMan contract and its own records.

Checks per sample: every file present and decodable; meta keys; coords_2d equals the
projection of coords_3d; label values allowed; 8-bit depth decodes to the EXR depth
within quantisation; visibility thresholds; the MANO pose reproduces verts_3d; the
object model transforms into the camera. Per shard: completion record, counts and
meta checksums. Returns a list of problems (empty = valid).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from obman_gen.dataset.depth8 import decode_depth8
from obman_gen.dataset.layout import SPLITS, sample_paths
from obman_gen.dataset.meta import REQUIRED_META_KEYS
from obman_gen.dataset.writer import read_meta
from obman_gen.safe_pickle import safe_load

ALLOWED_LABELS = set(range(0, 25)) | {100}
HAND_LABELS = {21, 22, 23, 24}


@dataclass
class VerifyReport:
    samples: dict[str, int] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def _read_exr(path: Path) -> dict[str, np.ndarray]:
    import OpenEXR

    return {k: v.pixels for k, v in OpenEXR.File(str(path)).channels().items()}


def verify_sample(root: Path, split: str, index: int, hand=None, min_hand: int = 100,
                  min_ratio: float = 0.4) -> list[str]:
    p = sample_paths(root, split, index)
    where = f"{split}/{index:08d}"
    probs = [f"{where}: missing {k} ({v})" for k, v in p.items() if not v.is_file()]
    if probs:
        return probs
    try:
        meta = read_meta(p["meta"])
    except Exception as exc:  # a crafted meta is refused by the restricted unpickler: nothing from it runs
        return [f"{where}: meta unreadable ({type(exc).__name__}: {exc})"]
    missing = [k for k in REQUIRED_META_KEYS if k not in meta]
    if missing:
        probs.append(f"{where}: meta lacks {missing}")
        return probs
    K = np.asarray(meta.get("cam_intr", [[480, 0, 128], [0, 480, 128], [0, 0, 1]]), dtype=np.float64)
    X = np.asarray(meta["coords_3d"], dtype=np.float64) * np.array([1.0, -1.0, -1.0])
    uv = X @ K.T
    uv = uv[:, :2] / uv[:, 2:]
    err = np.abs(uv - np.asarray(meta["coords_2d"], dtype=np.float64)).max()
    if err > 1e-3:
        probs.append(f"{where}: coords_2d differs from the projection of coords_3d by {err:.4f} px")
    segm = cv2.imread(str(p["segm"]), cv2.IMREAD_COLOR)
    depth = cv2.imread(str(p["depth"]), cv2.IMREAD_COLOR)
    rgbs = [cv2.imread(str(p[k]), cv2.IMREAD_COLOR) for k in ("rgb", "rgb_hand", "rgb_obj")]
    if segm is None or depth is None or any(x is None for x in rgbs):
        return probs + [f"{where}: an image does not decode"]
    bad = set(np.unique(segm).tolist()) - ALLOWED_LABELS
    if bad:
        probs.append(f"{where}: segmentation has labels outside the ObMan set: {sorted(bad)}")
    ho, h, o = segm[..., 0], segm[..., 1], segm[..., 2]
    if (h == 100).any():
        probs.append(f"{where}: object label in the hand-only view")
    if np.isin(o, list(HAND_LABELS)).any():
        probs.append(f"{where}: hand label in the object-only view")
    n_hand = int(np.isin(ho, list(HAND_LABELS)).sum())
    n_o = int((o == 100).sum())
    ratio = (ho == 100).sum() / max(n_o, 1)
    if n_hand < min_hand:
        probs.append(f"{where}: {n_hand} hand pixels < {min_hand}")
    if ratio < min_ratio - 1e-9:
        probs.append(f"{where}: object visibility {ratio:.2f} < {min_ratio}")
    exr = _read_exr(p["depth_exr"])
    for c, (view, prefix) in enumerate(zip(("HO", "H", "O"), ("", "hand_", "obj_"))):
        d8 = depth[..., c]
        fg = d8 > 0
        if fg.any() and d8.max() != 255:
            probs.append(f"{where}: depth channel {c} maximum is {d8.max()}, consumers require 255")
        dec = decode_depth8(d8, meta[f"{prefix}depth_min"], meta[f"{prefix}depth_max"])
        ref = exr[view]
        if ((ref > 0) != fg).any():
            probs.append(f"{where}: depth {view}: 8-bit foreground differs from the EXR's")
        span = abs(meta[f"{prefix}depth_min"] - meta[f"{prefix}depth_max"])
        if fg.any() and np.abs(dec[fg] - ref[fg]).max() > span / 254 * 0.51 + 1e-6:
            probs.append(f"{where}: depth {view}: 8-bit decode differs from the EXR by "
                         f"{np.abs(dec[fg] - ref[fg]).max() * 1e3:.2f} mm")
        seg_fg = segm[..., c] > 0
        if (seg_fg != fg).mean() > 0.01:
            probs.append(f"{where}: depth {view} foreground disagrees with the segmentation on "
                         f"{100 * (seg_fg != fg).mean():.1f}% of pixels")
    if hand is not None:
        out = hand.forward(pose=np.asarray(meta["hand_pose"], np.float64)[None],
                           trans=np.asarray(meta["hand_trans"], np.float64)[None])
        e = np.abs(out.verts[0] - meta["verts_3d"]).max()
        if e > 1e-4:
            probs.append(f"{where}: hand_pose/hand_trans reproduce verts_3d only to {e * 1e3:.2f} mm")
    obj_pkl = root / Path(meta["obj_path"]).with_suffix(".pkl")
    if not obj_pkl.is_file():
        probs.append(f"{where}: object model {obj_pkl} missing")
        return probs
    # The object model, moved by affine_transform, must project onto the object's pixels in O.
    try:
        v = np.asarray(safe_load(obj_pkl)["vertices"], dtype=np.float64).reshape(-1, 3)
    except Exception as exc:  # a crafted file is refused here (UnsafePickleError), before anything uses it
        return probs + [f"{where}: object model unreadable ({type(exc).__name__}: {exc})"]
    A = np.asarray(meta["affine_transform"], np.float64)
    cam = (v @ A[:3, :3].T + A[:3, 3]) * np.array([1.0, -1.0, -1.0])
    pix = cam @ K.T
    pix = np.rint(pix[:, :2] / pix[:, 2:]).astype(int)
    hgt, wid = o.shape
    inside = (pix[:, 0] >= 0) & (pix[:, 0] < wid) & (pix[:, 1] >= 0) & (pix[:, 1] < hgt)
    mask = cv2.dilate((o == 100).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    on = mask[pix[inside, 1], pix[inside, 0]].mean() if inside.any() else 0.0
    if on < 0.95:
        probs.append(f"{where}: only {100 * on:.0f}% of the object model, moved by affine_transform, projects onto "
                     f"the object's pixels")
    return probs


def _check_hand_model_files(folder: Path) -> list[str]:
    """Every hand model file a consumer would load (restricted unpickler, MANO schema)."""
    from obman_gen.hand.mano_pkl import read_mano_pkl

    probs = []
    for pkl in sorted(folder.glob("*.pkl")) if folder.is_dir() else []:
        try:
            read_mano_pkl(pkl)
        except Exception as exc:
            probs.append(str(exc))  # names the file
    return probs


def _thresholds(root: Path) -> tuple[int, float]:
    """The visibility thresholds the dataset was rendered with (its resolved config), else ObMan's."""
    import tomllib

    cfg_path = root / "config.resolved.toml"
    if cfg_path.is_file():
        r = tomllib.loads(cfg_path.read_text()).get("render", {})
        return int(r.get("min_hand_pixels", 100)), float(r.get("min_obj_visibility", 0.4))
    return 100, 0.4


def verify_dataset(root: str | Path, hand=None, check_every: int = 1) -> VerifyReport:
    root = Path(root)
    rep = VerifyReport()
    if not root.is_dir():
        rep.problems.append(f"{root}: not a dataset folder")
        return rep
    min_hand, min_ratio = _thresholds(root)
    if not (root / "hand_model").is_dir():
        rep.problems.append(f"{root}: hand_model/ missing")
    rep.problems += _check_hand_model_files(root / "hand_model")
    for split in SPLITS:
        meta_dir = root / split / "meta"
        if not meta_dir.is_dir():
            continue
        names = sorted(meta_dir.glob("*.pkl"))
        idx = [int(p.stem) for p in names]
        rep.samples[split] = len(idx)
        if idx and idx != list(range(len(idx))):
            rep.problems.append(f"{split}: sample indices are not dense 0..{len(idx) - 1}")
        for k, i in enumerate(idx):
            if k % check_every == 0:
                rep.problems += verify_sample(root, split, i, hand, min_hand, min_ratio)
    for rec_path in sorted((root / "shards").glob("shard_*[0-9].json")):
        rec = json.loads(rec_path.read_text())
        for i_str, sha in rec["meta_sha256"].items():
            mp = sample_paths(root, rec["split"], int(i_str))["meta"]
            if not mp.is_file() or hashlib.sha256(mp.read_bytes()).hexdigest() != sha:
                rep.problems.append(f"{rec_path.name}: sample {rec['split']}/{int(i_str):08d} missing or changed "
                                    f"since the shard completed")
        if len(rec["meta_sha256"]) != rec["n_samples"]:
            rep.problems.append(f"{rec_path.name}: records {len(rec['meta_sha256'])} checksums for {rec['n_samples']} samples")
    return rep
