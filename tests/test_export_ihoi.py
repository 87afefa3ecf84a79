"""``obman-gen export --format ihoi`` on real renders: the cache, images, masks, object models and
per-model SDF samples ihoi (JudyYe/ihoi, CVPR 2022) reads, checked against our meta and an
independent signed distance; resume and determinism; and ihoi's own, unmodified dataset class
reading the export (opt-in):

    OBMAN_GEN_IHOI=/path/to/ihoi              git clone https://github.com/JudyYe/ihoi
    OBMAN_GEN_IHOI_PYTHON=/path/to/python     an interpreter with ihoi's data-path dependencies:
        torch, torchvision, pytorch3d (no PyPI wheel: build it from source, PYTORCH3D_FORCE_NO_CUDA=1
        on CPU), fvcore, iopath, chumpy (with numpy < 1.24), scipy, scikit-image, trimesh, opencv,
        matplotlib, imageio, IPython, Pillow, tqdm; tested with Python 3.11.7, torch 2.14.1,
        torchvision 0.29.1, pytorch3d 0.7.9, numpy 1.23.5, chumpy 0.70
    OBMAN_GEN_MANOPTH=/path/to/manopth        git clone https://github.com/hassony2/manopth (its
        setup.py imports chumpy, which fails on Python 3.11, so the checkout goes on sys.path);
        not needed where that interpreter imports manopth already

tested at ``TESTED_AT``. The export is copied (ihoi writes its mesh cache into ``DB.DIR``), the
dataset's own right hand model file is put where ihoi loads MANO (``externals/mano/MANO_RIGHT.pkl``
under the working directory), and tests/ihoi_check.py runs ``build_dataset(cfg, 'obman', 'sdf_img',
'train', is_train)`` in test and train mode on every sample; here, what it returns is compared
with our meta: ``hA``; ``cTh``/``hTo``/``nTh`` (their 12-vectors as matrices) with the closed-form
pose of our hand model; ihoi's own hand layer and its own ``extract_rt_pose`` on our meta; every SDF
row (``oSdf`` raw, ``hSdf`` in the hand frame, ``nSdf`` mapped back through ``nTh·hTo``) with the
rows of our npz; its object point clouds with our model surface; the image and mask with ours.
"""
from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from obman_gen.export.run import ExportError, export_sdf_dataset, record_path
from tiny_pipeline import render_shard0, shard_cfg

ROOT = Path(__file__).resolve().parents[1]
CHECK = Path(__file__).with_name("ihoi_check.py")
ENV_IHOI, ENV_PY, ENV_MANOPTH = "OBMAN_GEN_IHOI", "OBMAN_GEN_IHOI_PYTHON", "OBMAN_GEN_MANOPTH"
TESTED_AT = {"JudyYe/ihoi": "a58adb3cb276fa2549c414f999d58aa8ea1cbd94",
             "hassony2/manopth": "4f1dcad1201ff1bfca6e065a85f0e3456e1aa32b"}
CAMERA = ("render.width=256", "render.height=256", "render.min_hand_pixels=100", "render.min_obj_pixels=100")
POINTS = 2000  # SDF samples per object model (export --points)
E = np.diag([1.0, -1.0, -1.0])
E4 = np.diag([1.0, -1.0, -1.0, 1.0])
N_SAMPLES = 3

HAND_TOL = 1e-5  # m: the fitted canonical hand vs verts_3d; poses' translations
ROT_TOL = 1e-5  # rotation entries
SDF_TOL = 1e-4  # model units: our samples vs trimesh's signed distance
SDF_NEAR = 0.05  # model units: signs compared for points this near the surface
ROW_TOL = 2e-5  # model units: an ihoi SDF row mapped back vs our row
IMG_TOL = 3  # grey levels: JPEG decoders of two builds, and their bicubic resize

pytestmark = pytest.mark.slow


