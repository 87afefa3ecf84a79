"""``obman-gen verify``: check a dataset against the ObMan contract and its own records.

One function per check of a sample, in the order :func:`verify_sample` runs them: every file
present and decodable (JPEGs strictly: libjpeg only warns on a truncated or damaged file);
``check_reprojection`` (coords_2d is the projection of coords_3d); ``check_size`` and
``check_camera`` (the card's image size and intrinsics); ``check_labels`` (values of the label
set, no object in H, no hand in O); ``check_visibility`` (the thresholds the dataset was rendered
with); ``check_depth_encoding`` (8-bit depth against the segmentation and the EXR);
``check_hand_pose`` (the dataset's hand posed by the meta's pose, shape and translation gives
verts_3d and, by name, coords_3d); ``check_object_projection`` (the object model moved by
affine_transform lands on its pixels); ``check_depth_geometry`` (the EXR depth is the posed
meshes' depth); ``check_added_annotations`` (contact maps, keypoint visibility, boxes, views).
A sequence dataset's clips (docs/sequences.md): ``check_sequence``, one clip at a
time (every frame present, one object and one hand in the clip's world for every camera, static
cameras fixed, the object at rest during the approach, no jump, one clip dict).
Per dataset: the card, and the files it records by sha256 (hand model, resolved configuration).
Per shard: completion record, settings, counts and checksums. Every file is checked and every bad
one named; nothing aborts the run. The tolerances are documented in docs/dataset_format.md.
Returns a list of problems (empty = valid).
"""
from __future__ import annotations

import contextlib
import io
import itertools
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import cv2
import numpy as np

from obman_gen.checksums import seal_problem, sha256_bytes
from obman_gen.confined import Confined, UnsafePathError
from obman_gen.dataset.card import CARD, DatasetError, check_files, read_card, settings_differences
from obman_gen.dataset.decode import MAX_BYTES, DecodeError, check_pixels, declared_size, decode_color, decode_exr
from obman_gen.dataset.decode import decode_pickle
from obman_gen.dataset.depth8 import decode_depth8
from obman_gen.dataset.layout import (ALLOWED_LABELS, BOX_KEYS, CONTACT_KEYS, HAND_LABELS, HAND_MODEL_DIR,
                                      KEYPOINT_ORDER, LABEL_OBJECT, REQUIRED_META_KEYS, SEQUENCE_KEYS, SPLITS,
                                      VISIBILITY_KEYS,
                                      hand_model_file, hand_model_source, sample_paths, sdf_paths)
from obman_gen.dataset.sequence_index import clip_indices, clip_of, sequence_settings
from obman_gen.dataset.values import value_problems

SAMPLE_NAME = re.compile(r"^\d{8}\.pkl$")
#: ObMan's resolution: the pixel tolerances below are stated at it and scale with coarser images.
REFERENCE_WIDTH = 256


@dataclass
class VerifyReport:
    samples: dict[str, int] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


@dataclass
class Expected:
    """What the dataset card says every sample shares (None: not recorded, not checked)."""
    width: int | None = None
    height: int | None = None
    focal: float | None = None
    min_hand: int = 100
    min_ratio: float = 0.4
    min_obj: int = 100
    #: clips: the share of a camera's frames that may fail the visibility thresholds (the card's
    #: sequence.max_bad_frames); None: stills, every sample must pass them
    max_bad_frames: float | None = None


class FileProblem(Exception):
    """A file that cannot be read or decoded, with its path."""

    def __init__(self, path: Path, why: str):
        super().__init__(f"{path}: {why}")
        self.path = path


@contextlib.contextmanager
def _blame(path: Path) -> Iterator[None]:
    """Turn any failure reading ``path`` into a FileProblem that names it."""
    try:
        yield
    except FileProblem:
        raise
    except Exception as exc:
        raise FileProblem(path, f"unreadable ({type(exc).__name__}: {exc})") from exc


def check_jpeg(data: bytes) -> str | None:
    """Why ``data`` is not a complete, undamaged JPEG (None if it is). A strict decode catches
    truncation; the marker walk catches damage libjpeg only warns about (a stray marker in the
    entropy-coded data, a missing end-of-image marker, bytes after it)."""
    from PIL import Image

    if data[:2] != b"\xff\xd8":
        return "not a JPEG (no start-of-image marker)"
    if data[-2:] != b"\xff\xd9":
        return "truncated (no end-of-image marker)"
    try:
        with Image.open(io.BytesIO(data)) as im:
            im.load()
    except Exception as exc:
        return f"does not decode ({exc})"
    pos, n = 2, len(data)
    while pos < n:
        if data[pos] != 0xFF:
            return f"damaged (no marker at byte {pos})"
        marker = data[pos + 1] if pos + 1 < n else -1
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker == 0xD9:
            return None if pos + 2 == n else f"damaged ({n - pos - 2} bytes after the end-of-image marker)"
        if 0xD0 <= marker <= 0xD7 or marker == 0x01:
            pos += 2
            continue
        if pos + 4 > n:
            return "truncated (inside a marker segment)"
        pos += 2 + int.from_bytes(data[pos + 2:pos + 4], "big")
        if marker == 0xDA:  # entropy-coded data: 0xFF is followed by 0x00 (stuffing) or a restart marker
            while True:
                pos = data.find(b"\xff", pos)
                if pos < 0 or pos + 1 >= n:
                    return "truncated (inside the entropy-coded data)"
                nxt = data[pos + 1]
                if nxt == 0x00 or 0xD0 <= nxt <= 0xD7 or nxt == 0xFF:
                    pos += 2 if nxt != 0xFF else 1
                    continue
                if nxt not in (0xD9, 0xC4, 0xDA, 0xDB, 0xDC, 0xDD) and not 0xE0 <= nxt <= 0xEF and nxt != 0xFE:
                    return f"damaged (marker 0x{nxt:02X} inside the image data at byte {pos})"
                break
    return "truncated (no end-of-image marker)"


def _read(files: Confined, path: Path, kind: str) -> bytes:
    """A dataset file's bytes through ``files`` (inside the root, a regular file, within the size of
    its ``kind``), or FileProblem naming what is wrong."""
    try:
        return files.read(path, MAX_BYTES[kind])
    except FileNotFoundError:
        raise FileProblem(path, "missing") from None
    except UnsafePathError as exc:
        raise FileProblem(path, exc.problem) from None
    except OSError as exc:
        raise FileProblem(path, f"unreadable ({exc})") from None


def _read_image(path: Path, files: Confined | None = None) -> np.ndarray:
    """The image as ``cv2.imread(path, 1)`` returns it, or FileProblem naming what is wrong. The
    declared size is checked before any decoder runs; JPEGs are decoded strictly first."""
    data = _read(files or Confined(path.parent), path, "image")
    try:
        size = declared_size(data)
        if size is not None:
            check_pixels(*size)
    except DecodeError as exc:
        raise FileProblem(path, str(exc)) from None
    if path.suffix.lower() in (".jpg", ".jpeg"):
        why = check_jpeg(data)
        if why:
            raise FileProblem(path, why)
    try:
        return decode_color(data, path.suffix)
    except DecodeError as exc:
        raise FileProblem(path, str(exc)) from None


def read_meta_checked(path: Path, files: Confined | None = None) -> dict[str, Any]:
    """A meta through ``files`` and the restricted unpickler (no object arrays), or FileProblem."""
    data = _read(files or Confined(path.parent), path, "meta")
    try:
        meta = decode_pickle(data, str(path))
    except Exception as exc:  # noqa: BLE001 - a crafted meta is refused; nothing from it runs
        raise FileProblem(path, f"unreadable ({type(exc).__name__}: {exc})") from None
    if not isinstance(meta, dict):
        raise FileProblem(path, f"holds a {type(meta).__name__}, not a dict")
    return meta


