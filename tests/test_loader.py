"""The dataset loader (obman_gen.loader) on fabricated ObMan-layout datasets: ours (written by
obman_gen's writer, all extras) and the original generator's way (Python 2 pickles, no EXR)."""
from __future__ import annotations

import functools
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from obman_gen.loader import ObManDataset, ObManSampleError, collate_obman
from obman_gen.dataset.fabricate import box_mesh, fabricate_dataset
from obman_gen.loader.io import read_exr_channel

TRAIN_IDS = [0, 1, 2, 4, 5]  # a gap at 3, as the original generator left after rejections
ORIGINAL = (1, 5)
OURS = 0
HAND_KEYS = {"joints2d", "joints3d", "joints3d_cv", "verts3d", "verts3d_cv", "hand_pose", "pca_pose",
             "shape", "side", "hand_mask"}
OBJ_KEYS = {"obj_points", "obj_points_cv", "affine_transform", "obj_scale", "class_id", "sample_id", "obj_mask"}
COMMON = {"image", "segm", "depth", "K", "index"}


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory) -> tuple[Path, dict]:
    root = tmp_path_factory.mktemp("loader") / "ds"  # no 'rgb'/'jpg' in the path (obman_train's replace)
    truth = fabricate_dataset(root, "train", TRAIN_IDS, size=256, original_ids=ORIGINAL)
    fabricate_dataset(root, "val", range(3), size=128, seed=1)
    fabricate_dataset(root, "test", range(2), size=64, seed=2)
    meta = root / "train" / "meta"
    (meta / ".00000003.pkl.abc123.pkl.tmp").write_bytes(b"half-written")  # the writer's temporary name
    (meta / "notes.txt").write_text("not a sample")
    return root, truth


@pytest.fixture(scope="module")
def shapenet_dataset(tmp_path_factory) -> tuple[Path, Path, dict]:
    base = tmp_path_factory.mktemp("shapenet")
    truth = fabricate_dataset(base / "ds", "test", range(2), original_ids=(0, 1), shapenet_root=base / "ShapeNetCore.v2")
    return base / "ds", base / "ShapeNetCore.v2", truth


