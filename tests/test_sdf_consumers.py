"""The SDF methods' own, unmodified dataset classes read ``obman-gen export --format gsdf|alignsdf``
of a dataset our pipeline renders, and what they return is our dataset.

Consumers (opt-in, their code is never copied into this repository nor modified):

    OBMAN_GEN_GSDF=/path/to/gSDF           git clone https://github.com/zerchen/gSDF
    OBMAN_GEN_ALIGNSDF=/path/to/AlignSDF   git clone https://github.com/zerchen/AlignSDF
    OBMAN_GEN_SDF_PYTHON=/path/to/python   an interpreter with their dependencies, e.g.
        python3.11 -m venv V && V/bin/pip install torch torchvision kornia "numpy<1.24" \\
            opencv-python-headless lmdb loguru pycocotools yacs trimesh scipy tqdm scikit-image \\
            scikit-learn plyfile
        (gSDF's common/utils/camera.py needs numpy < 1.24; tested with Python 3.11.7, torch 2.14.1,
        torchvision 0.29.1, kornia 0.9.2, numpy 1.23.5, trimesh 5.2.5)

tested at the commits in ``TESTED_AT``. The checkout is copied to a temporary folder and the export
placed where the consumer wants it: gSDF reads ``obman_<stage>.json`` and ``splits/`` from its own
``datasets/obman/`` and the data from ``datasets/obman/data`` (a link to the export's ``data/``);
AlignSDF opens ``data/obman/...`` relative to its working directory (a link to the export's
``data/``), its split as ``experiments/splits/`` and its reconstruction input as ``input/``.
tests/sdf_consumer_check.py, run with OBMAN_GEN_SDF_PYTHON, constructs their classes as their
training code does (gSDF ``SDFDataset(obman(<stage>_<tag>), cfg, mode)`` in train and test mode, and
``obman._evaluate`` of every test sample; AlignSDF ``SDFSamples`` (train, file mode) and
``ImagesInput`` (its test input)) and dumps everything they return to an .npz (no pickles).

Here, for every sample and every returned value:

(a) joints: their ``hand_joints_3d`` (train; gSDF test: ``hand_center_3d``, AlignSDF test:
    ``mano_root``), with their random rotation augmentation undone (recovered from the object pose
    they return, never from the joints), equal our meta's ``coords_3d`` in the OpenCV frame
    (diag(1,-1,-1)) to 1e-6 m; object poses, boxes and images likewise;
(b) SDF: each returned row, mapped back to metres in the camera frame (``xyz·2/scale`` rotated back
    plus the wrist, ``sdf·2/scale``), agrees with trimesh's signed distance (positive inside there,
    so negated) to our posed hand (``verts_3d`` in the OpenCV frame with the exported OBJ's closed
    faces) and to our posed object (``model_normalized.obj`` under ``affine_transform``) within
    0.1 mm for points within 5 mm of that surface, and in magnitude within 0.1 mm everywhere
    (column 3 is always the hand's distance, column 4 the object's, in both branches); the
    normalisation (``sdf_scale``/``sdf_offset``, ``norm``) is the documented one of the posed pair.
    Self-intersection: the planner's grasps can press fingers into each other or the thumb into the
    palm, so the posed hand overlaps itself (5 of the 6 samples here). Near the overlap "inside" has
    no one answer: the side of the nearest face (our pseudonormal sign; trimesh's normal test) and
    the volume (winding number; trimesh's ray parity) disagree. Rows whose nearest surface point lies
    within 5 mm of a face whose outer side is inside the hand's own volume ("buried"), or where
    trimesh's sign is not the winding number's, are compared in magnitude only; at most 15% of the
    near rows may be such (4-7% here; about 10% of those the export calls outside although they
    are inside the hand's volume);
(c) labels: a hand point's label (the finger, 0 palm .. 5 little; -1 beyond their clamp, and
    exactly there) names the finger of a vertex of its nearest hand face (the hand model's part
    segmentation, by joint name). The object file's cross labels are those of the nearest hand face
    by definition: all of them do. The hand file's are those of the face a point was *generated*
    from (AlignSDF's PreprocessMesh, followed by the export), and the perturbation (σ = √0.005
    normalised, about 10 mm here) carries a point nearer another finger: at most 8% of the labelled
    hand points within 2 mm of the hand over a test's samples (15% per item) may name another finger
    than their nearest face's (5% here), and every labelled point lies within 4 σ of a face of its
    finger;
(d) ``mesh_hand`` / ``mesh_obj`` are watertight, consistently wound outwards, equal our posed
    meshes, and project (K = [[480,0,128],[0,480,128]], triangles filled with cv2) onto the
    segmentation: the silhouette covers >= 98% of the mask's pixels of the hand (22/24) and of the
    object (100) in HO and in the H / O images (occlusion only removes mask pixels; 100% here), the
    object's silhouette has IoU >= 0.9 with its mask in O (unoccluded; 0.96-0.98 here), and at most
    8% of the hand's silhouette shows background in H (its rim; the rest is hand or the body in
    front of it; 2-4.5% here). A filled triangle covers the pixels cv2 touches, so the silhouettes
    run about half a pixel wide of the renderer's masks.

Always run (the variables unset: CI): the same properties through a minimal re-implementation of
the readers (gSDF's COCO/split lookup and ``unpack_sdf`` with its NaN and distance filters and
clamped labels, AlignSDF's meta/norm/split reading, both normalisations), applied to every row of
the export, with each file's keys, dtypes and shapes as their code needs them: the format stays
pinned where their checkouts are not available.

The dataset: 3 train + 3 test samples rendered at ObMan's 256x256 with the default camera, the
embedded hand and body (tiny_pipeline), objects planned for train and test; exported with
``export_sdf_dataset(..., n_points=4000, meshes='all')``.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from consumers import consumer_checkout, consumer_python

ROOT = Path(__file__).resolve().parents[1]
CHECK = Path(__file__).with_name("sdf_consumer_check.py")
ENV_GSDF, ENV_ALIGN, ENV_PY = "OBMAN_GEN_GSDF", "OBMAN_GEN_ALIGNSDF", "OBMAN_GEN_SDF_PYTHON"
TESTED_AT = {"zerchen/gSDF": "05101b5bde6765e9168026cff853b74a1412c125",
             "zerchen/AlignSDF": "a944dd0cac847bb61dd80f058b8c71d90ed56831"}
MARKERS = {"zerchen/gSDF": "datasets/sdf_dataset.py", "zerchen/AlignSDF": "utils/data.py"}
E = np.diag([1.0, -1.0, -1.0])  # Blender camera frame <-> OpenCV camera frame
K256 = np.array([[480.0, 0, 128], [0, 480, 128], [0, 0, 1]])
N_TRAIN = N_TEST = 3
N_POINTS = 4000  # per mesh (export --points)
TAG = "tiny"  # gSDF's splits/<stage>_<tag>.json
PASSES = 3  # train iterations in the consumers (fresh draws with replacement each)
#: gSDF's values (config.py, experiments/*.yaml) and AlignSDF's (experiments/obman/30k_1e2d_mlp5.json),
#: for the re-implementation; the consumer runs report their own.
GSDF_RECON_SCALE, GSDF_CLAMP = 7.0, 0.05
ALIGN_SCALE, ALIGN_CLAMP = 7.018621123357809, 0.05
FILTER_DIST = 2.0  # both readers drop rows with |sdf| >= 2 (normalised)

JOINT_TOL = 1e-6  # m
POSE_TOL = 1e-6  # m, object centre / corners / transforms' translations
SDF_TOL = 1e-4  # m (0.1 mm)
SDF_NEAR = 5e-3  # m: compare distances of points within this of the surface
OVERLAP_RIM = 5e-3  # m: rows whose nearest surface point lies this near a buried face are at the overlap
SELF_INTERSECTION_MAX = 0.15  # share of those rows where the posed mesh overlaps itself (sign not compared)
LABEL_NEAR = 2e-3  # m: hand points this near the hand, for the nearest-face label rate
LABEL_MISS_MAX = 0.0  # share of those whose label is not a finger of the nearest face: none (labels are the nearest face's)
LABEL_MISS_MAX_ITEM = 0.0  # the same per returned item
MASK_COVER_MIN = 0.98  # share of the HO mask's pixels (hand / object) inside the mesh silhouette
IOU_OBJ_MIN = 0.9  # the object's silhouette vs its mask in the O image (unoccluded): 0.96-0.98 here
HAND_SIL_EMPTY_MAX = 0.08  # share of the hand's silhouette that H shows as background (its rim): 2-4.5% here
IMG_TOL = 2  # JPEG decoders of two OpenCV builds: grey levels

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1200)]

FINGER_OF = {"wrist": 0, "palm": 0, "thumb": 1, "index": 2, "middle": 3, "ring": 4, "pinky": 5, "little": 5}


# ---------------------------------------------------------------------------------------- fixtures
def _consumer(env: str, repo: str) -> tuple[Path, str]:
    """(the consumer checkout, its interpreter), or a skip that says how to get them."""
    how_py = (f"{ENV_PY}: a Python with their dependencies (python3.11 -m venv V && V/bin/pip install torch "
              "torchvision kornia 'numpy<1.24' opencv-python-headless lmdb loguru pycocotools yacs trimesh scipy "
              "tqdm scikit-image scikit-learn plyfile)")
    path = consumer_checkout(env, repo, MARKERS[repo], TESTED_AT[repo],
                             f", and {how_py}, to run its dataset class on our export")
    py = consumer_python(ENV_PY, how_py)
    return path, py


@pytest.fixture(scope="module")
def gsdf_consumer():
    """(gSDF checkout, interpreter); module scope and first in the tests' arguments, so that it skips
    before anything is rendered."""
    return _consumer(ENV_GSDF, "zerchen/gSDF")


@pytest.fixture(scope="module")
def alignsdf_consumer():
    return _consumer(ENV_ALIGN, "zerchen/AlignSDF")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """3 train and 3 test samples at 256x256 (default camera), from objects planned for each split."""
    pytest.importorskip("bpy")
    from grasp_planner.run import plan_manifest
    from obman_gen.objects.library import ObjectLibrary
    from obman_gen.objects.manifest import build_object_manifest
    from render.shard import render_shard
    from tiny_pipeline import render_cfg, tiny_planner

    root = tmp_path_factory.mktemp("sdf_plan")
    man = root / "manifests"
    build_object_manifest(out_dir=man, mesh_dir=root / "meshes", base_seed=0, per_category=2,
                          categories=("can", "bottle"), split_fractions=(0.5, 0.0, 0.5), verbose=False)
    lib = ObjectLibrary(man / "objects.jsonl")
    assert lib.ids(split="train") and lib.ids(split="test"), "the manifest has no train or no test object"
    plan_manifest(man / "objects.jsonl", man / "grasps", 0, params=tiny_planner())
    out = tmp_path_factory.mktemp("sdf_ds") / "ds"
    cfg = render_cfg(man, out, n_train=N_TRAIN, n_test=N_TEST, shard_size=N_TRAIN,
                     extra=("render.width=256", "render.height=256", "render.min_hand_pixels=100",
                            "render.min_obj_pixels=100"))
    for shard in range(2):  # the plan: train, then test
        s = render_shard(cfg, shard, progress=False, in_process=True)
        assert s.rendered == N_TRAIN and not s.failed, (shard, s)
    return out


def _export(dataset: Path, out: Path, fmt: str) -> Path:
    from obman_gen.export.run import export_sdf_dataset

    summary = export_sdf_dataset(dataset, out, fmt, jobs=1, n_points=N_POINTS, meshes="all", tag=TAG)
    assert not summary.failed, summary.failed
    assert not summary.left_out, summary.left_out
    assert summary.exported == N_TRAIN + N_TEST, summary
    return out


@pytest.fixture(scope="module")
def gsdf_export(dataset, tmp_path_factory):
    return _export(dataset, tmp_path_factory.mktemp("export") / "gsdf", "gsdf")


@pytest.fixture(scope="module")
def alignsdf_export(dataset, tmp_path_factory):
    return _export(dataset, tmp_path_factory.mktemp("export") / "alignsdf", "alignsdf")


@pytest.fixture(scope="module")
def truths(dataset):
    """Truth(split, index) of every sample, built lazily and kept."""
    cache: dict[tuple[str, int], Truth] = {}
    hand = _hand_model(dataset)

    def get(split: str, index: int, mesh_hand: Path) -> Truth:
        key = (split, int(index))
        if key not in cache:
            cache[key] = Truth(dataset, split, int(index), hand, mesh_hand)
        return cache[key]

    return get


# ------------------------------------------------------------------------------- our side: the truth
def _hand_model(root: Path):
    from obman_gen.dataset.layout import HAND_MODEL_DIR, hand_model_file, hand_model_source
    from obman_gen.hand.model import load_hand_file

    path = hand_model_file(root / HAND_MODEL_DIR, "right")
    return load_hand_file(path, "right", hand_model_source(path))


def _vertex_fingers(model) -> np.ndarray:
    """(V,) finger 0..5 of each vertex: its dominant skinning joint's finger, by the joint's name."""
    names = list(model.joint_names)
    of_joint = np.array([next(v for k, v in FINGER_OF.items() if n.startswith(k)) for n in names])
    return of_joint[model.part_labels]


def _box(points: np.ndarray) -> np.ndarray:
    """(8,3) corners of the axis-aligned box, gSDF's order (cocoify_obman.py): y before x, z slowest."""
    lo, hi = points.min(0), points.max(0)
    sel = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0], [0, 0, 1], [0, 1, 1], [1, 0, 1], [1, 1, 1]], bool)
    return np.where(sel, hi, lo)