# ---------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def rendered(planned, tmp_path_factory) -> Path:
    """Three 256×256 samples (right hands, ObMan's camera)."""
    out = tmp_path_factory.mktemp("ihoi_render") / "ds"
    summary = render_shard0(shard_cfg(planned, out, n=N_SAMPLES, extra=CAMERA))
    assert summary.rendered == N_SAMPLES and not summary.failed
    return out


@pytest.fixture(scope="module")
def exported(rendered, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ihoi_export") / "ihoi"
    s = export_sdf_dataset(rendered, out, "ihoi", n_points=POINTS)
    assert (s.exported, s.resumed, s.left_out, s.failed) == (N_SAMPLES, 0, {}, []), s
    assert s.objects_written >= 1 and s.objects_resumed == 0
    return out


@pytest.fixture(scope="module")
def two_models(rendered, tmp_path_factory) -> Path:
    """The dataset with sample 2 showing a second model (a copy of sample 2's under another id), so
    that models are shared (samples 0, 1) and not (sample 2)."""
    from obman_gen.atomic import write_pickle
    from obman_gen.dataset.layout import sample_paths
    from obman_gen.dataset.writer import read_meta

    out = tmp_path_factory.mktemp("ihoi_two") / "ds"
    shutil.copytree(rendered, out)
    p = sample_paths(out, "train", 2)["meta"]
    m = read_meta(p)
    for i in (0, 1):
        assert read_meta(sample_paths(out, "train", i)["meta"])["sample_id"] == m["sample_id"]
    shutil.copytree(out / "objects" / m["class_id"] / m["sample_id"], out / "objects" / m["class_id"] / "copy-model")
    m["sample_id"] = "copy-model"
    write_pickle(p, m)
    return out


@pytest.fixture(scope="module")
def hand(rendered):
    from obman_gen.export.ihoi import load_right_hand

    return load_right_hand(rendered)


def _metas(root: Path, split: str = "train") -> dict[int, dict]:
    from obman_gen.dataset.layout import sample_paths
    from obman_gen.dataset.writer import read_meta

    return {i: read_meta(sample_paths(root, split, i)["meta"]) for i in range(N_SAMPLES)}


def _cache(out: Path, split: str = "train") -> dict:
    with open(out / "cache" / f"obman_{split}.pkl", "rb") as fh:  # a plain pickle, as ihoi reads it
        return pickle.load(fh)


def _closed_form_cTh(model, meta) -> np.ndarray:
    """E4 · [[R_g, J0 − R_g·J0 + hand_trans], [0, 1]]: the hand's global rotation about its root
    joint (zero shape) and its translation, by the LBS definition (not by a fit)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(np.asarray(meta["hand_pose"], np.float64)[:3]).as_matrix()
    J0 = model.rest_joints[0]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, J0 - R @ J0 + np.asarray(meta["hand_trans"], np.float64)
    return E4 @ T


def _apply(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


# ---------------------------------------------------------------------------------------- the export
def test_cache_holds_ihois_keys_types_and_our_poses(rendered, exported, hand):
    import torch

    from obman_gen.export.ihoi import canonical_hand

    c = _cache(exported)
    assert list(c) == ["index", "cad_index", "hA", "hTo", "cTh"]
    assert {len(v) for v in c.values()} == {N_SAMPLES}
    assert c["index"] == [f"{i:08d}" for i in range(N_SAMPLES)]
    assert (exported / "obman" / "train.txt").read_text().split() == c["index"]
    for i, m in _metas(rendered).items():
        assert c["cad_index"][i] == f"{m['class_id']}/{m['sample_id']}"
        hA, cTh, hTo = c["hA"][i], c["cTh"][i], c["hTo"][i]
        assert type(hA) is np.ndarray and hA.dtype == np.float32 and hA.shape == (45,)
        for t in (cTh, hTo):
            assert isinstance(t, torch.Tensor) and t.dtype == torch.float32 and t.shape == (4, 4)
        np.testing.assert_array_equal(hA, np.asarray(m["hand_pose"], np.float32)[3:])
        cTh, hTo = cTh.double().numpy(), hTo.double().numpy()
        # cTh carries the canonical hand (pose [0,0,0,hA], zero shape) onto verts_3d, OpenCV frame
        canon = canonical_hand(hand, hA)
        err = np.linalg.norm(_apply(cTh, canon) - np.asarray(m["verts_3d"], np.float64) @ E, axis=1).max()
        assert err < HAND_TOL, err
        np.testing.assert_allclose(cTh[:3, :3] @ cTh[:3, :3].T, np.eye(3), atol=ROT_TOL)
        assert np.linalg.det(cTh[:3, :3]) > 0 and np.array_equal(cTh[3], [0, 0, 0, 1])
        np.testing.assert_allclose(cTh, _closed_form_cTh(hand, m), atol=HAND_TOL)
        # hTo = inv(cTh)·cTo with cTo = E4·affine_transform (its scale kept)
        cTo = E4 @ np.asarray(m["affine_transform"], np.float64)
        np.testing.assert_allclose(cTh @ hTo, cTo, atol=HAND_TOL)
        s = np.linalg.norm(hTo[:3, :3], axis=1)
        np.testing.assert_allclose(s, float(m["obj_scale"]), rtol=1e-5)
        rec = json.loads(record_path(exported, "train", i).read_text())
        assert rec["fit_rms_m"] < 1e-6, rec["fit_rms_m"]


def test_images_masks_and_object_models(rendered, exported):
    import cv2
    import trimesh
    from PIL import Image

    from obman_gen.dataset.layout import sample_paths
    from obman_gen.loader.objects import ObjectStore

    store = ObjectStore(rendered / "objects")
    c = _cache(exported)
    for i, m in _metas(rendered).items():
        src = sample_paths(rendered, "train", i)
        assert (exported / "obman" / "train" / "rgb" / f"{i:08d}.jpg").read_bytes() == src["rgb"].read_bytes()
        mask = np.asarray(Image.open(exported / "obman" / "train" / "segms_plus" / f"{i:08d}.png"))
        ho = cv2.imread(str(src["segm"]), cv2.IMREAD_COLOR)[..., 0]  # channel 0 = HO (docs)
        assert mask.shape == (256, 256, 3) and mask.dtype == np.uint8
        np.testing.assert_array_equal(mask[..., 0], np.where(ho == 100, 255, 0))
        np.testing.assert_array_equal(mask[..., 2], np.where(np.isin(ho, (22, 24)), 255, 0))
        assert not mask[..., 1].any() and (mask[..., 0] > 0).sum() >= 100
        v, f = store.mesh(m["class_id"], m["sample_id"], i)
        obj = exported / "obmanboj" / m["class_id"] / m["sample_id"] / "models" / "model_normalized.obj"
        t = trimesh.load(obj, process=False)  # as ihoi's mesh_utils.load_mesh reads it
        np.testing.assert_allclose(t.vertices, v, atol=1e-6)
        np.testing.assert_array_equal(t.faces, f)
    # one SDF file per model, none for a model no sample shows
    files = sorted(p.relative_to(exported / "mesh_sdf" / "SdfSamples" / "obman" / "all").as_posix()
                   for p in (exported / "mesh_sdf").rglob("*.npz"))
    assert files == sorted({f"{cad}.npz" for cad in c["cad_index"]})


def test_object_sdf_is_the_signed_distance_in_model_units(rendered, exported):
    """Each model's samples: DeepSDF's layout (pos sdf > 0, neg sdf <= 0, POINTS rows in all, in
    model_normalized coordinates), with trimesh's signed distance (positive inside there, so
    negated) to the model within 1e-4 model units: in sign and value near the surface, in
    magnitude everywhere; the draws are the model's own seed stream, the same for every sample."""
    import trimesh

    from obman_gen.dataset.card import read_card
    from obman_gen.export.ihoi import object_rng, object_sdf
    from obman_gen.loader.objects import ObjectStore

    store = ObjectStore(rendered / "objects")
    seed = int(read_card(rendered).get("base_seed", 0))
    for cad in sorted(set(_cache(exported)["cad_index"])):
        class_id, sample_id = cad.split("/")
        z = np.load(exported / "mesh_sdf" / "SdfSamples" / "obman" / "all" / f"{cad}.npz", allow_pickle=False)
        assert sorted(z.files) == ["neg", "pos"]
        pos, neg = z["pos"], z["neg"]
        assert pos.dtype == neg.dtype == np.float32 and pos.shape[1] == neg.shape[1] == 4
        assert len(pos) + len(neg) == POINTS and len(pos) and len(neg)
        assert (pos[:, 3] > 0).all() and (neg[:, 3] <= 0).all()
        v, f = store.mesh(class_id, sample_id, 0)
        rows = np.concatenate([pos, neg])
        assert np.abs(rows[:, :3]).max() <= 1.0 + 1e-6  # DeepSDF's cube [-1, 1]^3, model units
        assert np.abs(v).max() < 1.0  # model_normalized: ~unit sized, so the near samples hug it
        mesh = trimesh.Trimesh(np.asarray(v, np.float64), f, process=False)
        theirs = -trimesh.proximity.signed_distance(mesh, rows[:, :3].astype(np.float64))
        ours = rows[:, 3].astype(np.float64)
        near = np.abs(theirs) < SDF_NEAR
        assert near.mean() > 0.5
        np.testing.assert_allclose(ours[near], theirs[near], atol=SDF_TOL)
        np.testing.assert_allclose(np.abs(ours), np.abs(theirs), atol=SDF_TOL)
        mine = object_sdf(v, f, object_rng(seed, cad), POINTS)
        np.testing.assert_array_equal(mine["pos"], pos)
        np.testing.assert_array_equal(mine["neg"], neg)