def object_tolerance_px(width: int) -> int:
    """How far (px) a vertex of the object model may project from the object's pixels: one pixel
    at ObMan's 256 px, more on coarser images, where thin parts cover no pixel centre at all."""
    return max(1, math.ceil(REFERENCE_WIDTH / 2 / max(width, 1)))


def depth_segm_tolerance(width: int) -> float:
    """Share of pixels on which the depth and segmentation foregrounds may disagree: a band along
    the silhouettes, which is a larger share of a coarser image."""
    return 0.01 * max(1.0, REFERENCE_WIDTH / max(width, 1))


#: Contact maps are rechecked on every hand vertex in contact and every CONTACT_STRIDE-th other point.
CONTACT_STRIDE = 8
#: Recomputed contact distances may differ from the stored float32 ones by this much (m).
CONTACT_TOL_M = 1e-5
#: SDF files: rows rechecked per file, and how far (m) a stored distance may be from the exact one
#: (float32 coordinates in a frame of about 0.2 m move a distance by ~1e-8 m; a wrong mesh by mm).
SDF_CHECKS = 200
SDF_TOL = 1e-5
MESH_NAMES = {"sdf_hand": "hand", "sdf_obj": "object"}
#: verts_3d and coords_3d may differ from the hand model posed by the meta's pose by this much (m):
#: float32 storage moves them by about 1e-7 m; a swapped finger by centimetres.
HAND_TOL_M = 1e-4
#: The EXR depth may differ from the posed meshes' depth at a pixel's centre by this much (m): the
#: float32 depth and the rasteriser agree to about 0.2 mm on 256² frames (a silhouette's
#: pixel); a depth scaled by 1 + 1e-3 is off by 0.5-0.8 mm at the hand's 0.5-0.8 m.
DEPTH_GEOMETRY_TOL_M = 0.5e-3
#: ... except on this share of the compared pixels, and at least this many: a ray through an edge
#: shared by two triangles, or along a silhouette against the body, may see another surface than
#: the rasteriser (single pixels, about 1 in 5,000).
DEPTH_GEOMETRY_OUTLIERS = 0.005
DEPTH_GEOMETRY_OUTLIERS_MIN = 2
#: coords_2d may differ from the projection of coords_3d by this much (px): float32 rounding of
#: both moves it by about 1e-5 px.
REPROJECTION_TOL_PX = 1e-3


def _sample_hand(root: Path, side: str, hand=None, _cache: dict = {}):  # noqa: B006 - a file cache
    """The hand model of ``side`` the dataset was rendered with: its ``hand_model/`` file (cached by
    path, size and time), else ``hand`` if it is of that side; None when neither exists."""
    from obman_gen.hand.model import load_hand_file

    try:
        path = hand_model_file(root / HAND_MODEL_DIR, side)
    except FileNotFoundError:
        path = None
    if path is None or not path.is_file():
        return hand if hand is not None and getattr(hand, "side", None) == side else None
    st = path.stat()
    key = (str(path), side, st.st_size, st.st_mtime_ns)
    if key not in _cache:
        with _blame(path):
            _cache[key] = load_hand_file(path, side, hand_model_source(path))
    return _cache[key]


def _hand_faces(root: Path, side: str, hand=None) -> np.ndarray:
    """(F,3) faces of the dataset's hand of ``side``."""
    model = _sample_hand(root, side, hand)
    if model is None:
        raise FileProblem(root / HAND_MODEL_DIR, f"no {side} hand model file")
    return np.asarray(model.faces, np.int64)


def sample_tip_ids(hand, meta: dict[str, Any]) -> dict[str, int]:
    """The fingertip vertex ids a sample's keypoints were taken at: the convention its meta names
    (``tip_convention``: 'manopth', 'smplx', 'obman'), else the hand model's own. A meta without the
    key on a 778-vertex MANO hand is the original ObMan generator's, which used ObMan's ids."""
    from obman_gen.hand.schema import MANO_TIP_IDS_OBMAN, MANO_TIP_IDS_SMPLX, mano_tip_ids

    convention = meta.get("tip_convention")
    if convention is None and hand.source == "mano" and hand.n_verts == 778:
        convention = "obman"
    known = {"manopth": mano_tip_ids(hand.side), "smplx": MANO_TIP_IDS_SMPLX, "obman": MANO_TIP_IDS_OBMAN}
    return dict(known[convention]) if convention in known and hand.n_verts == 778 else dict(hand.tip_vertex_ids)


def keypoints_by_name(hand, verts: np.ndarray, joints: np.ndarray, tips: dict[str, int] | None = None) -> np.ndarray:
    """(21,3) the keypoints of the layout's :data:`KEYPOINT_ORDER` looked up by name in one posed
    hand: joints (16,3) in the model's ``joint_names`` order, tips the vertices ``tips`` (finger ->
    vertex id; default the model's own) of ``verts`` (V,3). Independent of the hand model's own
    keypoint table, which it checks."""
    tips = hand.tip_vertex_ids if tips is None else tips
    rows = []
    for name in KEYPOINT_ORDER:
        if name.endswith("_tip"):
            rows.append(verts[tips[name.removesuffix("_tip")]])
        else:
            rows.append(joints[list(hand.joint_names).index(name)])
    return np.stack(rows)


def check_hand_pose(where: str, meta: dict[str, Any], hand) -> list[str]:
    """``hand_pose``, ``shape`` and ``hand_trans`` reproduce ``verts_3d`` and ``coords_3d`` (the
    model's joints and tip vertices, by name), within :data:`HAND_TOL_M`."""
    shape = np.asarray(meta.get("shape", np.zeros(10)), np.float64).reshape(1, -1)
    out = hand.forward(pose=np.asarray(meta["hand_pose"], np.float64).reshape(1, -1), betas=shape,
                       trans=np.asarray(meta["hand_trans"], np.float64).reshape(1, 3))
    probs = []
    e = np.abs(out.verts[0] - np.asarray(meta["verts_3d"], np.float64)).max()
    if e > HAND_TOL_M:
        probs.append(f"{where}: hand_pose/shape/hand_trans reproduce verts_3d only to {e * 1e3:.2f} mm")
    want = keypoints_by_name(hand, out.verts[0], out.joints[0], sample_tip_ids(hand, meta))
    err = np.abs(want - np.asarray(meta["coords_3d"], np.float64)).max(axis=1)
    bad = np.flatnonzero(err > HAND_TOL_M)
    if len(bad):
        probs.append(f"{where}: coords_3d rows {[KEYPOINT_ORDER[i] for i in bad]} are not the hand's joints and "
                     f"tip vertices posed by hand_pose/shape/hand_trans (off by up to {err.max() * 1e3:.2f} mm)")
    return probs


class _Intrinsics:
    """The pinhole camera of a sample's ``cam_intr`` (what the rasteriser reads)."""

    def __init__(self, K: np.ndarray, width: int, height: int):
        self.width, self.height = width, height
        self.focal, self.cx, self.cy = float(K[0, 0]), float(K[0, 2]), float(K[1, 2])