def _copy(root: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(root, dst)
    return dst


def _project(K: torch.Tensor, X_cv: torch.Tensor) -> torch.Tensor:
    uv = X_cv.double() @ K.double().T
    return uv[:, :2] / uv[:, 2:]


# ---------------------------------------------------------------------------- index
def test_index_lengths_gaps_and_stray_files(dataset_root):
    root, _ = dataset_root
    ds = ObManDataset(root, "train")
    assert len(ds) == len(TRAIN_IDS) and ds.ids.tolist() == TRAIN_IDS
    assert ds.has_exr.tolist() == [i not in ORIGINAL for i in TRAIN_IDS]
    assert len(ObManDataset(root, "val", preload_meta=False)) == 3
    assert [ds[k]["index"] for k in range(len(ds))] == TRAIN_IDS
    with pytest.raises(IndexError):
        ds[len(ds)]
    with pytest.raises(FileNotFoundError):
        ObManDataset(root, "extra")


def test_lazy_and_preloaded_meta_agree(dataset_root):
    root, _ = dataset_root
    a, b = ObManDataset(root, "train"), ObManDataset(root, "train", preload_meta=False)
    for k in range(len(a)):
        sa, sb = a[k], b[k]
        for key, v in sa.items():
            if isinstance(v, torch.Tensor):
                torch.testing.assert_close(v, sb[key], rtol=0, atol=0, equal_nan=True, msg=key)
            else:
                assert v == sb[key], key


# ---------------------------------------------------------------------------- keys per mode
@pytest.mark.parametrize("mode", ["all", "hand", "obj"])
def test_keys_shapes_dtypes(dataset_root, mode):
    root, truth = dataset_root
    ds = ObManDataset(root, "train", mode=mode, n_obj_points=100)
    for k in (TRAIN_IDS.index(OURS), TRAIN_IDS.index(ORIGINAL[0])):
        s = ds[k]
        want = COMMON | (HAND_KEYS if mode != "obj" else set()) | (OBJ_KEYS if mode != "hand" else set())
        want |= {"grasp_quality", "grasp_epsilon", "grasp_volume"} if mode == "all" else set()
        assert set(s) == want
        assert s["image"].shape == (3, 256, 256) and s["image"].dtype == torch.float32
        assert 0.0 <= s["image"].min() and s["image"].max() <= 1.0
        assert s["segm"].shape == (256, 256) and s["segm"].dtype == torch.int64
        assert s["depth"].shape == (256, 256) and s["depth"].dtype == torch.float32
        assert s["K"].shape == (3, 3)
        channel = {"all": "HO", "hand": "H", "obj": "O"}[mode]
        labels = truth[s["index"]]["views"][channel].labels
        assert np.array_equal(s["segm"].numpy(), labels)
        if mode != "obj":
            assert s["joints2d"].shape == (21, 2) and s["joints3d"].shape == (21, 3)
            assert s["verts3d"].shape == (778, 3) and s["hand_pose"].shape == (48,)
            assert s["pca_pose"].shape == (45,) and s["shape"].shape == (10,) and s["side"] == "right"
            assert s["hand_mask"].dtype == torch.bool
            assert np.array_equal(s["hand_mask"].numpy(), np.isin(labels, (22, 24)))
            # The camera-frame joints project with K onto the truth's 2-D keypoints.
            uv = _project(s["K"], s["joints3d_cv"]).numpy()
            assert np.abs(uv - np.asarray(truth[s["index"]]["meta"]["coords_2d"], np.float64)).max() < 1e-3
        if mode != "hand":
            assert s["obj_points"].shape == (100, 3) and s["affine_transform"].shape == (4, 4)
            assert s["obj_scale"].shape == () and isinstance(s["class_id"], str)
            assert np.array_equal(s["obj_mask"].numpy(), labels == 100)


def test_original_sample_defaults(dataset_root):
    """Python 2 pickle, float64 lists, no cam_intr / shape-free extras / grasp metrics / EXR."""
    root, truth = dataset_root
    s = ObManDataset(root, "train")[TRAIN_IDS.index(ORIGINAL[0])]
    assert torch.equal(s["K"], torch.tensor([[480.0, 0, 128], [0, 480, 128], [0, 0, 1]]))
    assert torch.isnan(s["grasp_quality"]) and torch.equal(s["shape"], torch.zeros(10))
    m = truth[ORIGINAL[0]]["meta"]
    assert np.allclose(s["joints3d"].numpy(), np.asarray(m["coords_3d"], np.float32))
    assert np.allclose(s["joints2d"].numpy(), np.asarray(m["coords_2d"], np.float32))
    assert s["class_id"] == m["class_id"] and isinstance(s["sample_id"], str)
    assert abs(float(s["obj_scale"]) - float(m["obj_scale"])) < 1e-6
    assert (_project(s["K"], s["joints3d_cv"]) - s["joints2d"].double()).abs().max() < 1e-3


# ---------------------------------------------------------------------------- depth
@pytest.mark.parametrize("mode,view,prefix", [("all", "HO", ""), ("hand", "H", "hand_"), ("obj", "O", "obj_")])
def test_depth_png_decodes_to_exr_within_quantisation(dataset_root, mode, view, prefix):
    root, truth = dataset_root
    exr = ObManDataset(root, "train", mode=mode)
    png = ObManDataset(root, "train", mode=mode, use_exr_depth=False)
    k = TRAIN_IDS.index(OURS)
    d_exr, d_png = exr[k]["depth"].numpy(), png[k]["depth"].numpy()
    ref = read_exr_channel(root / "train" / "depth_exr" / f"{OURS:08d}.exr", view, OURS)
    assert np.array_equal(d_exr, ref)
    true = truth[OURS]["views"][view].depth
    assert np.array_equal(d_exr > 0, np.isfinite(true)) and np.array_equal(d_png > 0, d_exr > 0)
    assert np.allclose(d_exr[d_exr > 0], true[np.isfinite(true)], atol=1e-6)
    m = truth[OURS]["meta"]
    step = abs(m[f"{prefix}depth_min"] - m[f"{prefix}depth_max"]) / 254
    assert np.abs(d_png - d_exr).max() <= 0.51 * step + 1e-6
    # The original-style sample (no EXR) decodes its PNG in metres too.
    o = ORIGINAL[0]
    d_o = exr[TRAIN_IDS.index(o)]["depth"].numpy()
    t_o = truth[o]["views"][view].depth
    assert np.abs(d_o[d_o > 0] - t_o[np.isfinite(t_o)]).max() < 0.51 * np.ptp(t_o[np.isfinite(t_o)]) / 254 + 1e-6


# ---------------------------------------------------------------------------- objects
def _on_box(points_model: np.ndarray) -> np.ndarray:
    """Distance (model units) of points from the box surface."""
    v, _ = box_mesh()
    half = v.max(0)
    q = np.abs(points_model) - half
    return np.abs(np.where((q <= 1e-9).all(1), q.max(1), np.linalg.norm(np.maximum(q, 0), axis=1)))


@pytest.mark.parametrize("k", [TRAIN_IDS.index(OURS), TRAIN_IDS.index(ORIGINAL[0])])
def test_object_points_land_where_affine_puts_them(dataset_root, k):
    root, truth = dataset_root
    ds = ObManDataset(root, "train", n_obj_points=500, return_obj_mesh=True)
    s = ds[k]
    A = truth[s["index"]]["geom"]["affine_transform"]
    assert np.allclose(s["affine_transform"].numpy(), A, atol=1e-6)
    back = (s["obj_points"].double().numpy() - A[:3, 3]) @ np.linalg.inv(A[:3, :3]).T
    assert _on_box(back).max() < 1e-4  # raw normalised points, moved by A only (no extra obj_scale)
    v, f = box_mesh()
    assert np.allclose(s["obj_verts"].numpy(), v @ A[:3, :3].T + A[:3, 3], atol=1e-5)
    assert torch.equal(s["obj_faces"], torch.from_numpy(f))
    # The camera-frame points project with K onto the object's pixels of the truth's O view (or, along
    # the silhouette, onto a pixel next to one whose centre the box covers).
    uv = np.floor(_project(s["K"], s["obj_points_cv"]).numpy()).astype(int)
    o_mask = cv2.dilate((truth[s["index"]]["views"]["O"].labels == 100).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    inside = (uv >= 0).all(1) & (uv[:, 0] < o_mask.shape[1]) & (uv[:, 1] < o_mask.shape[0])
    assert inside.mean() > 0.9 and o_mask[uv[inside, 1], uv[inside, 0]].mean() > 0.99
    # Deterministic per (seed, epoch, sample); another epoch or seed draws other points.
    assert torch.equal(ds[k]["obj_points"], s["obj_points"])
    ds.set_epoch(1)
    assert not torch.equal(ds[k]["obj_points"], s["obj_points"])
    assert not torch.equal(ObManDataset(root, "train", n_obj_points=500, seed=7)[k]["obj_points"], s["obj_points"])


def test_objects_from_shapenet_root(shapenet_dataset):
    root, shapenet, truth = shapenet_dataset
    assert not (root / "objects").exists()
    with pytest.raises(FileNotFoundError, match="shapenet_root"):
        ObManDataset(root, "test")
    assert len(ObManDataset(root, "test", mode="hand")) == 2  # hand mode needs no objects
    ds = ObManDataset(root, "test", shapenet_root=shapenet, return_obj_mesh=True)
    for k in range(2):
        s = ds[k]
        A = truth[s["index"]]["geom"]["affine_transform"]
        back = (s["obj_points"].double().numpy() - A[:3, 3]) @ np.linalg.inv(A[:3, :3]).T
        assert _on_box(back).max() < 1e-4
        assert s["obj_verts"].shape == (8, 3) and s["obj_faces"].shape == (12, 3)  # read from the .obj


# ---------------------------------------------------------------------------- crops
def test_warp_follows_the_edge_pixel_convention():
    """A source pixel (i, j) covers [i, i+1) × [j, j+1); after a crop it must cover M·that square."""
    from obman_gen.loader import transforms as T

    src = np.zeros((32, 32), np.float32)
    src[11, 7] = 1.0  # row 11, column 7: centre (7.5, 11.5)
    M = T.crop_matrix(np.array([10.0, 12.0]), 8.0, (32, 32))  # 4× zoom
    out = T.warp(src, M, (32, 32), nearest=True)
    ys, xs = np.nonzero(out)
    lo = T.transform_points(M, np.array([[7.0, 11.0]]))[0]
    assert (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1) == (lo[0], lo[1], lo[0] + 4, lo[1] + 4)
    lin = T.warp(src, M, (32, 32))
    yy, xx = np.mgrid[:32, :32] + 0.5
    centroid = np.array([(lin * xx).sum(), (lin * yy).sum()]) / lin.sum()
    assert np.allclose(centroid, T.transform_points(M, np.array([[7.5, 11.5]]))[0], atol=1e-3)


@pytest.mark.parametrize("crop,size", [("hand", 128), ("object", 96), ("none", 128), ("hand", (96, 160))])
def test_crop_resize_keeps_joints2d_and_K_consistent(dataset_root, crop, size):
    root, truth = dataset_root
    ds = ObManDataset(root, "train", crop=crop, image_size=size)
    hw = (size, size) if isinstance(size, int) else size
    for k in range(len(ds)):
        s = ds[k]
        assert s["image"].shape == (3, *hw) and s["segm"].shape == hw and s["depth"].shape == hw
        assert (_project(s["K"], s["joints3d_cv"]) - s["joints2d"].double()).abs().max() < 2e-3
    if crop == "object":  # the object's bbox is centred and 1/2.2 of the side
        ys, xs = np.nonzero(ObManDataset(root, "train", mode="obj", crop=crop, image_size=size)[0]["obj_mask"].numpy())
        assert abs((xs.min() + xs.max() + 1) / 2 - size / 2) <= 1.0
        assert abs(max(xs.max() - xs.min(), ys.max() - ys.min()) + 1 - size / 2.2) <= 1.5
        # Labels moved with the annotations: output pixel q shows source pixel floor(M⁻¹(q + ½)).
        src = truth[s["index"]]["views"]["HO"].labels
        Minv = np.linalg.inv(s["K"].double().numpy() @ np.linalg.inv(truth[s["index"]]["geom"]["K"]))  # K' = M·K
        yy, xx = np.mgrid[:hw[0], :hw[1]] + 0.5
        p = np.floor(np.stack([xx, yy], -1).reshape(-1, 2) @ Minv[:2, :2].T + Minv[:2, 2])
        ok = (p >= 0).all(1) & (p[:, 0] < 256) & (p[:, 1] < 256)
        want = np.zeros(hw[0] * hw[1], np.uint8)
        want[ok] = src[p[ok, 1].astype(int), p[ok, 0].astype(int)]
        assert (want == s["segm"].numpy().reshape(-1)).mean() > 0.995


def test_augmentation_is_consistent_and_deterministic(dataset_root):
    root, _ = dataset_root
    ds = ObManDataset(root, "train", crop="hand", image_size=128, augment=True, seed=3)
    plain = ObManDataset(root, "train", crop="hand", image_size=128)
    for k in range(len(ds)):
        s = ds[k]
        assert (_project(s["K"], s["joints3d_cv"]) - s["joints2d"].double()).abs().max() < 2e-3
        assert torch.equal(ds[k]["image"], s["image"]) and torch.equal(ds[k]["K"], s["K"])
        assert not torch.equal(plain[k]["K"], s["K"]) and not torch.equal(plain[k]["image"], s["image"])
        assert torch.equal(s["joints3d"], plain[k]["joints3d"])  # rotation-free: 3-D untouched
    full = ObManDataset(root, "train", augment=True)[0]  # crop none: jittered full frame, same size
    assert full["image"].shape == (3, 256, 256)
    assert (_project(full["K"], full["joints3d_cv"]) - full["joints2d"].double()).abs().max() < 2e-3


# ---------------------------------------------------------------------------- workers, collate
def _batches(ds, workers: int, collate=None) -> list[dict]:
    kwargs = {"collate_fn": collate} if collate else {}
    return list(DataLoader(ds, batch_size=2, shuffle=False, num_workers=workers, **kwargs))


def _assert_same(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for key in a:
        if isinstance(a[key], torch.Tensor):
            torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, equal_nan=True, msg=key)
        elif isinstance(a[key], list) and a[key] and isinstance(a[key][0], torch.Tensor):
            assert all(torch.equal(x, y) for x, y in zip(a[key], b[key])), key
        else:
            assert a[key] == b[key], key


def test_dataloader_workers_match_single_process(dataset_root):
    root, _ = dataset_root
    ds = ObManDataset(root, "train", crop="hand", image_size=64, augment=True, return_obj_mesh=True)
    ds.set_epoch(2)
    b0 = _batches(ds, 0, collate_obman)
    b2 = _batches(ds, 2, collate_obman)
    assert len(b0) == 3
    for x, y in zip(b0, b2):
        _assert_same(x, y)
    assert isinstance(b0[0]["obj_faces"], list) and b0[0]["image"].shape == (2, 3, 64, 64)
    hb = _batches(ObManDataset(root, "val", mode="hand"), 2)  # default collate works without the mesh
    assert hb[0]["verts3d"].shape == (2, 778, 3) and hb[0]["side"] == ["right", "right"]


def test_collate_obman_lists_or_pads_variable_sizes():
    batch = [{"obj_verts": torch.ones(n, 3), "verts3d": torch.zeros(v, 3), "side": "right", "index": i}
             for i, (n, v) in enumerate([(5, 778), (8, 771)])]
    out = collate_obman(batch)
    assert [t.shape[0] for t in out["obj_verts"]] == [5, 8] and isinstance(out["verts3d"], list)
    assert out["side"] == ["right", "right"] and torch.equal(out["index"], torch.tensor([0, 1]))
    padded = functools.partial(collate_obman, pad=True)(batch)
    assert padded["obj_verts"].shape == (2, 8, 3) and padded["obj_verts_len"].tolist() == [5, 8]
    assert padded["obj_verts"][0, 5:].abs().sum() == 0 and padded["verts3d_len"].tolist() == [778, 771]


def test_hand_model_dir_gives_faces(dataset_root, hand_model, tmp_path):
    from obman_gen.hand import save_mano_pkl

    root, _ = dataset_root
    model_dir = tmp_path / "hand_model"
    save_mano_pkl(model_dir / "EMBEDDED_RIGHT.pkl", hand_model.to_mano_dict())
    ds = ObManDataset(root, "test", mode="hand", hand_model_dir=model_dir)
    assert torch.equal(ds.hand_faces["right"], torch.from_numpy(np.asarray(hand_model.faces, np.int64)))
    assert ds[0]["verts3d"].shape == (hand_model.n_verts, 3)
    other = tmp_path / "other_hand"  # hands of another model: refused, naming both counts
    fabricate_dataset(other, "val", range(2), size=64, seed=3, n_verts=hand_model.n_verts + 7)
    with pytest.raises(ValueError, match=rf"{hand_model.n_verts} vertices, .* \[{hand_model.n_verts + 7}\]"):
        ObManDataset(other, "val", mode="hand", hand_model_dir=model_dir)
    with pytest.raises(FileNotFoundError):
        ObManDataset(root, "test", mode="hand", hand_model_dir=tmp_path / "nothing")


# ---------------------------------------------------------------------------- errors
@pytest.mark.parametrize("damage", ["truncate_jpg", "garbage_segm", "missing_depth_png", "corrupt_exr",
                                    "missing_surface_points"])
def test_corrupt_or_missing_file_names_sample_and_file(dataset_root, tmp_path, monkeypatch, damage):
    root = _copy(dataset_root[0], tmp_path)
    sid = {"missing_depth_png": ORIGINAL[0]}.get(damage, OURS)
    n = f"{sid:08d}"
    if damage == "truncate_jpg":
        path = root / "train" / "rgb" / f"{n}.jpg"
        path.write_bytes(path.read_bytes()[:2000])
    elif damage == "garbage_segm":
        path = root / "train" / "segm" / f"{n}.png"
        path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4)
    elif damage == "missing_depth_png":
        path = root / "train" / "depth" / f"{n}.png"
        path.unlink()
    elif damage == "corrupt_exr":
        path = root / "train" / "depth_exr" / f"{n}.exr"
        path.write_bytes(path.read_bytes()[:500])
    else:
        cid = ObManDataset(root, "train")[TRAIN_IDS.index(sid)]["class_id"]
        path = next((root / "objects" / cid).glob("*/models/surface_points.pkl"))
        path.write_bytes(b"not a pickle")
    ds = ObManDataset(root, "train")
    with pytest.raises(ObManSampleError) as err:
        ds[TRAIN_IDS.index(sid)]
    assert str(path) in str(err.value) and n in str(err.value) and err.value.index == sid
    if damage == "truncate_jpg":  # also through worker processes
        # torch then waits MP_STATUS_CHECK_INTERVAL (5 s) per worker before terminating them; shorten it.
        monkeypatch.setattr(torch.utils.data._utils, "MP_STATUS_CHECK_INTERVAL", 0.2)
        it = iter(DataLoader(ds, batch_size=2, num_workers=2))
        with pytest.raises(ObManSampleError, match=str(path)):
            list(it)
        it._shutdown_workers()  # now, while the interval is short (the traceback keeps `it` alive)


def test_corrupt_meta_names_file(dataset_root, tmp_path):
    root = _copy(dataset_root[0], tmp_path)
    path = root / "train" / "meta" / "00000004.pkl"
    path.write_bytes(path.read_bytes()[:100])
    ds = ObManDataset(root, "train")  # preloaded: the damaged meta fails its own sample only
    ds[0]
    with pytest.raises(ObManSampleError, match=str(path)):
        ds[TRAIN_IDS.index(4)]
    lazy = ObManDataset(root, "train", preload_meta=False)
    lazy[0]
    with pytest.raises(ObManSampleError, match="00000004"):
        lazy[TRAIN_IDS.index(4)]


def test_the_readmes_earlier_import_still_works():
    """``from obman_gen.data import ObManDataset`` (the README's name before ``obman_gen.loader``)."""
    import obman_gen.data
    import obman_gen.loader

    for name in obman_gen.loader.__all__:
        assert getattr(obman_gen.data, name) is getattr(obman_gen.loader, name)