def test_fit_with_another_shape_is_the_least_squares_one(rendered, tmp_path, hand):
    """A hand of another shape (verts_3d posed with nonzero betas; left hands are left out): the
    canonical zero-shape hand no longer fits exactly, and cTh is the least-squares rigid fit
    (residual and rotation those of an independent Kabsch, scipy's align_vectors), which any other
    rotation or translation fits worse."""
    from scipy.spatial.transform import Rotation

    from obman_gen.atomic import write_pickle
    from obman_gen.dataset.layout import sample_paths
    from obman_gen.dataset.writer import read_meta
    from obman_gen.export.ihoi import canonical_hand

    other = tmp_path / "shaped"
    shutil.copytree(rendered, other)
    m = read_meta(sample_paths(other, "train", 1)["meta"])
    betas = np.random.default_rng(3).normal(0.0, 1.0, (1, 10))
    m["verts_3d"] = hand.forward(pose=np.asarray(m["hand_pose"], np.float64)[None], betas=betas,
                                 trans=np.asarray(m["hand_trans"], np.float64)[None]).verts[0].astype(np.float32)
    write_pickle(sample_paths(other, "train", 1)["meta"], m)
    left = read_meta(sample_paths(other, "train", 2)["meta"])
    left["side"] = "left"
    write_pickle(sample_paths(other, "train", 2)["meta"], left)

    s = export_sdf_dataset(other, tmp_path / "out", "ihoi", n_points=POINTS)
    assert s.exported == 2 and s.left_out == {"left hand (the reader models right hands only)": 1}
    c = _cache(tmp_path / "out")
    assert c["index"] == ["00000000", "00000001"]
    cTh = c["cTh"][1].double().numpy()
    src = canonical_hand(hand, c["hA"][1])
    dst = np.asarray(m["verts_3d"], np.float64) @ E
    rms = lambda T: float(np.sqrt(np.mean(np.sum((_apply(T, src) - dst) ** 2, axis=1))))  # noqa: E731
    R, _ = Rotation.align_vectors(dst - dst.mean(0), src - src.mean(0))
    K = np.eye(4)
    K[:3, :3] = R.as_matrix()
    K[:3, 3] = dst.mean(0) - K[:3, :3] @ src.mean(0)
    assert rms(K) > 1e-3  # another shape: millimetres off
    np.testing.assert_allclose(cTh[:3, :3], K[:3, :3], atol=ROT_TOL)
    np.testing.assert_allclose(cTh[:3, 3], K[:3, 3], atol=HAND_TOL)
    assert abs(rms(cTh) - rms(K)) < 1e-7
    rec = json.loads(record_path(tmp_path / "out", "train", 1).read_text())
    assert abs(rec["fit_rms_m"] - rms(K)) < 1e-7
    for axis in np.eye(3):
        for step in (1e-3, -1e-3):
            T = cTh.copy()
            T[:3, :3] = Rotation.from_rotvec(step * axis).as_matrix() @ T[:3, :3]
            assert rms(T) > rms(cTh)
            T = cTh.copy()
            T[:3, 3] += step * axis
            assert rms(T) > rms(cTh)