def check_depth_geometry(where: str, exr: dict[str, np.ndarray], segm: np.ndarray, K: np.ndarray,
                         hand_verts: np.ndarray | None, hand_faces: np.ndarray, obj_verts: np.ndarray,
                         obj_faces: np.ndarray) -> list[str]:
    """The EXR depth of each view against the posed meshes: a pixel the segmentation gives to the hand
    (object) shows that mesh's nearest surface, so its depth is the mesh's own depth rasterised at the
    pixel centre (the ray Cycles' first sample takes), within :data:`DEPTH_GEOMETRY_TOL_M`, on all but
    a few pixels (:data:`DEPTH_GEOMETRY_OUTLIERS`).

    Args:
        exr: view ('HO', 'H', 'O') -> (H,W) planar camera-z depth (m).
        segm: (H,W,3) label images, channel order HO, H, O (as ``cv2.imread(p, 1)`` gives).
        K: (3,3) intrinsics; hand_verts (V,3) (None: the rendered hand is not this mesh, as SMPL+H's
            own hand), obj_verts (N,3): Blender camera frame (m).
    """
    from obman_gen.geometry.raster import rasterize

    hgt, wid = segm.shape[:2]
    meshes = [(obj_verts, obj_faces, [LABEL_OBJECT])] + ([] if hand_verts is None else
                                                         [(hand_verts, hand_faces, list(HAND_LABELS))])
    alone = rasterize([m[0] for m in meshes], [m[1] for m in meshes], [np.ones(len(m[1])) for m in meshes],
                      _Intrinsics(K, wid, hgt), [[i == k for i in range(len(meshes))] for k in range(len(meshes))])
    probs = []
    for c, view in enumerate(("HO", "H", "O")):
        got, want = [], []
        for (_, _, labels), (lab, dep) in zip(meshes, alone):
            on = (lab > 0) & np.isin(segm[..., c], labels)
            got.append(np.asarray(exr[view], np.float64)[on])
            want.append(dep[on].astype(np.float64))
        d = np.abs(np.concatenate(got) - np.concatenate(want))
        off = d > DEPTH_GEOMETRY_TOL_M
        if off.sum() > max(DEPTH_GEOMETRY_OUTLIERS_MIN, DEPTH_GEOMETRY_OUTLIERS * len(d)):
            probs.append(f"{where}: depth {view} differs from the posed hand and object meshes by more than "
                         f"{DEPTH_GEOMETRY_TOL_M * 1e3:g} mm on {off.sum()} of {len(d)} pixels (median "
                         f"{np.median(d) * 1e3:.2f} mm)")
    return probs


def check_added_annotations(root: Path, where: str, meta: dict[str, Any], ho: np.ndarray, o: np.ndarray,
                            depth_ho: np.ndarray | None, obj_v: np.ndarray, obj_f: np.ndarray, hand=None,
                            files: Confined | None = None, obj_dir: Path | None = None) -> list[str]:
    """obman-gen's added keys (docs/dataset_format.md, "Added annotations") against the files they
    derive from; keys a sample lacks (an older or original ObMan dataset) are not checked.
    ``obj_dir``: the sample's object folder (default: :func:`object_model_dir`)."""
    from obman_gen.dataset.annotations import image_annotations, posed
    from obman_gen.dataset.contacts import CONTACT_THRESHOLD_M
    from obman_gen.geometry.distance import signed_distance

    probs = []
    if all(k in meta for k in CONTACT_KEYS):
        hd = np.asarray(meta["hand_obj_dist"], np.float64)
        od = np.asarray(meta["obj_points_hand_dist"], np.float64)
        files = files or Confined(root)
        pts_path = (obj_dir or object_model_dir(root, meta, files)) / "surface_points.pkl"
        data = _read(files, pts_path, "object")
        with _blame(pts_path):
            pts = np.asarray(decode_pickle(data, str(pts_path)), np.float64).reshape(-1, 3)
        verts = np.asarray(meta["verts_3d"], np.float64)
        if hd.shape != (len(verts),) or od.shape != (len(pts),):
            return [f"{where}: contact maps of shapes {hd.shape}, {od.shape} for {len(verts)} hand vertices and "
                    f"{len(pts)} surface points"]
        if not np.array_equal(np.asarray(meta["hand_contact"], bool), hd < CONTACT_THRESHOLD_M):
            probs.append(f"{where}: hand_contact is not hand_obj_dist < {CONTACT_THRESHOLD_M} m")
        A = meta["affine_transform"]
        pick = np.flatnonzero((hd < CONTACT_THRESHOLD_M) | (np.arange(len(hd)) % CONTACT_STRIDE == 0))
        e = np.abs(signed_distance(verts[pick], posed(obj_v, A), obj_f) - hd[pick]).max()
        if e > CONTACT_TOL_M:
            probs.append(f"{where}: hand_obj_dist differs from the hand–object distance by up to {e * 1e3:.3f} mm")
        pick = np.arange(0, len(pts), CONTACT_STRIDE)
        e = np.abs(signed_distance(posed(pts[pick], A), verts, _hand_faces(root, meta["side"], hand)) - od[pick]).max()
        if e > CONTACT_TOL_M:
            probs.append(f"{where}: obj_points_hand_dist differs from the object–hand distance by up to "
                         f"{e * 1e3:.3f} mm")
    if depth_ho is not None and all(k in meta for k in VISIBILITY_KEYS + BOX_KEYS):
        want = image_annotations(meta, depth_ho, ho, o, _hand_faces(root, meta["side"], hand))
        for k in VISIBILITY_KEYS:
            if not np.array_equal(np.asarray(meta[k]), want[k]):
                bad = np.flatnonzero(np.asarray(meta[k]) != want[k]).tolist()
                probs.append(f"{where}: {k} of keypoints {bad} disagrees with the HO depth and labels")
        for k in BOX_KEYS:
            if not np.array_equal(np.asarray(meta[k], np.float32), want[k], equal_nan=True):
                probs.append(f"{where}: {k} {np.asarray(meta[k]).tolist()} is not the tight box of its labels "
                             f"{want[k].tolist()}")
    # A clip's frame has its own world (check_sequence checks it): only stills' world is the object's frame.
    if "world_to_cam" in meta and "num_frames" not in meta and "obj_to_world" not in meta:
        W = np.asarray(meta["world_to_cam"], np.float64)
        s = float(meta["obj_scale"])
        e = np.abs(W @ np.diag([s, s, s, 1.0]) - np.asarray(meta["affine_transform"], np.float64)).max()
        rigid = np.abs(W[:3, :3] @ W[:3, :3].T - np.eye(3)).max()
        if e > 1e-5 or rigid > 1e-6:
            probs.append(f"{where}: world_to_cam is not the object pose of affine_transform (off by {e:.2e}, "
                         f"orthogonality {rigid:.2e})")
    return probs