def winding_number(verts: np.ndarray, faces: np.ndarray, pts: np.ndarray, chunk: int = 1 << 20) -> np.ndarray:
    """(P,) generalised winding number (Jacobson et al. 2013) of a closed mesh at each point: 1
    inside, 0 outside, 2 where two parts of a self-intersecting mesh overlap."""
    tri = np.asarray(verts, np.float64)[np.asarray(faces, np.int64)]
    pts = np.asarray(pts, np.float64)
    out = np.zeros(len(pts))
    step = max(1, chunk // max(1, len(tri)))
    for i in range(0, len(pts), step):
        q = pts[i:i + step, None, None, :]
        a, b, c = tri[None, :, 0] - q[:, :, 0], tri[None, :, 1] - q[:, :, 0], tri[None, :, 2] - q[:, :, 0]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("pfi,pfi->pf", a, b) * lc + np.einsum("pfi,pfi->pf", b, c) * la
               + np.einsum("pfi,pfi->pf", c, a) * lb)
        out[i:i + step] = np.arctan2(det, den).sum(1) / (2 * np.pi)
    return out


def _load_mesh(path: Path):
    import trimesh

    m = trimesh.load(str(path), process=False, force="mesh")
    assert isinstance(m, trimesh.Trimesh), f"{path}: not one triangle mesh ({type(m).__name__})"
    return m