def test_export_resumes_and_is_deterministic(two_models, tmp_path):
    """Two models, one shown by two samples: one SDF file each, from each model's own seed stream.
    A rerun after a kill (a record, a model's SDF file and the cache gone, ihoi's mesh cache left)
    writes only those, the same bytes, and drops ihoi's stale mesh cache; jobs=2 writes the serial
    export's files; other options are refused."""
    first = tmp_path / "first"
    s = export_sdf_dataset(two_models, first, "ihoi", n_points=POINTS)
    assert (s.exported, s.objects_written, s.objects_resumed) == (N_SAMPLES, 2, 0)
    c = _cache(first)
    cads = sorted(set(c["cad_index"]))
    assert len(cads) == 2 and c["cad_index"][0] == c["cad_index"][1] != c["cad_index"][2]
    sdf = {cad: first / "mesh_sdf" / "SdfSamples" / "obman" / "all" / f"{cad}.npz" for cad in cads}
    assert sdf[cads[0]].read_bytes() != sdf[cads[1]].read_bytes()  # same geometry, own draws
    out = tmp_path / "r"
    shutil.copytree(first, out)
    record_path(out, "train", 1).unlink()
    (out / sdf[c["cad_index"][2]].relative_to(first)).unlink()
    (out / "cache" / "obman_train.pkl").unlink()
    (out / "cache" / "obman_train_mesh.pkl").write_bytes(b"stale")  # as ihoi leaves it
    again = export_sdf_dataset(two_models, out, "ihoi", n_points=POINTS)
    assert (again.exported, again.resumed, again.objects_written, again.objects_resumed) == (1, 2, 1, 1)
    assert not (out / "cache" / "obman_train_mesh.pkl").exists()  # ihoi rebuilds it from obmanboj/
    two = tmp_path / "two"
    s = export_sdf_dataset(two_models, two, "ihoi", n_points=POINTS, jobs=2)
    assert (s.exported, s.objects_written, s.failed) == (N_SAMPLES, 2, [])
    files = [p.relative_to(first) for p in first.rglob("*") if p.is_file() and ".export" not in p.parts]
    assert len(files) == 2 * N_SAMPLES + 2 * 2 + 2  # image and mask per sample; OBJ and SDF per model; cache, list
    for tree in (out, two):
        assert sorted(p.relative_to(tree) for p in tree.rglob("*") if p.is_file() and ".export" not in p.parts) \
            == sorted(files)
        for rel in files:
            assert (tree / rel).read_bytes() == (first / rel).read_bytes(), (tree, rel)
    with pytest.raises(ExportError, match="another --out"):
        export_sdf_dataset(two_models, out, "ihoi", n_points=POINTS + 1)


