"""SMPL+H body through the ``smplx`` package (used when ``paths.smplh_dir`` is set).

The user supplies the SMPL+H model files (never shipped): download the "Extended
SMPL+H model" from https://mano.is.tue.mpg.de (or AMASS's ``smplh`` npz release) and
point ``paths.smplh_dir`` at the folder that holds ``smplh/SMPLH_{NEUTRAL,MALE,FEMALE}.{pkl,npz}``
(or at the ``smplh`` folder itself, or at one model file). With ``paths.smplh_dir`` empty
the embedded procedural body (:mod:`obman_gen.body.model`) is used instead.

Pieces:

- :func:`load_smplh` -> :class:`SMPLHBody` wraps ``smplx.create(..., model_type='smplh',
  use_pca=False, flat_hand_mean=True)``. smplx unpickles a model file with no restriction
  (and chumpy is broken on numpy >= 1.24), so it never sees the user's file: the pkl (chumpy
  objects, as MANO's) is read with :mod:`obman_gen.hand.mano_pkl`'s restricted, chumpy-free
  unpickler, an npz with ``allow_pickle=False``, and a clean plain-array npz written into a
  cache folder is handed to smplx. Missing ``hands_components*``
  / ``hands_mean*`` keys (the plain SMPL+H pkl lacks them) are filled with identity / zeros
  in the cache, which is exact for ``use_pca=False, flat_hand_mean=True``.
- :meth:`SMPLHBody.pose` poses the body with a MANO-convention right-hand pose;
  :func:`transfer_mano_pose` maps MANO's 15 finger joints onto SMPL+H's right-hand joints
  *by joint name* (:data:`SMPLH_JOINT_NAMES`).
- :meth:`SMPLHBody.right_wrist_frame` / :func:`fit_to_hand`: the SMPL+H right wrist's world
  frame, and the closed-form root (global_orient, transl) that puts it on the grasping
  hand's wrist frame ``(R_w, t_w)`` (hand world verts = ``R_w (x - J0) + t_w``, as in
  :mod:`obman_gen.body.attach`). MANO's rest hand and SMPL+H's rest right hand share axes
  (the hand is MANO in both), so the mount is the identity unless ``hand_mount`` says
  otherwise.
- :func:`procrustes` / :func:`carry_object`: upstream ObMan fitted the GraspIt MANO hand
  joints to the posed SMPL+H right-hand joints (``joints[37:52]``) with a rigid SVD fit and
  applied that transform to the object, so the object follows the body's hand; we do the
  same by name (MANO joints 1..15 -> ``right_index1 .. right_thumb3``).
- :func:`face_part_labels`: per-face segmentation ids (:data:`.skeleton.BODY_PART_LABELS`)
  from each face's dominant skinning joint.
- :func:`fit_smplh_to_wrist`: the renderer's fit: :func:`fit_to_hand` over embedded-body pose draws
  that pass the embedded body's forearm-collision test (:func:`.attach.arm_clear`, scaled by
  :func:`body_scale`), or a MoCap frame as it is. :func:`available_genders` lists the files present.

:mod:`.smplh_export` writes an SMPL+H-format file of the embedded body and hand (tests, previews).
The scene side (materials, the object carry, camera rejection) is :mod:`render.smplh_scene`.
"""
from __future__ import annotations

import hashlib
import logging
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import scipy.sparse
from scipy.spatial.transform import Rotation

from ..errors import UserError
from ..geometry.kinematics import forward_kinematics, to_homogeneous
from ..hand.mano_pkl import chumpy_to_numpy, load_model_pickle
from ..hand.schema import JOINT_NAMES as MANO_JOINT_NAMES
from .skeleton import BODY_PART_LABELS

logger = logging.getLogger(__name__)