class Truth:
    """One sample as our dataset has it, in the OpenCV camera frame, metres."""

    def __init__(self, root: Path, split: str, index: int, hand_model, mesh_hand: Path):
        import trimesh

        from obman_gen.dataset.layout import object_dir, sample_paths
        from obman_gen.dataset.writer import read_meta
        from obman_gen.geometry.obj_io import read_obj

        self.root, self.split, self.index, self.hand_model = root, split, index, hand_model
        self.paths = sample_paths(root, split, index)
        self.meta = m = read_meta(self.paths["meta"])
        assert m["side"] == "right" and np.allclose(m["cam_intr"], K256), (split, index)
        self.name = f"{index:08d}"
        self.joints = np.asarray(m["coords_3d"], np.float64) @ E
        self.hand_verts = np.asarray(m["verts_3d"], np.float64) @ E
        exported = _load_mesh(mesh_hand)
        self.hand_faces = np.asarray(exported.faces, np.int64)  # the closed faces (the exporter's seal)
        self.hand = trimesh.Trimesh(self.hand_verts, self.hand_faces, process=False)
        # the object: model_normalized.obj's positions and faces (its UV stream apart) under affine_transform
        v_model, f_model, _, _ = read_obj(object_dir(root, m["class_id"], m["sample_id"]) / "model_normalized.obj")
        A = np.asarray(m["affine_transform"], np.float64)
        self.scale = float(m["obj_scale"])
        self.R_b = A[:3, :3] / self.scale
        assert np.allclose(self.R_b @ self.R_b.T, np.eye(3), atol=1e-5), "affine_transform is not rotation·scale"
        self.t_b = A[:3, 3]
        v_model = np.asarray(v_model, np.float64)
        self.obj_verts = (v_model @ A[:3, :3].T + self.t_b) @ E
        self.obj_faces = np.asarray(f_model, np.int64)
        self.obj = trimesh.Trimesh(self.obj_verts, self.obj_faces, process=False)
        self.rest_corners = _box(self.scale * v_model)  # the box of the scaled model, unposed
        self.obj_transform = np.eye(4)
        self.obj_transform[:3, :3], self.obj_transform[:3, 3] = E @ self.R_b, E @ self.t_b
        self.obj_corners = (self.rest_corners @ self.R_b.T + self.t_b) @ E
        self.vertex_fingers = _vertex_fingers(hand_model)
        # docs/dataset_format.md "SDF samples" (SPEC §0.2): centre of the pair's joint box, 1.03 × the
        # farthest vertex from it
        both = np.vstack([self.hand_verts, self.obj_verts])
        centre = (both.min(0) + both.max(0)) / 2
        self.sdf_offset = -centre
        self.sdf_scale = 1.0 / (1.03 * np.linalg.norm(both - centre, axis=1).max())
        #: how far a hand sample can lie from the face it was generated from: 4 σ of the wider
        #: perturbation (variance 0.005 normalised units²), in metres
        self.label_reach = 4 * np.sqrt(0.005) / self.sdf_scale

    @cached_property
    def segm(self) -> np.ndarray:
        import cv2

        s = cv2.imread(str(self.paths["segm"]), cv2.IMREAD_COLOR)
        assert s is not None and s.shape == (256, 256, 3), self.paths["segm"]
        return s

    @cached_property
    def rgb(self) -> np.ndarray:
        import cv2

        return cv2.imread(str(self.paths["rgb"]), cv2.IMREAD_COLOR)[:, :, ::-1]

    def buried(self, which: str) -> np.ndarray:
        """(F,) bool: the faces whose outer side lies inside the mesh's own volume (a self-intersecting
        mesh: posed fingers that interpenetrate). Near them "inside" has no one answer: the nearest
        face's side (ours, trimesh's normal test) and the volume's (winding number, ray parity) differ."""
        key = f"_buried_{which}"
        if key not in self.__dict__:
            mesh = self.hand if which == "hand" else self.obj
            tri, F = mesh.triangles, len(mesh.faces)
            # probes just outside the centre and near each corner (a face the overlap's rim crosses)
            at = np.concatenate([mesh.triangles_center] + [0.8 * tri[:, k] + 0.2 * mesh.triangles_center for k in range(3)])
            probe = at + 1e-5 * np.tile(mesh.face_normals, (4, 1))
            inside = np.abs(winding_number(mesh.vertices, mesh.faces, probe)) > 0.5
            self.__dict__[key] = inside.reshape(4, F).any(0)
        return self.__dict__[key]

    def near_overlap(self, which: str, surface_points: np.ndarray) -> np.ndarray:
        """(P,) bool: surface points within OVERLAP_RIM of a buried face (see :meth:`buried`)."""
        import trimesh

        buried = self.buried(which)
        if not buried.any():
            return np.zeros(len(surface_points), bool)
        mesh = self.hand if which == "hand" else self.obj
        sub = trimesh.Trimesh(mesh.vertices, mesh.faces[buried], process=False)
        return trimesh.proximity.closest_point(sub, surface_points)[1] <= OVERLAP_RIM

    def signed(self, which: str, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(our-convention signed distance, negative inside; the nearest triangle; the nearest surface
        point) to the hand or object, by trimesh (whose sign is positive inside)."""
        import trimesh

        mesh = self.hand if which == "hand" else self.obj
        pts = np.asarray(pts, np.float64)
        closest, _, tri = trimesh.proximity.closest_point(mesh, pts)
        return -trimesh.proximity.signed_distance(mesh, pts), tri, closest


# ----------------------------------------------------------------------------------- the checks
@dataclass
class Rows:
    """SDF rows of one sample as a reader returned them, mapped back: camera frame, metres."""

    xyz: np.ndarray  # (N,3)
    sdf_hand: np.ndarray  # (N,) column 3
    sdf_obj: np.ndarray  # (N,) column 4
    labels: np.ndarray  # (N,) -1 where the reader clamps
    branch: str  # 'hand' (the hand file) | 'obj' (the object file)


def _rows_back(rows5: np.ndarray, labels: np.ndarray, scale: float, R: np.ndarray, root_rot: np.ndarray,
               branch: str) -> Rows:
    """Undo ``(R·x − R·wrist)·scale/2``, ``d·scale/2`` (root_rot = the rotated wrist the reader subtracted)."""
    r = np.asarray(rows5, np.float64) * 2.0 / scale
    xyz = (r[:, :3] + np.asarray(root_rot, np.float64)) @ R  # R^T (·) for row vectors
    return Rows(xyz, r[:, 3], r[:, 4], np.asarray(labels).astype(np.int64), branch)


def _z_rotation(R: np.ndarray) -> np.ndarray:
    """R, asserted to be a rotation about z (both readers' augmentation rotates the camera frame
    about its optical axis only)."""
    R = np.asarray(R, np.float64)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-5) and np.linalg.det(R) > 0, f"not a rotation: {R.tolist()}"
    assert np.allclose(R[2], [0, 0, 1], atol=1e-5) and np.allclose(R[:, 2], [0, 0, 1], atol=1e-5), \
        f"the augmentation rotation is not about z: {np.round(R, 6).tolist()}"
    return R


def z_rotation_between(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The rotation R (Kabsch, det +1) with dst ≈ src·R^T, asserted to be about z."""
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    U, _, Vt = np.linalg.svd(src.T @ dst)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    return _z_rotation(Vt.T @ np.diag([1.0, 1.0, d]) @ U.T)


def check_rows(tr: Truth, rows: Rows, where: str, stats: dict) -> None:
    """(b) distances and (c) labels of a sample's rows against trimesh on our meshes."""
    xyz, inv = np.unique(np.round(rows.xyz, 9), axis=0, return_index=True)
    sdf_h, sdf_o, lab = rows.sdf_hand[inv], rows.sdf_obj[inv], rows.labels[inv]
    assert np.isfinite(xyz).all() and np.isfinite(sdf_h).all() and np.isfinite(sdf_o).all(), where
    true_h, tri_h, at_h = tr.signed("hand", xyz)
    true_o, _, at_o = tr.signed("obj", xyz)
    for name, got, true, at in (("hand", sdf_h, true_h, at_h), ("obj", sdf_o, true_o, at_o)):
        near = np.abs(true) < SDF_NEAR
        mesh = tr.hand if name == "hand" else tr.obj
        # self-intersection: rows whose nearest surface point is at the overlap's rim, or where
        # trimesh's sign is not the volume's (winding number); there only the distance is compared
        wn = np.zeros(len(got))
        wn[near] = winding_number(mesh.vertices, mesh.faces, xyz[near])
        amb = near & ((true < 0) != (wn > 0.5))
        amb[near] |= tr.near_overlap(name, at[near])
        err = np.abs(got - true)
        err_abs = np.abs(np.abs(got) - np.abs(true))
        s = stats.setdefault(f"sdf_{name}", {"rows": 0, "near": 0, "max_err_near": 0.0, "max_err_all": 0.0,
                                             "self_intersection_rows": 0, "max_abs_err_there": 0.0,
                                             "outside_though_in_volume": 0, "inside_though_out_of_volume": 0})
        s["rows"] += len(got)
        s["near"] += int(near.sum())
        ok = near & ~amb
        s["max_err_near"] = max(s["max_err_near"], float(err[ok].max()) if ok.any() else 0.0)
        s["max_err_all"] = max(s["max_err_all"], float(err[~amb].max()))
        s["max_abs_err_all"] = max(s.get("max_abs_err_all", 0.0), float(err_abs.max()))
        s["sign_flips_beyond_near"] = s.get("sign_flips_beyond_near", 0) + int((~near & ((got > 0) != (true > 0))).sum())
        s["self_intersection_rows"] += int(amb.sum())
        s["max_abs_err_there"] = max(s["max_abs_err_there"], float(err_abs[amb].max()) if amb.any() else 0.0)
        s["outside_though_in_volume"] += int((amb & (got > 0) & (wn > 0.5)).sum())
        s["inside_though_out_of_volume"] += int((amb & (got <= 0) & (wn < 0.5)).sum())
        assert near.any(), f"{where}: no row within {SDF_NEAR * 1e3:.0f} mm of the {name}"
        bad = ok & (err > SDF_TOL)
        assert not bad.any(), (
            f"{where}: {int(bad.sum())} of {int(ok.sum())} rows within {SDF_NEAR * 1e3:.0f} mm of the {name} differ "
            f"from trimesh's signed distance by more than {SDF_TOL * 1e3:.1f} mm (max {err[ok].max() * 1e3:.4f} mm; "
            f"first: x={xyz[bad][0].tolist()} got {got[bad][0]:.6f} want {true[bad][0]:.6f})")
        bad = err_abs > SDF_TOL  # the distance (unsigned) is one answer everywhere
        assert not bad.any(), (f"{where}: {int(bad.sum())} of {len(got)} rows' |sdf to the {name}| differ from "
                               f"trimesh's distance by more than {SDF_TOL * 1e3:.1f} mm (max {err_abs.max() * 1e3:.4f} mm)")
        assert amb.sum() <= SELF_INTERSECTION_MAX * near.sum(), (
            f"{where}: {int(amb.sum())} of {int(near.sum())} rows within {SDF_NEAR * 1e3:.0f} mm of the {name} lie at "
            "its self-intersection")
    # (c) labels
    labelled = lab >= 0
    if rows.branch == "obj":
        assert not labelled.any(), f"{where}: object-branch labels are not all -1"
        return
    assert set(np.unique(lab[labelled]).tolist()) <= set(range(6)), f"{where}: labels {np.unique(lab)}"
    tri_fingers = tr.vertex_fingers[tr.hand_faces[tri_h]]  # (N,3) the nearest face's vertices' fingers
    in_face = (tri_fingers == lab[:, None]).any(1)
    near = labelled & (np.abs(true_h) < LABEL_NEAR)
    s = stats.setdefault("labels", {"labelled": 0, "near": 0, "near_other_finger": 0, "max_dist_to_own_finger": 0.0})
    s["labelled"] += int(labelled.sum())
    s["near"] += int(near.sum())
    miss = near & ~in_face
    s["near_other_finger"] += int(miss.sum())
    s["max_share_other_finger"] = max(s.get("max_share_other_finger", 0.0), float(miss.sum() / max(1, near.sum())))
    assert near.sum() >= 20, f"{where}: only {int(near.sum())} labelled hand rows within {LABEL_NEAR * 1e3:.0f} mm"
    assert miss.sum() <= LABEL_MISS_MAX_ITEM * near.sum(), (
        f"{where}: {int(miss.sum())} of {int(near.sum())} labelled hand points within {LABEL_NEAR * 1e3:.0f} mm "
        f"name a finger none of their nearest face's vertices has (e.g. label {lab[miss][:10].tolist()}, nearest "
        f"face fingers {tri_fingers[miss][:10].tolist()})")
    # every labelled point lies near a face of its finger (the face it was generated from)
    import trimesh

    worst = 0.0
    for finger in np.unique(lab[labelled]):
        pick = labelled & (lab == finger)
        own = (tr.vertex_fingers[tr.hand_faces] == finger).any(1)  # the faces that touch the finger
        sub = trimesh.Trimesh(tr.hand_verts, tr.hand_faces[own], process=False)
        _, dist, _ = trimesh.proximity.closest_point(sub, xyz[pick])
        worst = max(worst, float(dist.max()))
    s["max_dist_to_own_finger"] = max(s["max_dist_to_own_finger"], worst)
    s["label_reach"] = tr.label_reach
    assert worst <= tr.label_reach, (f"{where}: a labelled point lies {worst * 1e3:.2f} mm from every face of its "
                                     f"finger (beyond 4 σ of the perturbation, {tr.label_reach * 1e3:.1f} mm)")


def _silhouette(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(256,256) bool: the pixels whose centres the projected triangles cover (cv2, 1/256 px precision)."""
    import cv2

    uvw = verts @ K256.T
    assert (uvw[:, 2] > 0).all(), "a vertex behind the camera"
    uv = uvw[:, :2] / uvw[:, 2:]
    # pixel (row i, col j) spans [j, j+1) x [i, i+1) (coords_2d's convention); cv2's integer point is a centre
    pts = np.round((uv - 0.5) * 256).astype(np.int32)
    img = np.zeros((256, 256), np.uint8)
    for f in faces:
        cv2.fillConvexPoly(img, pts[f], 1, lineType=cv2.LINE_8, shift=8)
    return img.astype(bool)


def check_meshes(tr: Truth, mesh_hand: Path, mesh_obj: Path, where: str, stats: dict) -> None:
    """(d) the exported OBJs: closed, outward, our posed meshes, and on the segmentation masks."""
    for name, path, verts, faces in (("mesh_hand", mesh_hand, tr.hand_verts, None),
                                     ("mesh_obj", mesh_obj, tr.obj_verts, tr.obj_faces)):
        m = _load_mesh(path)
        assert m.is_watertight, f"{where}: {path} is not watertight"
        assert m.is_winding_consistent, f"{where}: {path} is not consistently wound"
        assert m.volume > 0, f"{where}: {path} is wound inwards (volume {m.volume:.3g})"
        v = np.asarray(m.vertices, np.float64)
        if faces is None:  # the hand: our verts_3d in the OpenCV frame, in order; the model's faces, closed
            assert v.shape == verts.shape and np.abs(v - verts).max() <= 1e-6, \
                f"{where}: {path} vertices are not E·verts_3d (max {np.abs(v - verts).max() if v.shape == verts.shape else v.shape})"
            f = np.asarray(m.faces, np.int64)
            assert np.array_equal(f, tr.hand_faces), f"{where}: {path} faces differ from the other export's"
            open_faces = {tuple(x) for x in np.asarray(tr.hand_model.faces, np.int64).tolist()}
            assert open_faces <= {tuple(x) for x in f.tolist()}, f"{where}: {path} lacks faces of the hand model"
        else:  # the object: E·(A·model_normalized), its vertices and faces in order
            assert v.shape == verts.shape and np.abs(v - verts).max() <= 1e-6, \
                f"{where}: {path} vertices are not E·(A·v) (max {np.abs(v - verts).max() if v.shape == verts.shape else v.shape})"
            assert np.array_equal(np.asarray(m.faces, np.int64), faces), f"{where}: {path} faces are not the model's"
    seg = tr.segm
    ho, h, o = seg[..., 0], seg[..., 1], seg[..., 2]
    sil = {"hand": _silhouette(tr.hand_verts, tr.hand_faces), "obj": _silhouette(tr.obj_verts, tr.obj_faces)}
    masks = {"hand": (np.isin(ho, (22, 24)), np.isin(h, (22, 24))), "obj": (ho == 100, o == 100)}
    for name, (vis, alone) in masks.items():
        assert vis.sum() >= 100, f"{where}: {vis.sum()} {name} pixels in HO"
        s = stats.setdefault(f"mask_{name}", {"min_cover_HO": 1.0, "min_cover_alone": 1.0})
        for key, mask in (("HO", vis), ("alone", alone)):
            cover = float((mask & sil[name]).sum() / mask.sum())
            s[f"min_cover_{key}"] = min(s[f"min_cover_{key}"], cover)
            assert cover >= MASK_COVER_MIN, \
                f"{where}: the {name} mesh's silhouette covers {cover:.3f} of the {name} mask ({key} image)"
    # the object alone (O) is unoccluded: the silhouette is its mask
    iou = float((masks["obj"][1] & sil["obj"]).sum() / (masks["obj"][1] | sil["obj"]).sum())
    stats["mask_obj"]["min_iou_O"] = min(stats["mask_obj"].get("min_iou_O", 1.0), iou)
    assert iou >= IOU_OBJ_MIN, f"{where}: the object mesh's silhouette has IoU {iou:.3f} with the O image's mask"
    # the hand in H can be occluded by the body, never by nothing: little of its silhouette is background
    empty = float((h[sil["hand"]] == 0).mean())
    stats["mask_hand"]["max_background_share"] = max(stats["mask_hand"].get("max_background_share", 0.0), empty)
    assert empty <= HAND_SIL_EMPTY_MAX, f"{where}: {empty:.3f} of the hand mesh's silhouette is background in H"


def check_object_pose(tr: Truth, transform: np.ndarray, center: np.ndarray, corners: np.ndarray,
                      rest: np.ndarray, where: str) -> None:
    """A reader's object pose values (camera frame, unrotated) against our meta's."""
    T = np.asarray(transform, np.float64)
    assert np.abs(T[:3, :3] - tr.obj_transform[:3, :3]).max() <= 1e-5, f"{where}: obj_transform rotation"
    assert np.abs(T[:3, 3] - tr.obj_transform[:3, 3]).max() <= POSE_TOL, f"{where}: obj_transform translation"
    assert np.abs(np.asarray(center) - E @ tr.t_b).max() <= POSE_TOL, f"{where}: obj_center_3d"
    assert np.abs(np.asarray(corners) - tr.obj_corners).max() <= POSE_TOL, f"{where}: obj_corners_3d"
    assert np.abs(np.asarray(rest) - tr.rest_corners).max() <= POSE_TOL, f"{where}: obj_rest_corners_3d"


def check_image(tr: Truth, img_chw: np.ndarray, where: str) -> None:
    """A reader's ImageNet-normalised (3,256,256) image is our rgb jpg."""
    mean, std = np.array([0.485, 0.456, 0.406]), np.array([0.229, 0.224, 0.225])
    back = (np.asarray(img_chw, np.float64).transpose(1, 2, 0) * std + mean) * 255.0
    diff = np.abs(back - tr.rgb.astype(np.float64))
    assert diff.max() <= IMG_TOL + 0.01, f"{where}: the image differs from our rgb by {diff.max():.2f} grey levels"


# --------------------------------------------------------- the re-implementation (always run)
def _npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def check_sdf_file(path: Path, hand: bool) -> dict[str, np.ndarray]:
    """A §0.3 SDF npz as gSDF/AlignSDF's unpack_sdf needs it: keys, dtypes, shapes, signs, no NaN."""
    d = _npz(path)
    want = {"pos", "neg", "pos_other", "neg_other", "lab_pos", "lab_neg", "lab_pos_other", "lab_neg_other"}
    assert want <= set(d), f"{path}: missing {sorted(want - set(d))}"
    for s in ("pos", "neg"):
        n = len(d[s])
        assert d[s].dtype == np.float32 and d[s].shape == (n, 4) and n > 0, f"{path}: {s} {d[s].dtype}{d[s].shape}"
        assert d[f"{s}_other"].dtype == np.float32 and d[f"{s}_other"].shape == (n, 1), f"{path}: {s}_other"
        for lab in (f"lab_{s}", f"lab_{s}_other"):
            assert d[lab].dtype == np.int32 and d[lab].shape == (n, 4), f"{path}: {lab} {d[lab].dtype}{d[lab].shape}"
        # a NaN would desynchronise remove_nans from the *_other / lab_* arrays (their torch.cat fails)
        assert np.isfinite(d[s]).all() and np.isfinite(d[f"{s}_other"]).all(), f"{path}: NaN/inf in {s}"
    assert (d["pos"][:, 3] > 0).all() and (d["neg"][:, 3] <= 0).all(), f"{path}: pos/neg split by the sign"
    own, other = ("lab_pos", "lab_neg"), ("lab_pos_other", "lab_neg_other")
    zero = other if hand else own  # the hand file's cross labels and the object file's own are zeros
    assert all((d[k] == 0).all() for k in zero), f"{path}: {zero} are not all 0"
    lab = np.concatenate([d[k] for k in (own if hand else other)])
    assert lab[:, 0].min() >= 0 and lab[:, 0].max() <= 5, f"{path}: finger labels {np.unique(lab[:, 0])}"
    return d


def unpack_sdf(path: Path, hand: bool, clamp: float) -> tuple[np.ndarray, np.ndarray]:
    """gSDF's SDFDataset.unpack_sdf ≡ AlignSDF's unpack_sdf_samples with filter_dist, every row kept
    (they draw ``subsample/2`` of pos and of neg with replacement): (N,5) [x,y,z,sdf_hand,sdf_obj], (N,) labels."""
    d = check_sdf_file(path, hand)
    parts, labs = [], []
    for s in ("pos", "neg"):
        t = d[s][~np.isnan(d[s][:, 3])]  # remove_nans (none here)
        other = d[f"{s}_other"]
        lab = d[f"lab_{s}"] if hand else d[f"lab_{s}_other"]
        t = np.concatenate([t, other], 1) if hand else np.concatenate([t[:, :3], other, t[:, 3:4]], 1)
        keep = (np.abs(t[:, 3]) < FILTER_DIST) & (np.abs(t[:, 4]) < FILTER_DIST)
        assert keep.any(), f"{path}: no {s} row survives filter_dist (their draw would index an empty tensor)"
        parts.append(t[keep])
        labs.append(lab[keep][:, 0].astype(np.int64))
    rows, labels = np.concatenate(parts), np.concatenate(labs)
    labels[(rows[:, 3] < -clamp) | (rows[:, 3] > clamp)] = -1
    if not hand:
        labels[:] = -1
    return rows, labels


def normalise(rows: np.ndarray, scale: np.ndarray, offset: np.ndarray, root: np.ndarray, factor: float) -> np.ndarray:
    """Both readers (no augmentation): x_cam = x/scale − offset; ((x_cam − root)·factor, d/scale·factor) / 2."""
    r = rows.astype(np.float32).copy()
    r[:, :3] = r[:, :3] / scale - offset
    r[:, :3] = (r[:, :3] - root) * factor
    r[:, 3:] = r[:, 3:] / scale * factor
    return r / 2


def read_gsdf(export: Path, stage: str, tag: str) -> list[dict[str, Any]]:
    """gSDF's datasets/obman/obman.py load_data on the export laid out as in their tree."""
    split = [int(x) for x in json.loads((export / "splits" / f"{stage}_{tag}.json").read_text())]
    coco = json.loads((export / f"obman_{stage}.json").read_text())
    # pycocotools.COCO.createIndex (2.0.x): with a 'categories' list, every annotation needs a
    # 'category_id' in it (catToImgs[ann['category_id']]), else COCO() raises KeyError
    if "annotations" in coco and "categories" in coco:
        cats = {c["id"] for c in coco["categories"]}
        bad = [a.get("id") for a in coco["annotations"] if a.get("category_id") not in cats]
        assert not bad, (f"obman_{stage}.json has 'categories' but annotations {bad[:5]} have no category_id "
                         "of them: pycocotools' COCO() raises KeyError: 'category_id' (gSDF's cocoify writes "
                         "neither)")
    anns = {a["id"]: a for a in coco["annotations"]}  # pycocotools' db.anns
    imgs = {i["id"]: i for i in coco["images"]}
    out = []
    for aid in split:
        ann = anns[aid]
        name = imgs[ann["image_id"]]["file_name"]
        d = export / "data" / stage
        s = {"id": name, "img_path": d / "rgb" / f"{name}.jpg", "mesh_hand_path": d / "mesh_hand" / f"{name}.obj",
             "mesh_obj_path": d / "mesh_obj" / f"{name}.obj", "sdf_hand_path": d / "sdf_hand" / f"{name}.npz",
             "sdf_obj_path": d / "sdf_obj" / f"{name}.npz", "bbox": ann["bbox"]}
        for k, shape in (("hand_joints_3d", (21, 3)), ("hand_poses", (48,)), ("obj_transform", (4, 4)),
                         ("obj_corners_3d", (8, 3)), ("obj_rest_corners_3d", (8, 3)), ("obj_center_3d", (3,))):
            s[k] = np.array(ann[k], dtype=np.float32)
            assert s[k].shape == shape, f"obman_{stage}.json {aid}: {k} {s[k].shape}"
        if stage == "train":  # read unconditionally for every train annotation
            s["sdf_scale"] = np.array(ann["sdf_scale"], dtype=np.float32)
            s["sdf_offset"] = np.array(ann["sdf_offset"], dtype=np.float32)
            assert s["sdf_scale"].shape == (1,) and s["sdf_offset"].shape == (3,)
        out.append(s)
    return out


def check_norm(tr: Truth, scale: np.ndarray, offset: np.ndarray, where: str) -> None:
    """sdf_scale / sdf_offset (norm) are the documented normalisation of our posed pair."""
    assert abs(float(scale[0]) / tr.sdf_scale - 1) <= 1e-6, f"{where}: sdf scale {float(scale[0])} != {tr.sdf_scale}"
    assert np.abs(np.asarray(offset, np.float64) - tr.sdf_offset).max() <= 1e-6, f"{where}: sdf offset"


def _check_hand_poses(tr: Truth, hand_poses: np.ndarray, where: str) -> None:
    from scipy.spatial.transform import Rotation

    pose = np.asarray(tr.meta["hand_pose"], np.float64)
    want = E @ Rotation.from_rotvec(pose[:3]).as_matrix()
    got = Rotation.from_rotvec(np.asarray(hand_poses[:3], np.float64)).as_matrix()
    assert np.abs(got - want).max() <= 1e-5, f"{where}: hand_poses[:3] is not the global rotation in the OpenCV frame"
    assert np.abs(np.asarray(hand_poses[3:]) - pose[3:]).max() <= 1e-6, f"{where}: hand_poses[3:]"


def _report(name: str, stats: dict) -> None:
    """Print a test's statistics, then the checks over all its samples."""
    print(f"\n{name}: " + json.dumps(stats, sort_keys=True))
    lab = stats["labels"]
    assert lab["near_other_finger"] <= LABEL_MISS_MAX * lab["near"], (
        f"{name}: {lab['near_other_finger']} of {lab['near']} labelled hand points within {LABEL_NEAR * 1e3:.0f} mm "
        f"of the hand name a finger none of their nearest face's vertices has (more than {LABEL_MISS_MAX:.0%})")


def test_gsdf_format_pinned(gsdf_export, truths):
    """gSDF's reading (COCO + split lookup, unpack_sdf, its normalisation) re-implemented on every row."""
    stats: dict = {}
    for stage, n in (("train", N_TRAIN), ("test", N_TEST)):
        samples = read_gsdf(gsdf_export, stage, TAG)
        assert [s["id"] for s in samples] == [f"{i:08d}" for i in range(n)]
        for s in samples:
            idx = int(s["id"])
            where = f"gsdf {stage}/{s['id']}"
            tr = truths(stage, idx, s["mesh_hand_path"])
            assert s["bbox"] == [0, 0, 256, 256], where
            assert s["img_path"].is_file(), where
            assert np.abs(s["hand_joints_3d"] - tr.joints).max() <= JOINT_TOL, f"{where}: hand_joints_3d"
            check_object_pose(tr, s["obj_transform"], s["obj_center_3d"], s["obj_corners_3d"], s["obj_rest_corners_3d"], where)
            _check_hand_poses(tr, s["hand_poses"], where)
            check_meshes(tr, s["mesh_hand_path"], s["mesh_obj_path"], where, stats)
            check_norm(tr, s["sdf_scale"], s["sdf_offset"], where) if stage == "train" else None
            if stage != "train":
                continue
            wrist = s["hand_joints_3d"][0]
            for branch in ("hand", "obj"):
                rows, labels = unpack_sdf(s[f"sdf_{branch}_path"], branch == "hand", GSDF_CLAMP)
                out = normalise(rows, s["sdf_scale"], s["sdf_offset"], wrist, GSDF_RECON_SCALE)
                back = _rows_back(out, labels, GSDF_RECON_SCALE, np.eye(3), wrist, branch)
                check_rows(tr, back, f"{where} sdf_{branch}", stats)
                if branch == "obj":  # the object file's cross labels: exactly the nearest hand face's finger
                    check_cross_labels(tr, s["sdf_obj_path"], s["sdf_scale"], s["sdf_offset"], where, stats)
    _report("gsdf pinned", stats)


def check_cross_labels(tr: Truth, path: Path, scale, offset, where: str, stats: dict) -> None:
    """lab_*_other of the object file = the labels of the nearest hand face (exact up to ties)."""
    d = _npz(path)
    xyz = np.concatenate([d["pos"][:, :3], d["neg"][:, :3]]).astype(np.float64) / float(scale[0]) - offset
    lab = np.concatenate([d["lab_pos_other"][:, 0], d["lab_neg_other"][:, 0]])
    dist = np.abs(np.concatenate([d["pos_other"][:, 0], d["neg_other"][:, 0]])) / float(scale[0])
    near = dist < SDF_NEAR
    _, tri, _ = tr.signed("hand", xyz[near])
    fingers = tr.vertex_fingers[tr.hand_faces[tri]]
    ok = (fingers == lab[near][:, None]).any(1)
    s = stats.setdefault("cross_labels", {"near": 0, "not_in_nearest_face": 0})
    s["near"] += int(near.sum())
    s["not_in_nearest_face"] += int((~ok).sum())
    assert ok.mean() >= 0.995, f"{where}: {int((~ok).sum())} of {int(near.sum())} object-file cross labels name " \
                               "no finger of the nearest hand face"


def test_alignsdf_format_pinned(alignsdf_export, truths):
    """AlignSDF's reading (split JSON, meta/norm files, unpack_sdf_samples, its normalisation; the test
    input list and unpack_test_params) re-implemented on every row."""
    from obman_gen.safe_pickle import safe_load

    stats: dict = {}
    base = alignsdf_export / "data" / "obman"
    split = json.loads((alignsdf_export / "splits" / "obman_train.json").read_text())
    assert split["train"] == [f"{i:08d}" for i in range(N_TRAIN)], split
    for key in split["train"]:
        where = f"alignsdf train/{key}"
        d = base / "train"
        tr = truths("train", int(key), d / "mesh_hand" / f"{key}.obj")
        meta = safe_load(d / "meta" / f"{key}.pkl")
        assert meta["coords_3d"].dtype == np.float32 and meta["coords_3d"].shape == (21, 3), where
        for k in ("obj_corners_3d", "obj_rest_corners_3d"):
            assert np.asarray(meta[k]).shape == (9, 3) and np.asarray(meta[k]).dtype == np.float32, f"{where}: {k}"
        assert np.asarray(meta["hand_pose"]).size == 45, f"{where}: hand_pose for create_lmdb's (61,3) buffer"
        assert np.asarray(meta["affine_transform"]).shape == (4, 4), where
        norm = _npz(d / "norm" / f"{key}.npz")
        assert norm["scale"].dtype == np.float32 and norm["scale"].shape == (1,), where
        assert norm["offset"].dtype == np.float32 and norm["offset"].shape == (3,), where
        check_norm(tr, norm["scale"], norm["offset"], where)
        joints = meta["coords_3d"].astype(np.float32) @ E.astype(np.float32)  # torch.mm(cam_extr, ·)
        corners = np.asarray(meta["obj_corners_3d"], np.float32) @ E.astype(np.float32)
        rest = np.asarray(meta["obj_rest_corners_3d"], np.float32) @ E.astype(np.float32)
        assert np.abs(joints - tr.joints).max() <= JOINT_TOL, f"{where}: hand_joints_3d"
        assert np.abs(corners[0] - E @ tr.t_b).max() <= POSE_TOL, f"{where}: obj_center"
        assert np.abs(corners[1:] - tr.obj_corners).max() <= POSE_TOL, f"{where}: obj_corners"
        assert np.abs(rest[1:] - tr.rest_corners @ E).max() <= POSE_TOL, f"{where}: rest_obj_corners"
        assert (d / "rgb" / f"{key}.jpg").is_file(), where
        check_meshes(tr, d / "mesh_hand" / f"{key}.obj", d / "mesh_obj" / f"{key}.obj", where, stats)
        root = joints[0]
        for branch in ("hand", "obj"):
            rows, labels = unpack_sdf(d / f"sdf_{branch}" / f"{key}.npz", branch == "hand", ALIGN_CLAMP)
            out = normalise(rows, norm["scale"], norm["offset"], root, ALIGN_SCALE)
            back = _rows_back(out, labels, ALIGN_SCALE, np.eye(3), root, branch)
            check_rows(tr, back, f"{where} sdf_{branch}", stats)
    filenames = json.loads((alignsdf_export / "input" / "obman_test.json").read_text())["filenames"]
    assert filenames == [f"data/obman/test/rgb/{i:08d}.jpg" for i in range(N_TEST)], filenames
    for fn in filenames:
        key = fn.split("/")[-1].split(".")[0]
        where = f"alignsdf test/{key}"
        d = base / "test"
        assert (alignsdf_export / fn).is_file(), where
        tr = truths("test", int(key), d / "mesh_hand" / f"{key}.obj")
        meta = safe_load(d / "meta" / f"{key}.pkl")
        mano_root = meta["coords_3d"][[0]] @ E.astype(np.float32)
        assert np.abs(mano_root[0] - tr.joints[0]).max() <= JOINT_TOL, f"{where}: mano_root"
        rest = np.asarray(meta["obj_rest_corners_3d"])[1:] @ E
        assert meta["obj_rest_corners_3d"].dtype == np.float32, f"{where}: obj_rest_corners_3d for torch.from_numpy @ float"
        assert np.abs(rest - tr.rest_corners @ E).max() <= POSE_TOL, where
        check_meshes(tr, d / "mesh_hand" / f"{key}.obj", d / "mesh_obj" / f"{key}.obj", where, stats)
    _report("alignsdf pinned", stats)


# ----------------------------------------------------------------------------- the consumers
def _run_check(py: str, args: list[str], cwd: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PYTHONNOUSERSITE"] = "1"
    res = subprocess.run([py, str(CHECK), *args], cwd=cwd, capture_output=True, text=True, timeout=900, env=env)
    assert res.returncode == 0, f"their reader failed (rc {res.returncode}):\n{res.stdout[-4000:]}\n{res.stderr[-8000:]}"
    print(res.stdout.strip())


def _copy_checkout(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, symlinks=True, ignore=shutil.ignore_patterns(".git"))
    return dst


def _write_ply(path: Path, verts: np.ndarray, faces: np.ndarray) -> None:
    import trimesh

    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.Trimesh(verts, faces, process=False).export(str(path))


def test_gsdf_reads_our_export(gsdf_consumer, gsdf_export, truths, tmp_path):
    """gSDF's SDFDataset with its obman class, train and test mode, and its evaluation."""
    src, py = gsdf_consumer
    g = _copy_checkout(src, tmp_path / "gSDF")
    here = g / "datasets" / "obman"
    for stage in ("train", "test"):
        shutil.copy(gsdf_export / f"obman_{stage}.json", here / f"obman_{stage}.json")
        shutil.copy(gsdf_export / "splits" / f"{stage}_{TAG}.json", here / "splits" / f"{stage}_{TAG}.json")
    (here / "data").symlink_to(gsdf_export / "data", target_is_directory=True)
    # predictions for obman._evaluate: our own posed meshes, joints and boxes (errors must be ~0)
    pred = tmp_path / "pred"
    for i in range(N_TEST):
        tr = truths("test", i, gsdf_export / "data" / "test" / "mesh_hand" / f"{i:08d}.obj")
        _write_ply(pred / "sdf_mesh" / f"{i:08d}_hand.ply", tr.hand_verts, tr.hand_faces)
        _write_ply(pred / "sdf_mesh" / f"{i:08d}_obj.ply", tr.obj_verts, tr.obj_faces)
        (pred / "hand_pose").mkdir(exist_ok=True)
        (pred / "obj_pose").mkdir(exist_ok=True)
        (pred / "hand_pose" / f"{i:08d}.json").write_text(json.dumps({"joints": tr.joints.tolist()}))
        (pred / "obj_pose" / f"{i:08d}.json").write_text(json.dumps({"center": (E @ tr.t_b).tolist(),
                                                                     "corners": tr.obj_corners.tolist()}))
    out = tmp_path / "gsdf_out.npz"
    _run_check(py, ["gsdf", "--root", str(g), "--tag", TAG, "--out", str(out), "--passes", str(PASSES),
                    "--eval-dir", str(pred)], tmp_path)
    z = _npz(out)
    rs, clamp = float(z["cfg.recon_scale"]), float(z["cfg.clamp_dist"])
    half = int(z["cfg.num_sample_points"]) // 2
    stats: dict = {"env": {k: str(z[f"env.{k}"]) for k in ("python", "numpy", "torch")}}
    assert int(z["train.len"]) == N_TRAIN and int(z["test.len"]) == N_TEST
    # train: (PASSES, N) items
    ids = z["train.meta.id"].reshape(PASSES, N_TRAIN)
    assert (ids == np.array([f"{i:08d}" for i in range(N_TRAIN)])).all(), ids
    for k in ("hand_sdf", "obj_sdf"):
        assert z[f"train.label.{k}"].shape == (PASSES * N_TRAIN, half, 5), (k, z[f"train.label.{k}"].shape)
        assert "float32" in str(z[f"train.label.{k}.dtype"]), z[f"train.label.{k}.dtype"]
    assert "int64" in str(z["train.label.hand_labels.dtype"])
    assert (z["train.label.obj_labels"] == -1).all()
    assert (z["train.db.sdf_hand_exists"] & z["train.db.sdf_obj_exists"] & z["train.db.img_exists"]).all()
    rots = []
    for item in range(PASSES * N_TRAIN):
        i = item % N_TRAIN
        where = f"gSDF train/{i:08d} pass {item // N_TRAIN}"
        tr = truths("train", i, gsdf_export / "data" / "train" / "mesh_hand" / f"{i:08d}.obj")
        lab = {k[len("train.label."):]: z[k][item] for k in z if k.startswith("train.label.") and not k.endswith(".dtype")}
        meta = {k[len("train.meta."):]: z[k][item] for k in z if k.startswith("train.meta.") and not k.endswith(".dtype")}
        O_in = z["train.db.obj_transform"][i].astype(np.float64)  # what gSDF parsed from our annotation
        check_object_pose(tr, O_in, z["train.db.obj_center_3d"][i], z["train.db.obj_corners_3d"][i],
                          z["train.db.obj_rest_corners_3d"][i], where + " (parsed)")
        # the augmentation: obj_transform_out = rot_aug·obj_transform_in (translation made wrist-relative)
        R = _z_rotation(meta["obj_transform"][:3, :3].astype(np.float64) @ O_in[:3, :3].T)
        rots.append(np.degrees(np.arctan2(R[1, 0], R[0, 0])))
        joints = lab["hand_joints_3d"].astype(np.float64) @ R  # R^T·j
        err = np.abs(joints - tr.joints).max()
        stats.setdefault("joints_max_err_m", 0.0)
        stats["joints_max_err_m"] = max(stats["joints_max_err_m"], float(err))
        assert err <= JOINT_TOL, f"{where}: hand_joints_3d differ from our coords_3d (CV) by {err:.3g} m"
        assert np.abs(meta["hand_center_3d"] - lab["hand_joints_3d"][0]).max() == 0, where
        assert np.abs(lab["obj_center_3d"].astype(np.float64) @ R - E @ tr.t_b).max() <= POSE_TOL, where
        assert np.abs(lab["obj_corners_3d"].astype(np.float64) @ R - tr.obj_corners).max() <= POSE_TOL, where
        assert np.abs(meta["obj_transform"][:3, 3] + meta["hand_center_3d"] - R @ tr.obj_transform[:3, 3]).max() <= POSE_TOL
        assert np.allclose(meta["cam_intr"][:, :3], K256, atol=1e-4) and np.allclose(meta["cam_extr"][:3, :3], np.eye(3))
        _check_hand_poses(tr, (np.r_[_rotvec(R.T @ _rotmat(meta["hand_poses"][:3])), meta["hand_poses"][3:]]), where)
        root = meta["hand_center_3d"]
        check_rows(tr, _rows_back(lab["hand_sdf"], lab["hand_labels"], rs, R, root, "hand"), f"{where} hand_sdf", stats)
        check_rows(tr, _rows_back(lab["obj_sdf"], lab["obj_labels"], rs, R, root, "obj"), f"{where} obj_sdf", stats)
        # their clamp: labels are -1 exactly where |sdf_hand| (normalised) > clamp
        sdf_norm = lab["hand_sdf"][:, 3].astype(np.float64) * 2 / rs * float(z["train.db.sdf_scale"][i][0])
        assert ((lab["hand_labels"] == -1) == (np.abs(sdf_norm) > clamp + 1e-6)).mean() >= 0.999, where
    stats["aug_rotations_deg"] = [round(float(r), 1) for r in rots]
    assert any(abs(r) > 1 for r in rots), "no train item was rotated: the augmentation inversion went untested"
    # test mode: the image and the wrist, unaugmented
    for i in range(N_TEST):
        where = f"gSDF test/{i:08d}"
        tr = truths("test", i, gsdf_export / "data" / "test" / "mesh_hand" / f"{i:08d}.obj")
        assert str(z["test.meta.id"][i]) == f"{i:08d}"
        err = np.abs(z["test.meta.hand_center_3d"][i].astype(np.float64) - tr.joints[0]).max()
        assert err <= JOINT_TOL, f"{where}: hand_center_3d differs from our wrist (CV) by {err:.3g} m"
        assert np.abs(z["test.db.hand_joints_3d"][i] - tr.joints).max() <= JOINT_TOL, where
        T = z["test.meta.obj_transform"][i].astype(np.float64)
        assert np.abs(T[:3, 3] + tr.joints[0] - tr.obj_transform[:3, 3]).max() <= POSE_TOL, where
        check_object_pose(tr, z["test.db.obj_transform"][i], z["test.db.obj_center_3d"][i],
                          z["test.db.obj_corners_3d"][i], z["test.db.obj_rest_corners_3d"][i], where)
        check_image(tr, z["test.input.img"][i], where)
        assert z["test.db.mesh_hand_exists"][i] and z["test.db.mesh_obj_exists"][i], where
        check_meshes(tr, gsdf_export / "data" / "test" / "mesh_hand" / f"{i:08d}.obj",
                     gsdf_export / "data" / "test" / "mesh_obj" / f"{i:08d}.obj", where, stats)
        # their evaluation read our mesh_hand / mesh_obj and annotation: our predictions score perfectly
        ev = {k[len("test.eval."):]: z[k][i] for k in z if k.startswith("test.eval.") and not k.endswith(".dtype")}
        stats.setdefault("eval", []).append({k: (str(v) if v.dtype.kind == "U" else round(float(v), 6)) for k, v in ev.items()})
        assert float(ev["mano_joint"]) < 1e-3 and float(ev["obj_center"]) < 1e-3 and float(ev["obj_corner"]) < 1e-3, (where, ev)
        assert float(ev["fscore_hand_5"]) > 0.99 and float(ev["fscore_obj_5"]) > 0.99, (where, ev)
    _report("gSDF", stats)


def _rotmat(rv) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(np.asarray(rv, np.float64)).as_matrix()


def _rotvec(R) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


def test_alignsdf_reads_our_export(alignsdf_consumer, alignsdf_export, truths, tmp_path):
    """AlignSDF's SDFSamples (train, file mode) and ImagesInput (its reconstruction input)."""
    src, py = alignsdf_consumer
    a = _copy_checkout(src, tmp_path / "AlignSDF")
    assert not (a / "data").exists()
    (a / "data").symlink_to(alignsdf_export / "data", target_is_directory=True)
    shutil.copy(alignsdf_export / "splits" / "obman_train.json", a / "experiments" / "splits" / f"obman_{TAG}.json")
    shutil.copy(alignsdf_export / "input" / "obman_test.json", a / "input" / f"obman_{TAG}.json")
    out = tmp_path / "alignsdf_out.npz"
    _run_check(py, ["alignsdf", "--root", str(a), "--out", str(out), "--passes", str(PASSES),
                    "--train-split", f"experiments/splits/obman_{TAG}.json", "--test-input", f"input/obman_{TAG}.json"],
               tmp_path)
    z = _npz(out)
    sf, clamp = float(z["specs.SdfScaleFactor"]), float(z["specs.ClampingDistance"])
    half = int(z["specs.SamplesPerScene"]) // 2
    stats: dict = {"env": {k: str(z[f"env.{k}"]) for k in ("python", "numpy", "torch")}}
    assert int(z["train.len"]) == N_TRAIN and int(z["test.len"]) == N_TEST
    for k in ("pc_hand", "pc_obj"):
        assert z[f"train.label.{k}"].shape == (PASSES * N_TRAIN, half, 5), (k, z[f"train.label.{k}"].shape)
    assert (z["train.label.cls_obj"] == -1).all()
    rots = []
    for item in range(PASSES * N_TRAIN):
        i = item % N_TRAIN
        where = f"AlignSDF train/{i:08d} pass {item // N_TRAIN}"
        tr = truths("train", i, alignsdf_export / "data" / "obman" / "train" / "mesh_hand" / f"{i:08d}.obj")
        lab = {k[len("train.label."):]: z[k][item] for k in z if k.startswith("train.label.") and not k.endswith(".dtype")}
        meta = {k[len("train.meta."):]: z[k][item] for k in z if k.startswith("train.meta.") and not k.endswith(".dtype")}
        assert str(meta["img_id"]) == f"{i:08d}", where
        # the augmentation from the object box (never the joints): obj_corners = R·(corners − centre)
        R = z_rotation_between(tr.obj_corners - E @ tr.t_b, lab["obj_corners"])
        rots.append(np.degrees(np.arctan2(R[1, 0], R[0, 0])))
        assert np.abs(lab["obj_corners"].astype(np.float64) @ R - (tr.obj_corners - E @ tr.t_b)).max() <= POSE_TOL, where
        assert np.abs(lab["obj_center"].astype(np.float64) @ R - E @ tr.t_b).max() <= POSE_TOL, where
        joints = lab["hand_joints_3d"].astype(np.float64) @ R
        err = np.abs(joints - tr.joints).max()
        stats["joints_max_err_m"] = max(stats.get("joints_max_err_m", 0.0), float(err))
        assert err <= JOINT_TOL, f"{where}: hand_joints_3d differ from our coords_3d (CV) by {err:.3g} m"
        assert np.abs(meta["mano_root"] - lab["hand_joints_3d"][0]).max() == 0, where
        assert np.abs(meta["rest_obj_corners"].astype(np.float64) - tr.rest_corners @ E).max() <= POSE_TOL, where
        assert np.allclose(meta["cam_intr"][:, :3], K256, atol=1e-4), where
        root = meta["mano_root"]
        check_rows(tr, _rows_back(lab["pc_hand"], lab["cls_hand"], sf, R, root, "hand"), f"{where} pc_hand", stats)
        check_rows(tr, _rows_back(lab["pc_obj"], lab["cls_obj"], sf, R, root, "obj"), f"{where} pc_obj", stats)
        scale = float(_npz(alignsdf_export / "data" / "obman" / "train" / "norm" / f"{i:08d}.npz")["scale"][0])
        sdf_norm = lab["pc_hand"][:, 3].astype(np.float64) * 2 / sf * scale
        assert ((lab["cls_hand"] == -1) == (np.abs(sdf_norm) > clamp + 1e-6)).mean() >= 0.999, where
    stats["aug_rotations_deg"] = [round(float(r), 1) for r in rots]
    assert any(abs(r) > 1 for r in rots), "no train item was rotated: the augmentation inversion went untested"
    for i in range(N_TEST):
        where = f"AlignSDF test/{i:08d}"
        tr = truths("test", i, alignsdf_export / "data" / "obman" / "test" / "mesh_hand" / f"{i:08d}.obj")
        assert str(z["test.meta.img_id"][i]) == f"data/obman/test/rgb/{i:08d}.jpg", where
        err = np.abs(z["test.meta.mano_root"][i][0].astype(np.float64) - tr.joints[0]).max()
        assert err <= JOINT_TOL, f"{where}: mano_root differs from our wrist (CV) by {err:.3g} m"
        assert np.abs(z["test.meta.obj_rest_corners"][i].astype(np.float64) - tr.rest_corners @ E).max() <= POSE_TOL
        assert np.allclose(z["test.meta.cam_intr"][i][:, :3], K256, atol=1e-4), where
        check_image(tr, z["test.input.img"][i], where)
        check_meshes(tr, alignsdf_export / "data" / "obman" / "test" / "mesh_hand" / f"{i:08d}.obj",
                     alignsdf_export / "data" / "obman" / "test" / "mesh_obj" / f"{i:08d}.obj", where, stats)
    _report("AlignSDF", stats)