def test_without_torch_the_export_says_so_in_one_line(rendered, tmp_path, capsys, monkeypatch):
    from obman_gen import extras
    from obman_gen.cli import main

    monkeypatch.setattr(extras, "_found", lambda module: module != "torch")
    rc = main(["export", str(rendered), "--format", "ihoi", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "export --format ihoi needs torch" in err[0], err
    assert not (tmp_path / "x").exists()


# ---------------------------------------------------------------------------------------- ihoi itself
def _ihoi() -> tuple[Path, str, str]:
    """(ihoi checkout, its interpreter, a manopth checkout or ''), or a skip saying how to get them."""
    from consumers import consumer_checkout, consumer_python

    how_py = (f"{ENV_PY}: a Python with ihoi's data-path dependencies (torch, torchvision, pytorch3d, fvcore, "
              "iopath, chumpy with numpy<1.24, scipy, scikit-image, trimesh, opencv, matplotlib, imageio, IPython)")
    path = consumer_checkout(ENV_IHOI, "JudyYe/ihoi", "datasets/sdf_img.py", TESTED_AT["JudyYe/ihoi"],
                             f", and {how_py}, to run its dataset class on our export")
    py = consumer_python(ENV_PY, how_py)
    manopth = os.environ.get(ENV_MANOPTH, "")
    if manopth:
        if not (Path(manopth) / "manopth" / "manolayer.py").is_file():
            pytest.fail(f"{ENV_MANOPTH}={manopth}: no manopth/manolayer.py there")
    elif subprocess.run([py, "-c", "import manopth.manolayer"], capture_output=True).returncode:
        pytest.skip(f"{py} cannot import manopth and {ENV_MANOPTH} is not set: point it at a checkout of "
                    f"github.com/hassony2/manopth (tested at {TESTED_AT['hassony2/manopth'][:12]})")
    return path, py, manopth


@pytest.fixture(scope="module")
def ihoi_consumer():
    """Module scope and first in the test's arguments, so that it skips before anything is rendered."""
    return _ihoi()


@pytest.fixture(scope="module")
def ihoi_run(ihoi_consumer, rendered, exported, tmp_path_factory) -> dict[str, np.ndarray]:
    from obman_gen.dataset.layout import HAND_MODEL_DIR, hand_model_file

    path, py, manopth = ihoi_consumer
    tmp = tmp_path_factory.mktemp("ihoi_run")
    db = tmp / "db"
    shutil.copytree(exported, db, ignore=shutil.ignore_patterns(".export"))
    run = tmp / "cwd"
    (run / "externals" / "mano").mkdir(parents=True)
    shutil.copyfile(hand_model_file(rendered / HAND_MODEL_DIR, "right"), run / "externals" / "mano" / "MANO_RIGHT.pkl")
    metas = _metas(rendered)
    np.savez(tmp / "meta.npz", index=np.array([f"{i:08d}" for i in metas]),
             pca_pose=np.stack([np.asarray(m["pca_pose"], np.float32) for m in metas.values()]),
             verts_3d=np.stack([np.asarray(m["verts_3d"], np.float32) for m in metas.values()]),
             affine_transform=np.stack([np.asarray(m["affine_transform"], np.float32) for m in metas.values()]))
    cmd = [py, str(CHECK), "--ihoi", str(path), "--db", str(db), "--split", "train", "--meta", str(tmp / "meta.npz"),
           "--out", str(tmp / "out.npz"), "--num-points", str(POINTS), "--passes", "2"]
    if manopth:
        cmd += ["--manopth", manopth]
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    proc = subprocess.run(cmd, cwd=run, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-6000:]
    print(proc.stdout.strip().splitlines()[-1])
    with np.load(tmp / "out.npz", allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _nTh(hand, hA: np.ndarray, r: float) -> np.ndarray:
    """ihoi's get_nTh: (x − (J_index_MCP + (0, −0.08, 0))) / r in the hand frame, from our model."""
    pose = np.concatenate([np.zeros(3), np.asarray(hA, np.float64)])[None]
    centre = hand.forward(pose=pose).keypoints[0, 5] + np.array([0.0, -0.08, 0.0])
    T = np.eye(4)
    T[:3, :3] /= r
    T[:3, 3] = -centre / r
    return T


def test_ihois_dataset_class_reads_our_export(ihoi_consumer, ihoi_run, rendered, exported, hand):
    from PIL import Image

    from obman_gen.dataset.layout import sample_paths
    from obman_gen.geometry.distance import unsigned_distance
    from obman_gen.loader.objects import ObjectStore

    z = ihoi_run
    radius, jit_art, num_points = (float(x) for x in z["info_cfg"])
    num_points = int(num_points)
    assert bool(z["info_mesh_cache"])  # ihoi built its mesh cache from obmanboj/ itself
    metas = _metas(rendered)
    store = ObjectStore(rendered / "objects")
    # the cache as ihoi loaded it, and ihoi's own hand layer and pose extraction on our meta
    assert [str(x) for x in z["cache_index"]] == [f"{i:08d}" for i in metas]
    for i, m in metas.items():
        hA = np.asarray(m["hand_pose"], np.float64)[3:]
        pose = np.concatenate([np.zeros(3), hA])[None]
        ours = hand.forward(pose=pose)
        np.testing.assert_allclose(z["hand_verts"][i], ours.verts[0], atol=HAND_TOL)  # manopth on our file
        np.testing.assert_allclose(z["hand_joints"][i], ours.keypoints[0], atol=HAND_TOL)
        np.testing.assert_allclose(z["rt_hA"][i], hA, atol=1e-5)  # pca_to_pose(pca_pose) − hands_mean
        np.testing.assert_allclose(z["rt_cTh"][i], z["cache_cTh"][i], atol=HAND_TOL)  # their fit = ours
        np.testing.assert_allclose(z["rt_cTo"][i], E4 @ np.asarray(m["affine_transform"], np.float64), atol=1e-6)
    for mode in ("eval_", "train_"):
        n_items = len(z[f"{mode}index"])
        assert n_items == (1 if mode == "eval_" else 2) * N_SAMPLES
        for key, shape in (("oSdf", (2 * num_points, 4)), ("hSdf", (2 * num_points, 4)), ("nSdf", (2 * num_points, 4)),
                           ("oObj", (2 * num_points, 6)), ("hObj", (2 * num_points, 6)), ("nObj", (num_points, 6)),
                           ("hA", (45,)), ("nTh", (12,)), ("hTo", (12,)), ("cTh", (12,)), ("image", (3, 224, 224)),
                           ("obj_mask", (1, 224, 224)), ("cam_f", (2,)), ("cam_p", (2,)), ("bbox", (4,))):
            assert z[f"{mode}{key}"].shape == (n_items,) + shape, (mode, key, z[f"{mode}{key}"].shape)
        for j in range(n_items):
            i = j % N_SAMPLES
            m = metas[i]
            assert str(z[f"{mode}index"][j]) == f"{i:08d}" and int(z[f"{mode}indices"][j]) == i
            cad = f"{m['class_id']}/{m['sample_id']}"
            hA = np.asarray(m["hand_pose"], np.float64)[3:]
            got_hA = z[f"{mode}hA"][j]
            if mode == "eval_":
                np.testing.assert_array_equal(got_hA, np.asarray(m["hand_pose"], np.float32)[3:])
            else:  # their articulation jitter, U(±JIT_ART)
                assert np.abs(got_hA - hA).max() <= jit_art + 1e-6
            cTh = _closed_form_cTh(hand, m)
            hTo = np.linalg.inv(cTh) @ E4 @ np.asarray(m["affine_transform"], np.float64)
            nTh = _nTh(hand, hA, radius)  # from the unjittered hA, as ihoi computes it
            np.testing.assert_allclose(z[f"{mode}cTh_mat"][j], cTh, atol=HAND_TOL)
            np.testing.assert_allclose(z[f"{mode}hTo_mat"][j], hTo, atol=HAND_TOL)
            np.testing.assert_allclose(z[f"{mode}nTh_mat"][j], nTh, atol=HAND_TOL / radius)
            # SDF rows: oSdf are our rows (pos then neg); hSdf/nSdf are them in the hand/normalised frame
            npz = np.load(exported / "mesh_sdf" / "SdfSamples" / "obman" / "all" / f"{cad}.npz")
            for name, ours_rows, rows in (("pos", npz["pos"], slice(0, num_points)),
                                          ("neg", npz["neg"], slice(num_points, None))):
                o = z[f"{mode}oSdf"][j][rows]
                _assert_rows_of(o, ours_rows, 0.0, f"{mode}{j} oSdf {name}")
                s_h = float(np.linalg.norm(hTo[:3, :3], axis=1)[0])
                h = z[f"{mode}hSdf"][j][rows]
                np.testing.assert_allclose(h[:, :3], _apply(hTo, o[:, :3].astype(np.float64)), atol=HAND_TOL)
                np.testing.assert_allclose(h[:, 3], o[:, 3] * s_h, atol=1e-6)
                # nSdf: their draws among the rows inside the unit cube, mapped back through nTh·hTo
                nT = nTh @ hTo
                n = z[f"{mode}nSdf"][j][rows].astype(np.float64)
                assert np.abs(n[:, :3]).max() < 1.0
                back = np.c_[_apply(np.linalg.inv(nT), n[:, :3]), n[:, 3] / np.linalg.norm(nT[:3, :3], axis=1)[0]]
                _assert_rows_of(back, ours_rows, ROW_TOL, f"{mode}{j} nSdf {name}")
            # point clouds: on our model's surface, and carried by hTo and nTh
            v, f = store.mesh(m["class_id"], m["sample_id"], i)
            o = z[f"{mode}oObj"][j][:, :3].astype(np.float64)
            assert unsigned_distance(o, v, f).max() < 1e-5
            np.testing.assert_allclose(z[f"{mode}hObj"][j][:, :3], _apply(hTo, o), atol=HAND_TOL)
            nObj = z[f"{mode}nObj"][j][:, :3].astype(np.float64)
            assert np.abs(nObj).max() < 1.0
            assert unsigned_distance(_apply(np.linalg.inv(nTh @ hTo), nObj), v, f).max() < 1e-4
            if mode == "eval_":  # no bbox jitter: the whole 256² image at 224², ObMan's camera in NDC
                np.testing.assert_allclose(z[f"{mode}bbox"][j], [0, 0, 256, 256])
                np.testing.assert_allclose(z[f"{mode}cam_f"][j], [3.75, 3.75], atol=1e-6)
                np.testing.assert_allclose(z[f"{mode}cam_p"][j], [0, 0], atol=1e-6)
                src = sample_paths(rendered, "train", i)
                rgb = np.asarray(Image.open(src["rgb"]).convert("RGB").resize((224, 224)), np.float64)
                img = (z[f"{mode}image"][j].transpose(1, 2, 0).astype(np.float64) + 1) / 2 * 255
                assert np.abs(img - rgb).max() <= IMG_TOL, np.abs(img - rgb).max()
                seg = np.asarray(Image.open(src["segm"]).convert("RGB"))[..., 2]  # HO (PIL order O, H, HO)
                want = np.asarray(Image.fromarray(np.where(seg == 100, 255, 0).astype(np.uint8)).resize((224, 224))) > 0
                got = z[f"{mode}obj_mask"][j][0] > 0
                assert (got == want).mean() > 0.999 and got.sum() > 50


def _assert_rows_of(rows: np.ndarray, table: np.ndarray, tol: float, what: str) -> None:
    """Every row (x, y, z, sdf) is a row of ``table`` to ``tol`` (model units)."""
    from scipy.spatial import cKDTree

    d, k = cKDTree(table[:, :3].astype(np.float64)).query(rows[:, :3].astype(np.float64))
    assert d.max() <= tol + 1e-7, (what, d.max())
    np.testing.assert_allclose(rows[:, 3], table[k, 3], atol=tol + 1e-7, err_msg=what)