def check_sdf_samples(root: Path, split: str, index: int, where: str, meta: dict[str, Any], model_hand,
                      obj_v: np.ndarray, obj_f: np.ndarray, files: Confined | None = None) -> list[str]:
    """A sample's render-time SDF files (docs/dataset_format.md, "SDF samples"), when it has them:
    the arrays and their dtypes, pos > 0 ≥ neg, the normalisation of its own meshes, and a spot check
    of the stored distances (to both meshes) against the exact signed distance."""
    from obman_gen.dataset.npz import NpzError, read_npz
    from obman_gen.export.posed import E, hand_mesh
    from obman_gen.geometry.distance import signed_distance
    from obman_gen.geometry.sdf_sampling import SDF_KEYS, normalise, sdf_normalisation

    reader = files or Confined(root)
    paths = sdf_paths(root, split, index)
    try:
        have = [k for k, v in paths.items() if reader.is_file(v)]
    except UnsafePathError as exc:
        return [f"{where}: {exc}"]
    if not have:
        return []
    if len(have) < 3:
        return [f"{where}: SDF files {sorted(have)} without {sorted(set(paths) - set(have))}"]
    files = {}
    for k, v in paths.items():
        try:
            files[k] = read_npz(_read(reader, v, "object"))
        except FileProblem as exc:
            return [f"{where}: {exc}"]
        except NpzError as exc:
            return [f"{where}: {v}: {exc}"]
    probs = []
    hand_v = np.asarray(meta["verts_3d"], np.float64) @ E
    obj_cv = (obj_v @ np.asarray(meta["affine_transform"], np.float64)[:3, :3].T
              + np.asarray(meta["affine_transform"], np.float64)[:3, 3]) @ E
    offset, scale = sdf_normalisation(hand_v, obj_cv)
    norm = files["sdf_norm"]
    if not (np.allclose(norm.get("offset", np.nan), offset, atol=1e-6)
            and np.allclose(norm.get("scale", np.nan), scale, rtol=1e-6)):
        probs.append(f"{where}: {paths['sdf_norm']}: offset/scale are not the normalisation of the posed meshes")
    hand_f = hand_mesh(model_hand).faces
    meshes = {"sdf_hand": (normalise(hand_v, offset, scale), hand_f), "sdf_obj": (normalise(obj_cv, offset, scale), obj_f)}
    for key, other in (("sdf_hand", "sdf_obj"), ("sdf_obj", "sdf_hand")):
        f = files[key]
        wrong = [k for k in SDF_KEYS if k not in f or f[k].dtype != (np.float32 if "lab" not in k else np.int32)]
        if wrong:
            probs.append(f"{where}: {paths[key]}: keys {wrong} missing or of another dtype")
            continue
        if not ((f["pos"][:, 3] > 0).all() and (f["neg"][:, 3] <= 0).all()):
            probs.append(f"{where}: {paths[key]}: pos holds sdf <= 0 or neg sdf > 0")
        rows = np.concatenate([f["pos"], f["neg"]])[::max(1, (len(f["pos"]) + len(f["neg"])) // SDF_CHECKS)]
        other_sd = np.concatenate([f["pos_other"], f["neg_other"]])[::max(1, (len(f["pos"]) + len(f["neg"])) // SDF_CHECKS)]
        for name, mesh, stored in ((key, meshes[key], rows[:, 3]), (other, meshes[other], other_sd[:, 0])):
            e = np.abs(signed_distance(rows[:, :3].astype(np.float64), *mesh) - stored).max()
            if e > SDF_TOL * scale:
                probs.append(f"{where}: {paths[key]}: distances to the {MESH_NAMES[name]} mesh off by up to "
                             f"{e / scale * 1e3:.3f} mm")
    return probs


def check_reprojection(where: str, meta: dict[str, Any], K: np.ndarray) -> list[str]:
    """``coords_2d`` is the projection of ``coords_3d`` with ``K`` (CV frame = diag(1,-1,-1) · Blender's)."""
    X = np.asarray(meta["coords_3d"], dtype=np.float64) * np.array([1.0, -1.0, -1.0])
    uv = X @ K.T
    err = np.abs(uv[:, :2] / uv[:, 2:] - np.asarray(meta["coords_2d"], dtype=np.float64)).max()
    if err > REPROJECTION_TOL_PX:
        return [f"{where}: coords_2d differs from the projection of coords_3d by {err:.4f} px"]
    return []


def check_size(where: str, wid: int, hgt: int, expected: Expected) -> list[str]:
    """The sample's images are of the dataset card's size (nothing is checked when it records none)."""
    if expected.width is not None and (wid, hgt) != (expected.width, expected.height):
        return [f"{where}: {wid}x{hgt} images in a {expected.width}x{expected.height} dataset ({CARD})"]
    return []


def check_camera(where: str, K: np.ndarray, wid: int, hgt: int, expected: Expected) -> list[str]:
    """``cam_intr`` is the dataset card's camera (nothing is checked when it records none)."""
    if expected.focal is not None and not np.allclose(K[[0, 1, 0, 1], [0, 1, 2, 2]],
                                                      [expected.focal, expected.focal, wid / 2, hgt / 2], atol=1e-3):
        return [f"{where}: cam_intr (focal {K[0, 0]:g}, centre {K[0, 2]:g},{K[1, 2]:g}) is not the dataset's "
                f"camera (focal {expected.focal:g}, centre {wid / 2:g},{hgt / 2:g}; {CARD})"]
    return []


def check_labels(where: str, segm: np.ndarray) -> list[str]:
    """Label values of the layout's set; no object in the hand view, no hand in the object view."""
    probs = []
    bad = set(np.unique(segm).tolist()) - ALLOWED_LABELS
    if bad:
        probs.append(f"{where}: segmentation has labels outside the ObMan set: {sorted(bad)}")
    if (segm[..., 1] == LABEL_OBJECT).any():
        probs.append(f"{where}: object label in the hand-only view")
    if np.isin(segm[..., 2], HAND_LABELS).any():
        probs.append(f"{where}: hand label in the object-only view")
    return probs


def check_visibility(where: str, segm: np.ndarray, expected: Expected) -> list[str]:
    """The visibility filter's thresholds the dataset was rendered with (hand pixels in HO, object
    pixels in O, the share of O's object pixels visible in HO)."""
    ho, o = segm[..., 0], segm[..., 2]
    n_hand = int(np.isin(ho, HAND_LABELS).sum())
    n_o = int((o == LABEL_OBJECT).sum())
    ratio = (ho == LABEL_OBJECT).sum() / max(n_o, 1)
    probs = []
    if n_hand < expected.min_hand:
        probs.append(f"{where}: {n_hand} hand pixels < {expected.min_hand}")
    if n_o < expected.min_obj:
        probs.append(f"{where}: {n_o} object pixels (object view) < {expected.min_obj}")
    if ratio < expected.min_ratio - 1e-9:
        probs.append(f"{where}: object visibility {ratio:.2f} < {expected.min_ratio}")
    return probs


def read_depth_exr(path: Path, shape: tuple[int, int], files: Confined | None = None) -> dict[str, np.ndarray]:
    """The EXR's planar depth per view ('HO', 'H', 'O'), each of ``shape`` (its header's data window is
    checked before the pixels are read); FileProblem otherwise."""
    data = _read(files or Confined(path.parent), path, "exr")
    try:
        return decode_exr(data, ("HO", "H", "O"), shape)
    except DecodeError as exc:
        raise FileProblem(path, str(exc)) from None


def check_depth_encoding(where: str, meta: dict[str, Any], depth: np.ndarray, segm: np.ndarray,
                         exr: dict[str, np.ndarray] | None) -> list[str]:
    """The 8-bit depth per view: its maximum 255 (the consumers' decoding needs it), its foreground the
    segmentation's (within :func:`depth_segm_tolerance`), and, with the EXR, the consumers' decoding
    within half a quantisation step of the float depth."""
    probs = []
    band = depth_segm_tolerance(depth.shape[1])
    for c, (view, prefix) in enumerate(zip(("HO", "H", "O"), ("", "hand_", "obj_"))):
        d8 = depth[..., c]
        fg = d8 > 0
        if fg.any() and d8.max() != 255:
            probs.append(f"{where}: depth channel {c} maximum is {d8.max()}, consumers require 255")
        seg_fg = segm[..., c] > 0
        if (seg_fg != fg).mean() > band:
            probs.append(f"{where}: depth {view} foreground disagrees with the segmentation on "
                         f"{100 * (seg_fg != fg).mean():.1f}% of pixels")
        if exr is None:
            continue
        dec = decode_depth8(d8, meta[f"{prefix}depth_min"], meta[f"{prefix}depth_max"])
        ref = exr[view]
        if ((ref > 0) != fg).any():
            probs.append(f"{where}: depth {view}: 8-bit foreground differs from the EXR's")
        span = abs(meta[f"{prefix}depth_min"] - meta[f"{prefix}depth_max"])
        if fg.any() and np.abs(dec[fg] - ref[fg]).max() > span / 254 * 0.51 + 1e-6:
            probs.append(f"{where}: depth {view}: 8-bit decode differs from the EXR by "
                         f"{np.abs(dec[fg] - ref[fg]).max() * 1e3:.2f} mm")
    return probs


def check_object_projection(where: str, obj_cam: np.ndarray, labels_o: np.ndarray, K: np.ndarray) -> list[str]:
    """The object model moved by ``affine_transform`` (``obj_cam``, (N,3) Blender camera frame) projects
    onto the object's pixels of the O view, within :func:`object_tolerance_px`."""
    hgt, wid = labels_o.shape
    pix = (obj_cam * np.array([1.0, -1.0, -1.0])) @ K.T
    # Pixel i spans [i, i+1) in the projection's (edge) convention: the vertex lies in floor(uv).
    pix = np.floor(pix[:, :2] / pix[:, 2:]).astype(int)
    inside = (pix[:, 0] >= 0) & (pix[:, 0] < wid) & (pix[:, 1] >= 0) & (pix[:, 1] < hgt)
    r = object_tolerance_px(wid)
    mask = cv2.dilate((labels_o == LABEL_OBJECT).astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8)) > 0
    on = mask[pix[inside, 1], pix[inside, 0]].mean() if inside.any() else 0.0
    if on < 0.95:
        return [f"{where}: only {100 * on:.0f}% of the object model, moved by affine_transform, projects onto "
                f"the object's pixels (within {r} px)"]
    return []


def _present(files: Confined, where: str, key: str, path: Path) -> str | None:
    """Why a sample's file ``key`` cannot be read (None when it is a regular file inside the dataset)."""
    try:
        return None if files.is_file(path) else f"{where}: missing {key} ({path})"
    except UnsafePathError as exc:
        return f"{where}: {key} {exc}"


def object_model_dir(root: Path, meta: Mapping[str, Any], files: Confined | None = None) -> Path:
    """The sample's object folder, ``objects/<class_id>/<sample_id>/models`` as the loader finds it
    (UnsafePathError when an id leaves the folder). A relative ``obj_path`` must name a file there."""
    files = files or Confined(root)
    d = files.join(root / "objects", str(meta["class_id"]), str(meta["sample_id"]), "models", source="meta")
    obj_path = str(meta.get("obj_path", ""))
    if obj_path and not obj_path.startswith("/"):  # the original generator's are absolute, of its machine
        named = files.join(root, obj_path, source="meta['obj_path']")
        if named.parent != d:
            raise UnsafePathError(named, f"meta['obj_path'] names another folder than class_id/sample_id ({d})")
    return d


def verify_sample(root: Path, split: str, index: int, hand=None, expected: Expected | None = None,
                  visibility: list[str] | None = None, files: Confined | None = None) -> list[str]:
    """Every check of one sample (see the module docstring); the problems found, each naming the
    sample. Files that cannot be read stop the checks that need them, not the others.
    ``visibility``: a list that receives the visibility threshold failures instead (a clip's frame,
    judged per camera by :func:`verify_dataset`). ``files``: how the dataset is read (default:
    confined to ``root``, links refused; see :mod:`obman_gen.confined`)."""
    expected = expected or Expected()
    files = files or Confined(root)
    p = sample_paths(root, split, index)
    where = f"{split}/{index:08d}"
    probs = [why for k, v in p.items() for why in [_present(files, where, k, v)] if why]
    if probs:
        return probs
    try:
        meta = read_meta_checked(p["meta"], files)
    except FileProblem as exc:
        return [f"{where}: meta {exc}"]
    missing = [k for k in REQUIRED_META_KEYS if k not in meta]
    if missing:
        return [f"{where}: meta lacks {missing}"]
    values = [f"{where}: {p['meta']}: {why}" for why in value_problems(meta)]
    K = np.asarray(meta.get("cam_intr", [[480, 0, 128], [0, 480, 128], [0, 0, 1]]), dtype=np.float64)
    if not values:
        probs += check_reprojection(where, meta, K)
    imgs: dict[str, np.ndarray] = {}
    for key in ("segm", "depth", "rgb", "rgb_hand", "rgb_obj"):
        try:
            imgs[key] = _read_image(p[key], files)
        except FileProblem as exc:
            probs.append(f"{where}: {exc}")
    if values:  # the geometric checks below need sane numbers
        return probs + values
    if len(imgs) < 5:
        return probs
    sizes = {k: v.shape[:2] for k, v in imgs.items()}
    if len(set(sizes.values())) > 1:
        return probs + [f"{where}: images differ in size ({', '.join(f'{k} {w}x{h}' for k, (h, w) in sizes.items())})"]
    hgt, wid = sizes["segm"]
    size = check_size(where, wid, hgt, expected)
    if size:  # a sample of another size is not checked further
        return probs + size
    probs += check_camera(where, K, wid, hgt, expected)
    segm, depth = imgs["segm"], imgs["depth"]
    probs += check_labels(where, segm)
    (probs if visibility is None else visibility).extend(check_visibility(where, segm, expected))
    try:
        exr = read_depth_exr(p["depth_exr"], (hgt, wid), files)
    except FileProblem as exc:
        probs.append(f"{where}: {exc}")
        exr = None
    probs += check_depth_encoding(where, meta, depth, segm, exr)
    model_hand = _sample_hand(root, str(meta["side"]), hand)
    if model_hand is None:
        try:
            missing = f"{hand_model_file(root / HAND_MODEL_DIR, str(meta['side']))} (named there) is not on this machine"
        except FileNotFoundError:
            missing = "has no file of that side"
        probs.append(f"{where}: {root / HAND_MODEL_DIR} {missing}: no {meta['side']} hand model to check hand_pose "
                     f"against; point paths.mano_dir at the MANO release (or pass the hand to verify)")
    else:
        probs += check_hand_pose(where, meta, model_hand)
    try:
        obj_dir = object_model_dir(root, meta, files)
    except UnsafePathError as exc:
        return probs + [f"{where}: {p['meta']}: {exc}"]
    obj_pkl = obj_dir / "model_normalized.pkl"
    why = _present(files, where, "object model", obj_pkl)
    if why:
        return probs + [f"{where}: object model {obj_pkl} missing" if "missing" in why else why]
    data = _read(files, obj_pkl, "object")
    with _blame(obj_pkl):
        model = decode_pickle(data, str(obj_pkl))
        v = np.asarray(model["vertices"], dtype=np.float64).reshape(-1, 3)
        obj_f = np.asarray(model["faces"], np.int64).reshape(-1, 3)
        if not np.isfinite(v).all() or (obj_f.size and (obj_f.min() < 0 or obj_f.max() >= len(v))):
            raise ValueError(f"{len(v)} vertices, non-finite ones or face indices out of range")
    A = np.asarray(meta["affine_transform"], np.float64)
    obj_cam = v @ A[:3, :3].T + A[:3, 3]
    probs += check_object_projection(where, obj_cam, segm[..., 2], K)
    if exr is not None and model_hand is not None:
        # SMPL+H renders its own hand (the MANO annotations follow a fit to it): only the object is compared.
        hand_v = None if meta.get("body_model") == "smplh" else np.asarray(meta["verts_3d"], np.float64)
        probs += check_depth_geometry(where, exr, segm, K, hand_v, np.asarray(model_hand.faces, np.int64), obj_cam,
                                      obj_f)
    if model_hand is not None:  # the added annotations are checked against the hand's mesh
        probs += check_added_annotations(root, where, meta, segm[..., 0], segm[..., 2],
                                         None if exr is None else exr["HO"], v, obj_f, model_hand, files, obj_dir)
        probs += check_sdf_samples(root, split, index, where, meta, model_hand, v, obj_f, files)
    return probs


def _expected(root: Path, card: dict[str, Any] | None) -> Expected:
    """The card's camera and the visibility thresholds the dataset was rendered with (the card's
    settings, else its resolved config, else ObMan's)."""
    exp = Expected()
    r: dict[str, Any] = {}
    if card is not None:
        cam = card.get("camera") or {}
        with contextlib.suppress(TypeError, ValueError, KeyError):
            exp.width, exp.height, exp.focal = int(cam["width"]), int(cam["height"]), float(cam["focal_px"])
        r = ((card.get("settings") or {}).get("render")) or {}
    if not r:
        from obman_gen import toml

        with contextlib.suppress(OSError, ValueError, toml.TOMLDecodeError):
            r = toml.loads((root / "config.resolved.toml").read_text()).get("render", {})
    with contextlib.suppress(TypeError, ValueError):
        exp.min_hand, exp.min_ratio = int(r.get("min_hand_pixels", 100)), float(r.get("min_obj_visibility", 0.4))
        exp.min_obj = int(r.get("min_obj_pixels", 100))
    seq = ((card or {}).get("settings") or {}).get("sequence") if isinstance(card, dict) else None
    with contextlib.suppress(TypeError, ValueError, AttributeError):
        exp.max_bad_frames = float(seq.get("max_bad_frames", 0.25)) if seq else None
    return exp


def _sample_indices(meta_dir: Path, split: str, problems: list[str]) -> list[int]:
    """Sample indices from the names in ``meta/``; any other file there is named as a problem
    (readers list meta/ to find samples). In-flight temporaries of a writer are skipped."""
    idx = []
    for p in sorted(meta_dir.iterdir()):
        if p.name.startswith(".") and p.name.endswith(".tmp"):
            continue
        if SAMPLE_NAME.match(p.name) and p.is_file():
            idx.append(int(p.name[:8]))
        else:
            problems.append(f"{split}/meta/{p.name}: not a sample (readers take every .pkl here for one); remove it")
    return idx


def _check_record(root: Path, rec_path: Path, card: dict[str, Any] | None, files: Confined | None = None) -> list[str]:
    name = rec_path.name
    files = files or Confined(root)
    try:
        rec = json.loads(_read(files, rec_path, "json"))
        sealed = seal_problem(rec)
        if sealed:
            raise ValueError(sealed)
        split, n, sums = rec["split"], int(rec["n_samples"]), rec["meta_sha256"]
        if split not in SPLITS or not isinstance(sums, dict):
            raise ValueError(f"split {split!r}, meta_sha256 a {type(sums).__name__}")
        if f"shard_{int(rec['shard']):04d}.json" != name:
            raise ValueError(f"it is the record of shard {rec['shard']}")
        items = [(int(i), str(sha)) for i, sha in sums.items()]
    except Exception as exc:
        return [f"shards/{name}: unreadable completion record ({type(exc).__name__}: {exc}); "
                f"delete it and run the shard again to rewrite it"]
    probs = []
    if card is not None and rec.get("settings") is not None and card.get("settings") is not None:
        diff = settings_differences(card["settings"], rec["settings"])
        if diff:
            probs.append(f"shards/{name}: rendered with other settings than the dataset ({'; '.join(diff)})")
    file_sums = rec.get("file_sha256") if isinstance(rec.get("file_sha256"), dict) else {}
    for i, sha in items:
        paths = sample_paths(root, split, i)
        wanted = {"meta": sha, **(file_sums.get(str(i)) or {})}
        for key, want in wanted.items():
            fp = paths.get(key)
            try:
                ok = fp is not None and sha256_bytes(_read(files, fp, "object")) == want
            except FileProblem:
                ok = False
            if not ok:
                rel = fp.relative_to(root) if fp is not None else key
                probs.append(f"shards/{name}: {rel} of sample {split}/{i:08d} missing or changed since the shard "
                             f"completed")
    if len(items) != n:
        probs.append(f"shards/{name}: records {len(items)} checksums for {n} samples")
    return probs


def _check_hand_model_files(folder: Path, files: Confined | None = None) -> list[str]:
    """Every hand model file a consumer would load (inside the dataset, restricted unpickler, MANO schema)."""
    from obman_gen.hand.mano_pkl import read_mano_pkl

    probs = []
    for pkl in sorted(folder.glob("*.pkl")) if folder.is_dir() else []:
        try:
            (files or Confined(folder)).check(pkl)
            read_mano_pkl(pkl)
        except Exception as exc:  # noqa: BLE001 - every failure is a problem that names the file
            probs.append(str(exc))
    return probs


# ---------------------------------------------------------------------- sequence datasets (clips)
#: Keys every frame of a clip carries beside a still sample's (docs/sequences.md).
FRAME_KEYS = SEQUENCE_KEYS + ("clip",)
#: Keys of a frame's ``clip`` dict.
CLIP_KEYS = ("grasp_index", "object_id", "lift", "lift_height_m", "lift_displacement_mm", "max_penetration_mm",
             "approach_distance_m", "camera_path")
#: A clip's phases, in the order they follow one another.
PHASES = ("approach", "close", "lift", "hold")
CAMERA_PATHS = ("static", "orbit")
#: What check_sequence keeps of a frame's meta (a clip's frames are held together while it is checked).
SEQUENCE_META_KEYS = FRAME_KEYS + ("verts_3d", "affine_transform", "obj_scale")
#: How far two poses that the contract says are equal may differ, entry by entry of the 4x4 matrices
#: (m for translations, and about rad for rotations): a static camera over a clip's frames, the object
#: at rest during the approach, one frame's obj_to_world across cameras, affine_transform against
#: world_to_cam · obj_to_world · diag(s,s,s,1) (as the still rule's 1e-5), and how far a rotation may
#: be from orthonormal. float32 storage of a pose in a frame of about a metre moves it by ~1e-7; a
#: camera moved by a millimetre is 100x above.
SEQ_POSE_TOL = 1e-5
#: How far (m) the hand in the clip's world (inv(world_to_cam) applied to verts_3d) may differ between
#: the cameras of one frame: float32 vertices and extrinsics give ~2e-7 m.
SEQ_HAND_WORLD_TOL_M = 1e-5
#: The fastest a hand vertex or a point of the object may move between consecutive frames (m/s; the
#: per-frame bound is this / fps). A hand reaching for an object moves at about 1-2 m/s, but the
#: generator's clips are short: its smoothstep motion at the default shares closes fully opened
#: fingers in 0.3 of the clip, and at 30 fps their tips reach about 3 m/s in 16-frame clips and 4 m/s
#: in 6-frame ones. Above 5 m/s (a step of 17 cm at 30 fps) a frame is taken for a jump.
MAX_SPEED_M_S = 5.0
#: An orbiting camera (clip camera_path 'orbit') may turn by at most this much (degrees) and its
#: centre move at most ORBIT_MAX_STEP_M (m) from one frame to the next: per frame, not per second,
#: since an orbit is a sweep of viewpoints (the renderer's sweeps sequence.orbit_degrees evenly over
#: the clip, 20 degrees by default). A camera that jumps to another viewpoint exceeds it.
ORBIT_MAX_DEG_PER_FRAME = 10.0
ORBIT_MAX_STEP_M = 0.2


def _same(a: Any, b: Any) -> bool:
    """Equal values (NaN equal to NaN; arrays and lists element-wise; dict keys and values)."""
    if isinstance(a, dict) or isinstance(b, dict):
        return isinstance(a, dict) and isinstance(b, dict) and a.keys() == b.keys() and \
            all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (str, bytes)) or isinstance(b, (str, bytes)):
        return type(a) is type(b) and a == b
    try:
        x, y = np.asarray(a), np.asarray(b)
        if x.dtype.kind in "biuf" and y.dtype.kind in "biuf":
            floats = "f" in (x.dtype.kind, y.dtype.kind)
            return x.shape == y.shape and bool(np.array_equal(x, y, equal_nan=floats))
    except (TypeError, ValueError):
        pass
    return bool(a == b) if not isinstance(a, (list, tuple)) else \
        isinstance(b, (list, tuple)) and len(a) == len(b) and all(_same(u, v) for u, v in zip(a, b))


def _pose(value: Any) -> np.ndarray:
    """A (4,4) finite matrix, or ValueError saying what it is instead."""
    m = np.asarray(value, np.float64)
    if m.shape != (4, 4) or not np.isfinite(m).all():
        raise ValueError(f"of shape {m.shape}" if m.shape != (4, 4) else "not finite")
    return m


def rigidity_error(m: np.ndarray) -> float:
    """How far (4,4) ``m`` is from a rigid transform: the largest of |R·Rᵀ − I|, |det R − 1| and the
    bottom row's difference from (0, 0, 0, 1)."""
    R = m[:3, :3]
    return float(max(np.abs(R @ R.T - np.eye(3)).max(), abs(np.linalg.det(R) - 1.0),
                     np.abs(m[3] - [0.0, 0.0, 0.0, 1.0]).max()))


def _rotation_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """The angle (degrees) of the rotation taking Ra to Rb."""
    return math.degrees(math.acos(float(np.clip((np.trace(Ra.T @ Rb) - 1.0) / 2.0, -1.0, 1.0))))


def _whole(value: Any, want: int) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool) and int(value) == want


def check_sequence(metas: Mapping[int, Mapping[str, Any] | None], clip: int, frames: int, cameras: int,
                   fps: float, split: str = "train") -> list[str]:
    """The temporal consistency of one clip of a sequence dataset (docs/sequences.md).

    Args:
        metas: sample index -> that frame's meta (the keys of :data:`SEQUENCE_META_KEYS` suffice), for
            the indices of ``clip`` that exist; None for a meta that exists but could not be read (the
            per-sample checks name it). Per frame: ``world_to_cam`` (4,4) clip world -> this camera,
            ``obj_to_world`` (4,4) metric object -> clip world, ``affine_transform`` (4,4) normalised
            object -> camera, ``verts_3d`` (V,3); 3-D values metres, the Blender camera frame (the
            world: metres, z up).
        clip, frames, cameras: the clip c and the dataset's T frames and K cameras per clip (the index
            mapping of :mod:`obman_gen.dataset.sequence_index`).
        fps: frames per second; the speed bounds are per second.

    Checks: every frame present; sequence_id / camera_index / frame_index those of the index, num_frames,
    num_cameras and fps the dataset's; obj_to_world and world_to_cam rigid and affine_transform =
    world_to_cam · obj_to_world · diag(s,s,s,1) (:data:`SEQ_POSE_TOL`); per frame, one obj_to_world, one
    phase and one hand in the world for every camera (:data:`SEQ_HAND_WORLD_TOL_M`); the ``clip`` dict the
    same in every frame; per camera: a static camera's world_to_cam the same in every frame (an orbiting
    one within :data:`ORBIT_MAX_DEG_PER_FRAME` and :data:`ORBIT_MAX_STEP_M` a frame), the phases in order,
    the object at rest during the approach, and no hand vertex nor object point faster than
    :data:`MAX_SPEED_M_S`.
    Returns one line per problem, naming the sample.
    """
    T, K = int(frames), int(cameras)
    probs: list[str] = []

    def where(i: int) -> str:
        _, k, t = clip_of(i, T, K)
        return f"{split}/{i:08d} (clip {clip}, camera {k}, frame {t})"

    good: dict[tuple[int, int], dict[str, Any]] = {}  # (camera, frame) -> what the clip-wide checks read
    clip_ref: tuple[int, Any] | None = None
    for i in clip_indices(clip, T, K):
        _, k, t = clip_of(i, T, K)
        if i not in metas:
            probs.append(f"{split}/{i:08d}: frame {t} of camera {k} of clip {clip} missing "
                         f"(no {split}/meta/{i:08d}.pkl; a clip is {T} frames x {K} cameras)")
            continue
        m = metas[i]
        if m is None:
            continue
        w = where(i)
        lack = [key for key in FRAME_KEYS if key not in m]
        if lack:
            probs.append(f"{w}: meta lacks the sequence keys {lack}")
            continue
        wrong = [f"{key} {m[key]!r} (the index gives {want})" for key, want in
                 (("sequence_id", clip), ("camera_index", k), ("frame_index", t), ("num_frames", T),
                  ("num_cameras", K)) if not _whole(m[key], want)]
        try:
            fps_ok = math.isclose(float(m["fps"]), float(fps), rel_tol=1e-6)
        except (TypeError, ValueError):
            fps_ok = False
        if not fps_ok:
            wrong.append(f"fps {m['fps']!r} (the dataset's is {fps:g})")
        if wrong:
            probs.append(f"{w}: {', '.join(wrong)}")
        if clip_ref is None:
            clip_ref = (i, m["clip"])
        elif not _same(m["clip"], clip_ref[1]):
            a, b = m["clip"], clip_ref[1]
            diff = sorted(str(x) for x in set(a) | set(b) if not _same(a.get(x), b.get(x))) \
                if isinstance(a, dict) and isinstance(b, dict) else ["(not a dict)"]
            probs.append(f"{w}: clip dict differs from {split}/{clip_ref[0]:08d}'s (keys {diff}; every frame of a "
                         f"clip carries the same)")
        if m["phase"] not in PHASES:
            probs.append(f"{w}: phase {m['phase']!r} is none of {list(PHASES)}")
        try:
            W, O, A = (_pose(m[key]) for key in ("world_to_cam", "obj_to_world", "affine_transform"))
        except ValueError as exc:
            probs.append(f"{w}: world_to_cam, obj_to_world or affine_transform is not a 4x4 matrix ({exc})")
            continue
        frame: dict[str, Any] = {"i": i, "W": W, "O": O, "phase": m["phase"]}
        for name, mat in (("world_to_cam", W), ("obj_to_world", O)):
            e = rigidity_error(mat)
            if e > SEQ_POSE_TOL:
                probs.append(f"{w}: {name} is not a rigid transform (off by {e:.2e})")
        try:
            s = float(m["obj_scale"])
            e = float(np.abs(W @ O @ np.diag([s, s, s, 1.0]) - A).max())
        except (KeyError, TypeError, ValueError):
            s, e = float("nan"), float("nan")
        if not e <= SEQ_POSE_TOL:
            probs.append(f"{w}: affine_transform is not world_to_cam @ obj_to_world @ diag(s,s,s,1) "
                         f"(off by {e:.2e}, s = obj_scale {m.get('obj_scale')!r})")
        frame["r"] = s / 2 if math.isfinite(s) else 0.0  # model_normalized has a unit diagonal: |p| <= s/2
        v = np.asarray(m.get("verts_3d", np.zeros((0, 3))), np.float64)
        if v.ndim == 2 and v.shape[1] == 3 and np.isfinite(v).all():
            Wi = np.linalg.inv(W)
            frame["hand"] = v @ Wi[:3, :3].T + Wi[:3, 3]
        good[(k, t)] = frame

    if clip_ref is not None and isinstance(clip_ref[1], dict):
        lack = [key for key in CLIP_KEYS if key not in clip_ref[1]]
        if lack:
            probs.append(f"{where(clip_ref[0])}: clip dict lacks {lack}")
    elif clip_ref is not None:
        probs.append(f"{where(clip_ref[0])}: clip is a {type(clip_ref[1]).__name__}, not a dict")
    path = clip_ref[1].get("camera_path", "static") if clip_ref is not None and isinstance(clip_ref[1], dict) \
        else "static"
    if path not in CAMERA_PATHS:
        probs.append(f"{where(clip_ref[0])}: clip camera_path {path!r} is none of {list(CAMERA_PATHS)}; "
                     f"checked as static")
        path = "static"

    # One frame, every camera: one object pose, one phase, one hand in the world.
    for t in range(T):
        here = [(k, good[(k, t)]) for k in range(K) if (k, t) in good]
        if len(here) < 2:
            continue
        k0, f0 = here[0]
        for k, f in here[1:]:
            w = where(f["i"])
            e = float(np.abs(f["O"] - f0["O"]).max())
            if e > SEQ_POSE_TOL:
                probs.append(f"{w}: obj_to_world differs from camera {k0}'s at this frame by {e:.2e}")
            if f["phase"] != f0["phase"]:
                probs.append(f"{w}: phase {f['phase']!r}, camera {k0}'s at this frame is {f0['phase']!r}")
            if "hand" in f and "hand" in f0 and f["hand"].shape == f0["hand"].shape:
                e = float(np.abs(f["hand"] - f0["hand"]).max())
                if e > SEQ_HAND_WORLD_TOL_M:
                    probs.append(f"{w}: the hand in the world (inv(world_to_cam) @ verts_3d) differs from camera "
                                 f"{k0}'s at this frame by {e * 1e3:.3f} mm")

    # One camera, every frame.
    for k in range(K):
        seq = [good[(k, t)] | {"t": t} for t in range(T) if (k, t) in good]
        if not seq:
            continue
        first = seq[0]
        rest = next((f for f in seq if f["phase"] == "approach"), None)
        for a, b in zip([None] + seq[:-1], seq):
            w = where(b["i"])
            if path == "static" and b is not first:
                e = float(np.abs(b["W"] - first["W"]).max())
                if e > SEQ_POSE_TOL:
                    probs.append(f"{w}: world_to_cam differs from frame {first['t']}'s by {e:.2e} (the camera "
                                 f"moved; clip camera_path is 'static')")
            if rest is not None and b["phase"] == "approach" and b is not rest:
                e = float(np.abs(b["O"] - rest["O"]).max())
                if e > SEQ_POSE_TOL:
                    probs.append(f"{w}: the object moves during the approach (obj_to_world differs from frame "
                                 f"{rest['t']}'s by {e:.2e}; it is at rest until the hand holds it)")
            if a is None:
                continue
            if b["phase"] in PHASES and a["phase"] in PHASES and PHASES.index(b["phase"]) < PHASES.index(a["phase"]):
                probs.append(f"{w}: phase {b['phase']!r} after {a['phase']!r} at frame {a['t']} (phases run "
                             f"{' -> '.join(PHASES)})")
            dt = (b["t"] - a["t"]) / float(fps)
            if path == "orbit":
                deg = _rotation_deg(a["W"][:3, :3], b["W"][:3, :3])
                # The camera's centre in the world: -Rᵀ t.
                moved = float(np.linalg.norm(b["W"][:3, :3].T @ b["W"][:3, 3] - a["W"][:3, :3].T @ a["W"][:3, 3]))
                steps = b["t"] - a["t"]  # frames between the two present
                if deg > ORBIT_MAX_DEG_PER_FRAME * steps or moved > ORBIT_MAX_STEP_M * steps:
                    probs.append(f"{w}: the orbiting camera turns {deg:.2f} deg and moves {moved * 1e3:.1f} mm from "
                                 f"frame {a['t']} (at most {ORBIT_MAX_DEG_PER_FRAME:g} deg and "
                                 f"{ORBIT_MAX_STEP_M * 1e3:g} mm a frame)")
            if "hand" in a and "hand" in b and a["hand"].shape == b["hand"].shape:
                d = float(np.linalg.norm(b["hand"] - a["hand"], axis=1).max())
                if d / dt > MAX_SPEED_M_S:
                    probs.append(f"{w}: the hand jumps {d * 1e3:.1f} mm from frame {a['t']} ({d / dt:.2f} m/s at "
                                 f"{fps:g} fps; at most {MAX_SPEED_M_S:g} m/s)")
            # A point p of the object (|p| <= r) moves by |dR p + dt| <= |dt| + |dR|_2 r.
            dO = b["O"] - a["O"]
            d = float(np.linalg.norm(dO[:3, 3]) + np.linalg.norm(dO[:3, :3], 2) * max(a["r"], b["r"]))
            if d / dt > MAX_SPEED_M_S:
                probs.append(f"{w}: the object jumps up to {d * 1e3:.1f} mm from frame {a['t']} ({d / dt:.2f} m/s "
                             f"at {fps:g} fps; at most {MAX_SPEED_M_S:g} m/s)")
    return probs


def _sequence_meta(path: Path, files: Confined | None = None) -> dict[str, Any] | None:
    """What check_sequence reads of one frame's meta; None when it cannot be read (verify_sample says why)."""
    try:
        meta = read_meta_checked(path, files)
    except Exception:  # noqa: BLE001 - named by verify_sample
        return None
    return {k: meta[k] for k in SEQUENCE_META_KEYS if k in meta}


def _verify_one(root: Path, split: str, i: int, hand, exp: Expected, visibility: list[str] | None = None,
                files: Confined | None = None) -> list[str]:
    """verify_sample, with any failure turned into a problem naming the sample."""
    try:
        return verify_sample(root, split, i, hand, expected=exp, visibility=visibility, files=files)
    except FileProblem as exc:
        return [f"{split}/{i:08d}: {exc}"]
    except Exception as exc:  # a damaged value in one sample must not hide the others
        return [f"{split}/{i:08d}: could not be checked ({type(exc).__name__}: {exc})"]


def check_clip_visibility(failing: Mapping[int, list[str]], clip: int, frames: int, max_bad: float | None,
                          split: str = "train") -> list[str]:
    """A clip's visibility, per camera (the renderer's per-clip filter, docs/sequences.md): each
    camera may fail the still thresholds in at most floor(max_bad · T) frames. ``failing``: camera ->
    one failure message per failing frame; ``max_bad`` None: the card does not say, 0 allowed."""
    allowed = math.floor((max_bad or 0.0) * frames)
    return [f"{split}: clip {clip}, camera {k}: {len(msgs)} of {frames} frames fail the visibility thresholds "
            f"(at most {allowed}; sequence.max_bad_frames), e.g. {msgs[0]}"
            for k, msgs in sorted(failing.items()) if len(msgs) > allowed]


def verify_dataset(root: str | Path, hand=None, check_every: int = 1, follow_links: bool = False) -> VerifyReport:
    """Every check of every ``check_every``-th sample (see the module docstring), of the dataset-level
    files and of the shard records. A sequence dataset (its card's ``settings.sequence``, else its
    metas' ``num_frames``) is checked clip by clip: every ``check_every``-th clip, all its frames
    (each frame's own checks and :func:`check_sequence`); the other clips are not read.
    Every file is read inside ``root``; a symbolic link is a problem unless ``follow_links``."""
    root = Path(root)
    files = Confined(root, follow_links)
    rep = VerifyReport()
    if not root.is_dir():
        rep.problems.append(f"{root}: not a dataset folder")
        return rep
    card = None
    try:
        card = read_card(root, files)
        rep.problems += check_files(root, card, files)
    except DatasetError as exc:
        rep.problems.append(str(exc))
    hand_dir = root / HAND_MODEL_DIR
    if not hand_dir.is_dir() or not any(p.is_file() for p in hand_dir.iterdir()):
        rep.problems.append(f"{hand_dir}: missing or empty")
    rep.problems += _check_hand_model_files(hand_dir, files)
    exp = _expected(root, card)
    for split in SPLITS:
        meta_dir = root / split / "meta"
        if not meta_dir.is_dir():
            continue
        idx = _sample_indices(meta_dir, split, rep.problems)
        rep.samples[split] = len(idx)
        if idx and idx != list(range(len(idx))):
            rep.problems.append(f"{split}: sample indices are not dense 0..{len(idx) - 1}")
        seq = sequence_settings(card, _sequence_meta(meta_dir / f"{idx[0]:08d}.pkl", files) if idx else None)
        if seq is None:
            for k, i in enumerate(idx):
                if k % check_every == 0:
                    rep.problems += _verify_one(root, split, i, hand, exp, files=files)
            continue
        # A clip's T*K samples are contiguous: one clip's frames are held at a time (a slim copy of
        # each meta), so the run streams however large the split. Clips are checked whole or not at all.
        T, K, fps = seq
        for c, group in itertools.groupby(idx, key=lambda i: i // (T * K)):
            if c % check_every:
                continue
            metas = {}
            failing: dict[int, list[str]] = {}  # camera -> its frames' visibility failures
            for i in group:
                vis: list[str] = []
                rep.problems += _verify_one(root, split, i, hand, exp, vis, files)
                if vis:
                    failing.setdefault(clip_of(i, T, K)[1], []).append(vis[0])
                metas[i] = _sequence_meta(meta_dir / f"{i:08d}.pkl", files)
            rep.problems += check_clip_visibility(failing, c, T, exp.max_bad_frames, split)
            try:
                rep.problems += check_sequence(metas, c, T, K, fps, split)
            except Exception as exc:  # noqa: BLE001 - a damaged value must not hide the other clips
                rep.problems.append(f"{split}: clip {c} could not be checked ({type(exc).__name__}: {exc})")
    shards = root / "shards"
    for rec_path in sorted(shards.glob("shard_*[0-9].json")) if shards.is_dir() else []:
        rep.problems += _check_record(root, rec_path, card, files)
    return rep