SMPLH_URL = "https://mano.is.tue.mpg.de"
_FINGER_JOINTS = tuple(f"{f}{k}" for f in ("index", "middle", "pinky", "ring", "thumb") for k in (1, 2, 3))
#: SMPL+H's 52 LBS joints: SMPL's 22 body joints, then 15 left-hand and 15 right-hand joints
#: (finger order index, middle, pinky, ring, thumb: MANO's).
SMPLH_JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
) + tuple(f"left_{n}" for n in _FINGER_JOINTS) + tuple(f"right_{n}" for n in _FINGER_JOINTS)
SJ = {n: i for i, n in enumerate(SMPLH_JOINT_NAMES)}
N_SMPLH_JOINTS = 52
N_BODY_JOINTS = 21  # body_pose joints (1..21)
RIGHT_WRIST = SJ["right_wrist"]
#: Index of SMPL+H's first right-hand joint (upstream ObMan's ``joints[37:52]``).
RIGHT_HAND_START = SJ["right_index1"]
#: Vertex count of the real SMPL+H mesh (smplx's extra vertex joints index into it).
SMPLH_N_VERTS = 6890


class SMPLHFileError(UserError, ValueError):
    """SMPL+H model files are missing or unreadable."""


#: How to fix an unreadable model file; appended to every :class:`SMPLHFileError` about a file's content.
FIX_HINT = (f"re-download the \"Extended SMPL+H model\" from {SMPLH_URL} (or AMASS's smplh npz models) and point "
            f"paths.smplh_dir at it, or leave paths.smplh_dir empty to use the embedded body")


def _missing_message(path: Path, gender: str) -> str:
    return (
        f"{path}: SMPL+H model ({gender}) not found. Download the \"Extended SMPL+H model\" from "
        f"{SMPLH_URL} (or AMASS's smplh npz models) and point paths.smplh_dir at the folder holding "
        f"smplh/SMPLH_{gender.upper()}.pkl (or .npz); leave paths.smplh_dir empty to use the embedded body."
    )


def find_smplh_file(model_dir: str | os.PathLike, gender: str = "neutral") -> Path:
    """The SMPL+H model file for ``gender``: ``model_dir`` itself if a file, else
    ``<dir>/smplh/SMPLH_<GENDER>.{pkl,npz}`` or ``<dir>/SMPLH_<GENDER>.{pkl,npz}`` (the name's
    case is ignored, e.g. the release's ``SMPLH_male.pkl``), or AMASS's ``<dir>/[smplh/]<gender>/model.npz``."""
    gender = gender.lower()
    if gender not in ("neutral", "male", "female"):
        raise ValueError(f"gender must be neutral, male or female, got {gender!r}")
    p = Path(model_dir)
    if p.is_file():
        return p
    if not p.is_dir():
        raise SMPLHFileError(_missing_message(p, gender))
    for d in (p / "smplh", p):
        if not d.is_dir():
            continue
        by_lower = {c.name.lower(): c for c in sorted(d.iterdir()) if c.is_file()}
        for ext in ("pkl", "npz"):
            hit = by_lower.get(f"smplh_{gender}.{ext}")
            if hit is not None:
                return hit
        amass = d / gender / "model.npz"
        if amass.is_file():
            return amass
    raise SMPLHFileError(_missing_message(p / "smplh" / f"SMPLH_{gender.upper()}.pkl", gender))


def read_smplh_pkl(path: str | os.PathLike) -> dict[str, Any]:
    """Load an SMPL+H pickle (chumpy objects allowed, chumpy not needed) into numpy arrays."""
    path = Path(path)
    try:
        raw = load_model_pickle(path)
    except Exception as exc:
        raise SMPLHFileError(f"{path}: not a readable SMPL+H pickle ({type(exc).__name__}: {exc}); {FIX_HINT}") from exc
    if not isinstance(raw, dict):
        raise SMPLHFileError(f"{path}: expected a dict of model arrays, got {type(raw).__name__}; {FIX_HINT}")
    return {str(k): chumpy_to_numpy(v, f"{path}[{k!r}]") for k, v in raw.items()}


_REQUIRED = ("v_template", "f", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table")


def clean_smplh_npz(data: dict[str, Any], out_path: str | os.PathLike, source: str = "<memory>") -> Path:
    """Write a model dict as a plain-numpy npz smplx reads (dense regressor, hand PCA filled in)."""
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise SMPLHFileError(f"{source}: missing SMPL+H key(s) {missing}; is this an SMPL+H model file? {FIX_HINT}")
    out: dict[str, np.ndarray] = {}
    for k, v in data.items():
        if scipy.sparse.issparse(v):
            v = v.toarray()
        if isinstance(v, np.ndarray) and v.dtype != object:
            out[k] = v
        elif isinstance(v, (int, float, str, np.number)):
            out[k] = np.asarray(v)
    n_joints = np.shape(out["weights"])[1]
    if n_joints != N_SMPLH_JOINTS:
        raise SMPLHFileError(f"{source}: 'weights' has {n_joints} joints, SMPL+H has {N_SMPLH_JOINTS}; {FIX_HINT}")
    for side in ("l", "r"):
        out.setdefault(f"hands_components{side}", np.eye(45))
        out.setdefault(f"hands_mean{side}", np.zeros(45))
    out["kintree_table"] = np.asarray(out["kintree_table"]).astype(np.int64)
    out["f"] = np.asarray(out["f"]).astype(np.int64)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(out_path.name + f".tmp{os.getpid()}.npz")
    np.savez(tmp, **out)
    os.replace(tmp, out_path)
    return out_path


def _default_cache_dir() -> Path:
    return Path(os.environ.get("OBMAN_GEN_CACHE", Path(tempfile.gettempdir()) / "obman_gen_cache")) / "smplh"


def read_smplh_npz(path: str | os.PathLike) -> dict[str, Any]:
    """The plain arrays of an SMPL+H npz, read with ``allow_pickle=False`` (an object array
    would be unpickled with no restriction; SMPL+H needs none, so such members are skipped)."""
    out: dict[str, Any] = {}
    try:
        with np.load(path, allow_pickle=False) as z:
            for k in z.files:
                try:
                    out[k] = z[k]
                except ValueError as exc:
                    if "allow_pickle" not in str(exc):
                        raise
                    logger.info("%s: skipping %r (an object array; it would need unpickling)", path, k)
    except Exception as exc:
        raise SMPLHFileError(f"{path}: not a readable SMPL+H npz ({type(exc).__name__}: {exc}); {FIX_HINT}") from exc
    return out


def _is_plain_npz(path: Path) -> bool:
    """True when every member loads without pickle (smplx opens the npz with ``allow_pickle=True``)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            for k in z.files:
                z[k]  # loading every member is the check
        return True
    except Exception:
        return False


def _cached_npz(model_file: Path, gender: str, cache_dir: str | os.PathLike | None) -> Path:
    """A clean npz copy of ``model_file`` (pkl or npz) for smplx, keyed by the file's content.

    smplx never sees a user's file: it would unpickle a pkl (or an npz's object arrays) with no
    restriction. The copy holds only plain arrays; one found in the cache is re-checked (the
    default cache is in the shared temp dir) and rewritten unless it is plain.
    """
    digest = hashlib.sha256(model_file.read_bytes()).hexdigest()[:16]
    # smplx infers the model type from the name's prefix before '_'.
    out = Path(cache_dir or _default_cache_dir()) / f"SMPLH_{gender.upper()}_{digest}.npz"
    if not (out.is_file() and _is_plain_npz(out)):
        is_pkl = model_file.suffix.lower() == ".pkl"
        data = read_smplh_pkl(model_file) if is_pkl else read_smplh_npz(model_file)
        clean_smplh_npz(data, out, source=str(model_file))
    return out


def _smplx_create(path: Path, gender: str, ext: str, num_pca_comps: int):
    import contextlib
    import io

    import smplx

    with contextlib.redirect_stdout(io.StringIO()):  # smplx prints a shape-space warning for every SMPL+H file
        return smplx.create(str(path), model_type="smplh", gender=gender, use_pca=False, flat_hand_mean=True,
                            num_pca_comps=num_pca_comps, ext=ext, batch_size=1)


def _fix_vertex_joint_selector(model) -> None:
    """smplx's extra (keypoint-vertex) joints index the 6890-vertex mesh; for a smaller mesh
    (a test model) clamp them into range. Only the 52 LBS joints are used here."""
    n = int(model.v_template.shape[0])
    sel = model.vertex_joint_selector
    if int(sel.extra_joints_idxs.max()) >= n:
        sel.extra_joints_idxs = sel.extra_joints_idxs % n


def load_smplh(model_dir: str | os.PathLike, gender: str = "neutral", num_pca_comps: int | None = 45,
               cache_dir: str | os.PathLike | None = None) -> "SMPLHBody":
    """Load SMPL+H with ``smplx`` (full 45-D axis-angle hand poses, flat hand mean).

    Args:
        model_dir: folder holding ``smplh/SMPLH_<GENDER>.{pkl,npz}`` (see :func:`find_smplh_file`),
            or the model file.
        num_pca_comps: kept for smplx's hand-PCA buffers (``None`` = 45); poses are never PCA here.
        cache_dir: where the model file's clean npz copy goes (default ``$OBMAN_GEN_CACHE/smplh``
            or the temp dir).

    Raises:
        SMPLHFileError: naming the path (and where to get SMPL+H) when missing or unreadable.
    """
    path = find_smplh_file(model_dir, gender)
    ncomp = 45 if num_pca_comps is None else int(num_pca_comps)
    source = _cached_npz(path, gender, cache_dir)
    try:
        model = _smplx_create(source, gender, "npz", ncomp)
    except Exception as exc:
        raise SMPLHFileError(f"{path}: smplx could not load this SMPL+H model "
                             f"({type(exc).__name__}: {exc}); {FIX_HINT}") from exc
    _fix_vertex_joint_selector(model)
    return SMPLHBody(model=model, path=path, loaded_from=Path(source), gender=gender)


# ----------------------------------------------------------------------------- pose transfer

def transfer_mano_pose(mano_pose: np.ndarray, mano_joint_names: Sequence[str] = MANO_JOINT_NAMES,
                       side: str = "right", frame_rotation: np.ndarray | None = None) -> np.ndarray:
    """SMPL+H hand pose (B,45) (or (45,)) from MANO-convention poses (B,48) / (B,45) / (B,15,3).

    Each MANO finger joint goes to the SMPL+H hand joint of the *same name*
    (``<side>_<name>``), never by position. A (48,) pose's first 3 (global) entries are dropped.
    ``frame_rotation``: (3,3) rotation from the MANO model's rest frame to SMPL+H's body frame,
    if they differ (axis-angles are conjugated: ``r -> Q r``); identity for the real MANO.
    """
    p = np.asarray(mano_pose, dtype=np.float64)
    single = p.ndim == 1 or (p.ndim == 2 and p.shape == (15, 3))
    p = p.reshape(1 if single else p.shape[0], -1)
    names = list(mano_joint_names)
    if p.shape[1] == 3 * len(names):
        per_joint = p.reshape(len(p), len(names), 3)
    elif p.shape[1] == 3 * (len(names) - 1) and names[0] == "wrist":
        per_joint = np.concatenate([np.zeros((len(p), 1, 3)), p.reshape(len(p), -1, 3)], axis=1)
    else:
        raise ValueError(f"MANO pose of width {p.shape[1]} does not match {len(names)} joint names")
    out = np.zeros((len(p), 15, 3))
    hand_start = SJ[f"{side}_index1"]
    for j, name in enumerate(names):
        if name == "wrist":
            continue
        k = SJ.get(f"{side}_{name}")
        if k is None or not hand_start <= k < hand_start + 15:
            raise ValueError(f"MANO joint {name!r} has no SMPL+H {side}-hand counterpart")
        r = per_joint[:, j]
        out[:, k - hand_start] = r if frame_rotation is None else r @ np.asarray(frame_rotation).T
    out = out.reshape(len(p), 45)
    return out[0] if single else out


def body_pose_from_embedded(pose: np.ndarray, names: Sequence[str] | None = None) -> np.ndarray:
    """(21,3) SMPL+H body pose from an embedded-body pose (J,3) by joint name (missing: zero)."""
    from .skeleton import JOINT_NAMES as BODY_NAMES

    names = list(BODY_NAMES if names is None else names)
    pose = np.asarray(pose, dtype=np.float64).reshape(len(names), 3)
    out = np.zeros((N_BODY_JOINTS, 3))
    for i, n in enumerate(names):
        k = SJ.get(n)
        if k is not None and 1 <= k <= N_BODY_JOINTS:
            out[k - 1] = pose[i]
    return out


@dataclass
class SMPLHOutput:
    verts: np.ndarray       # (B,V,3)
    joints: np.ndarray      # (B,52,3) the LBS joints in SMPLH_JOINT_NAMES order
    transforms: np.ndarray  # (B,52,4,4) world frame of each joint (rotation, posed joint position)
    extra_joints: np.ndarray  # (B,K,3) smplx's extra vertex keypoints (meaningless for small test meshes)


@dataclass
class SMPLHBody:
    """A loaded SMPL+H model (``model``: the ``smplx.SMPLH`` module)."""

    model: Any
    path: Path
    loaded_from: Path
    gender: str
    _rest: np.ndarray | None = field(default=None, repr=False, compare=False)  # mean-shape rest joints

    @property
    def faces(self) -> np.ndarray:
        return np.asarray(self.model.faces, dtype=np.int64)

    @property
    def n_verts(self) -> int:
        return int(self.model.v_template.shape[0])

    @property
    def parents(self) -> np.ndarray:
        return self.model.parents.detach().cpu().numpy().astype(np.int64)

    @property
    def lbs_weights(self) -> np.ndarray:
        return self.model.lbs_weights.detach().cpu().numpy().astype(np.float64)

    @property
    def num_betas(self) -> int:
        return int(self.model.num_betas)

    def rest_joints(self, betas: np.ndarray | None = None) -> np.ndarray:
        """(52,3) rest joints for shape ``betas`` (None: mean shape)."""
        if betas is not None and not np.any(betas):
            betas = None
        if betas is None and self._rest is not None:
            return self._rest.copy()  # per-draw FK in the fitting loop: skip the (52,V) regression
        v = self.model.v_template.detach().double().cpu().numpy()
        if betas is not None:
            b = np.zeros(self.num_betas)
            bb = np.asarray(betas, float).ravel()[: self.num_betas]
            b[: len(bb)] = bb
            v = v + np.einsum("vcs,s->vc", self.model.shapedirs.detach().double().cpu().numpy(), b)
        J = self.model.J_regressor.detach().double().cpu().numpy() @ v
        if betas is None:
            self._rest = J.copy()
        return J

    def joint_transforms(self, body_pose, global_orient=None, transl=None, betas=None,
                         right_hand_pose=None, left_hand_pose=None) -> np.ndarray:
        """(52,4,4) world joint frames for ONE pose (numpy FK, as smplx's lbs computes them)."""
        J = self.rest_joints(betas)
        pose = np.zeros((N_SMPLH_JOINTS, 3))
        if global_orient is not None:
            pose[0] = np.asarray(global_orient, float).ravel()
        pose[1:22] = np.asarray(body_pose, float).reshape(N_BODY_JOINTS, 3)
        if left_hand_pose is not None:
            pose[22:37] = np.asarray(left_hand_pose, float).reshape(15, 3)
        if right_hand_pose is not None:
            pose[37:52] = np.asarray(right_hand_pose, float).reshape(15, 3)
        rot, pos = forward_kinematics(Rotation.from_rotvec(pose).as_matrix(), J, self.parents)
        G = to_homogeneous(rot, pos)
        if transl is not None:
            G[:, :3, 3] += np.asarray(transl, float).ravel()
        return G

    def right_wrist_frame(self, body_pose, global_orient=None, transl=None, betas=None,
                          hand_mount: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """World frame (R (3,3), t (3,)) of SMPL+H's right wrist joint: the mounted MANO hand's
        wrist-relative coordinates map to world as ``R @ x + t``."""
        G = self.joint_transforms(body_pose, global_orient, transl, betas)[RIGHT_WRIST]
        if hand_mount is not None:
            G = G @ np.asarray(hand_mount, float)
        return G[:3, :3].copy(), G[:3, 3].copy()

    def pose(self, body_pose, right_hand_pose=None, global_orient=None, transl=None, betas=None,
             left_hand_pose=None, mano_right_hand: bool = True) -> SMPLHOutput:
        """Pose the model (batched; numpy in/out).

        Args:
            body_pose: (B,63) or (B,21,3) axis-angle (or unbatched (63,) / (21,3)).
            right_hand_pose: (B,45) right-hand pose; MANO-convention axis-angle in MANO's
                joint order (mapped by name, :func:`transfer_mano_pose`) when ``mano_right_hand``,
                else already in SMPL+H's right-hand order. None: flat hand.
            global_orient, transl: (B,3); betas: (B,<=num_betas).
        """
        import torch

        bp = np.asarray(body_pose, dtype=np.float64)
        B = 1 if bp.size == 3 * N_BODY_JOINTS else bp.shape[0]
        bp = bp.reshape(B, 3 * N_BODY_JOINTS)

        def arr(x, w):
            if x is None:
                return np.zeros((B, w))
            a = np.asarray(x, dtype=np.float64).reshape(-1, w)
            return np.repeat(a, B, axis=0) if len(a) == 1 and B > 1 else a

        rh = arr(right_hand_pose, 45)
        if mano_right_hand and right_hand_pose is not None:
            rh = transfer_mano_pose(rh)
        betas_a = np.zeros((B, self.num_betas))
        if betas is not None:
            b = arr(betas, np.asarray(betas).shape[-1])[:, : self.num_betas]
            betas_a[:, : b.shape[1]] = b
        dt = self.model.shapedirs.dtype
        t = lambda a: torch.as_tensor(a, dtype=dt)  # noqa: E731
        with torch.no_grad():
            out = self.model(betas=t(betas_a), global_orient=t(arr(global_orient, 3)), body_pose=t(bp),
                             left_hand_pose=t(arr(left_hand_pose, 45)), right_hand_pose=t(rh),
                             transl=t(arr(transl, 3)), return_verts=True)
        verts = out.vertices.double().numpy()
        joints = out.joints.double().numpy()
        go, tr = arr(global_orient, 3), arr(transl, 3)
        lh = arr(left_hand_pose, 45)
        G = np.stack([self.joint_transforms(bp[i], go[i], tr[i], betas_a[i], rh[i], lh[i]) for i in range(B)])
        return SMPLHOutput(verts=verts, joints=joints[:, :N_SMPLH_JOINTS], transforms=G,
                           extra_joints=joints[:, N_SMPLH_JOINTS:])

    def face_part_labels(self) -> np.ndarray:
        return face_part_labels(self.lbs_weights, self.faces)


# ----------------------------------------------------------------------------- fitting

def fit_to_hand(body: SMPLHBody, wrist_R: np.ndarray, wrist_t: np.ndarray, body_pose: np.ndarray | None = None,
                rng: np.random.Generator | None = None, mocap=None, split: str = "train",
                betas: np.ndarray | None = None, hand_mount: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Root (global_orient, transl) so SMPL+H's right wrist frame is exactly (wrist_R, wrist_t).

    The body pose is ``body_pose`` (21,3) if given, else a MoCap frame (``mocap.sample(rng,
    split)``, :class:`.mocap.MocapPoses`), else the embedded body's procedural
    :func:`.poses.sample_body_pose` mapped by joint name. ``wrist_R, wrist_t``: the grasping
    hand's world wrist frame (``R(global_rot)``, MANO wrist joint ``J0 + trans``).

    Closed form: SMPL+H rotates the root about the rest pelvis joint ``P``; with zero root the
    wrist frame is ``(R0, t0)``, so ``R_g = R_w R0^T`` and ``transl = t_w - P - R_g (t0 - P)``.

    Returns dict(body_pose (21,3), global_orient (3,), transl (3,)).
    """
    if body_pose is None:
        if rng is None:
            raise ValueError("fit_to_hand needs body_pose or an rng to draw one")
        if mocap is not None:
            body_pose = mocap.sample(rng, split)
        else:
            from .poses import sample_body_pose

            body_pose = body_pose_from_embedded(sample_body_pose(rng, split))
    body_pose = np.asarray(body_pose, dtype=np.float64).reshape(N_BODY_JOINTS, 3)
    R0, t0 = body.right_wrist_frame(body_pose, None, None, betas, hand_mount)
    P = body.rest_joints(betas)[0]
    Rg = np.asarray(wrist_R, float) @ R0.T
    transl = np.asarray(wrist_t, float).ravel() - P - Rg @ (t0 - P)
    return {"body_pose": body_pose, "global_orient": Rotation.from_matrix(Rg).as_rotvec(), "transl": transl}


def body_scale(body: SMPLHBody) -> float:
    """Size of the SMPL+H skeleton relative to the embedded body's design skeleton (median bone-length
    ratio over SMPL's 21 body bones), so the embedded pose checks (:func:`.attach.arm_clear`) apply."""
    from .skeleton import rest_joints as design_joints

    J, D = body.rest_joints()[:22], design_joints(1.0)[:22]
    par = body.parents[1:22]
    ratio = np.linalg.norm(J[1:] - J[par], axis=1) / np.maximum(np.linalg.norm(D[1:] - D[par], axis=1), 1e-9)
    return float(np.median(ratio))


def fit_smplh_to_wrist(body: SMPLHBody, wrist_R: np.ndarray, wrist_t: np.ndarray, rng: np.random.Generator,
                       base_pose: np.ndarray | None = None, up_hint: np.ndarray | None = None,
                       n_candidates: int = 4, max_draws: int = 200,
                       scale: float | None = None) -> dict[str, np.ndarray]:
    """:func:`fit_to_hand` with the embedded body's pose sampling (:func:`.attach.fit_body_to_wrist`'s rule).

    ``base_pose`` (21,3) (a MoCap frame) is used as it is. Otherwise embedded-body poses are drawn
    (:func:`.poses.sample_body_pose`, mapped by joint name), and draws whose forearms pass through the
    trunk, head, thighs or other arm (:func:`.attach.arm_clear` on SMPL+H's own joints, whose first 22
    are SMPL's as the embedded skeleton's) are skipped; among ``n_candidates`` valid draws the one whose
    pelvis up axis is closest to ``up_hint`` wins (None: the first valid one). After ``max_draws``
    the best invalid draw is returned.

    Returns dict(body_pose (21,3), global_orient (3,), transl (3,)).
    """
    from types import SimpleNamespace

    from .attach import arm_clear
    from .poses import sample_body_pose

    wrist_R = np.asarray(wrist_R, dtype=np.float64)
    wrist_t = np.asarray(wrist_t, dtype=np.float64).ravel()
    up = None if up_hint is None else np.asarray(up_hint, float) / np.linalg.norm(up_hint)
    checker = SimpleNamespace(scale=body_scale(body) if scale is None else float(scale))
    P = body.rest_joints()[0]
    best, best_score, fallback, n_valid = None, -np.inf, None, 0
    for _ in range(1 if base_pose is not None else max_draws):
        bp = (np.asarray(base_pose, float) if base_pose is not None
              else body_pose_from_embedded(sample_body_pose(rng))).reshape(N_BODY_JOINTS, 3)
        G0 = body.joint_transforms(bp)
        Rg = wrist_R @ G0[RIGHT_WRIST, :3, :3].T
        cand = {"body_pose": bp, "global_orient": Rotation.from_matrix(Rg).as_rotvec(),
                "transl": wrist_t - P - Rg @ (G0[RIGHT_WRIST, :3, 3] - P)}
        score = 0.0 if up is None else float(up @ Rg[:, 1])  # the pelvis's up (+y) axis in the world
        if fallback is None or score > fallback[0]:
            fallback = (score, cand)
        if base_pose is None and not arm_clear(checker, G0):
            continue
        n_valid += 1
        if score > best_score:
            best, best_score = cand, score
        if up is None or n_valid >= n_candidates:
            break
    return best if best is not None else fallback[1]


def available_genders(model_dir: str | os.PathLike) -> list[str]:
    """The genders whose SMPL+H file :func:`find_smplh_file` finds under ``model_dir`` (a file: its
    gender from the name, 'male' / 'female', else 'neutral')."""
    p = Path(model_dir)
    if p.is_file():
        name = p.name.lower()
        return ["female" if "female" in name else "male" if "male" in name else "neutral"]
    out = []
    for g in ("female", "male", "neutral"):
        try:
            find_smplh_file(p, g)
        except SMPLHFileError:
            continue
        out.append(g)
    return out


def procrustes(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid least-squares fit (Kabsch, no scale, no reflection): R (3,3), t (3,) minimising
    ``sum |R src_i + t - dst_i|^2`` for (N,3) point sets."""
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 3:
        raise ValueError(f"procrustes needs two (N>=3,3) arrays of equal shape, got {src.shape}, {dst.shape}")
    cs, cd = src.mean(0), dst.mean(0)
    U, _, Vt = np.linalg.svd((src - cs).T @ (dst - cd))
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cd - R @ cs


def hand_joint_correspondence(mano_joint_names: Sequence[str] = MANO_JOINT_NAMES,
                              side: str = "right") -> tuple[np.ndarray, np.ndarray]:
    """(mano_idx, smplh_idx): the 15 finger joints of a MANO-convention hand and their SMPL+H
    counterparts, paired by name (upstream: GraspIt MANO joints vs SMPL+H ``joints[37:52]``)."""
    names = list(mano_joint_names)
    mi = [i for i, n in enumerate(names) if n != "wrist"]
    return np.array(mi), np.array([SJ[f"{side}_{names[i]}"] for i in mi])


def carry_object(mano_joints: np.ndarray, smplh_joints: np.ndarray, obj_verts: np.ndarray,
                 mano_joint_names: Sequence[str] = MANO_JOINT_NAMES) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Move the object with the hand: rigidly fit the grasp's MANO joints 1..15 (16,3) to the
    posed SMPL+H right-hand joints (52,3) and apply the same (R, t) to ``obj_verts`` (N,3).
    Returns (moved verts, R, t)."""
    mi, si = hand_joint_correspondence(mano_joint_names)
    R, t = procrustes(np.asarray(mano_joints)[mi], np.asarray(smplh_joints)[si])
    return np.asarray(obj_verts, float) @ R.T + t, R, t


# ----------------------------------------------------------------------------- segmentation

def joint_part_labels() -> np.ndarray:
    """(52,) segmentation id of each SMPL+H joint: SMPL's rule (joint index + 1) for the 22 body
    joints (wrists: leftHand 21 / rightHand 22), left fingers -> leftHandIndex1 (23),
    right fingers -> rightHandIndex1 (24)."""
    lab = np.zeros(N_SMPLH_JOINTS, dtype=np.int64)
    lab[:22] = np.arange(1, 23)
    lab[22:37] = BODY_PART_LABELS["leftHandIndex1"]
    lab[37:52] = BODY_PART_LABELS["rightHandIndex1"]
    assert lab[SJ["left_wrist"]] == BODY_PART_LABELS["leftHand"]
    assert lab[SJ["right_wrist"]] == BODY_PART_LABELS["rightHand"]
    return lab


def face_part_labels(weights: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) part id per face: the joint with the largest summed skinning weight over the face's
    three vertices, mapped by :func:`joint_part_labels`."""
    w = np.asarray(weights, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    return joint_part_labels()[np.argmax(w[f].sum(axis=1), axis=1)]
