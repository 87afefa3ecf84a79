"""``verify`` catches what it claims: one small dataset rendered for real, and for every check a
copy tampered so that only that check can catch it. Where the tamper would otherwise only trip
the shard record's checksums, the record (and, for thresholds, the card) is re-signed, so the test
proves the *consistency* check itself."""
from __future__ import annotations

import json
import pickle
import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("bpy")

from tiny_pipeline import render_shard0 as _render  # noqa: E402
from tiny_pipeline import shard_cfg as _cfg  # noqa: E402

from obman_gen.checksums import seal, sha256_file  # noqa: E402
from obman_gen.dataset.layout import sample_paths  # noqa: E402
from obman_gen.dataset.verify import depth_segm_tolerance, verify_dataset  # noqa: E402
from obman_gen.dataset.writer import read_meta  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

N = 3
SIZE = 48


@pytest.fixture(scope="module")
def rendered(planned, tmp_path_factory, hand_model):
    out = tmp_path_factory.mktemp("verify") / "ds"
    s = _render(_cfg(planned, out, n=N, extra=(f"render.width={SIZE}", f"render.height={SIZE}")))
    assert s.rendered == N
    rep = verify_dataset(out, hand=hand_model)
    assert rep.ok, rep.problems
    return out


@pytest.fixture
def ds(rendered, tmp_path) -> Path:
    """A copy without obman-gen's added annotations (whose own checks, tested in
    test_annotations_render.py, would also see most tampers here: a changed label moves a box)."""
    from obman_gen.dataset.layout import BOX_KEYS, CONTACT_KEYS, VIEW_KEYS, VISIBILITY_KEYS

    dst = tmp_path / "ds"
    shutil.copytree(rendered, dst)
    added = set(CONTACT_KEYS + VISIBILITY_KEYS + BOX_KEYS + VIEW_KEYS) | {"view_attempt"}
    for i in range(N):
        _edit_meta(dst, i, lambda meta: [meta.pop(k, None) for k in added])
    return dst


def _record(root: Path) -> tuple[Path, dict]:
    p = root / "shards" / "shard_0000.json"
    return p, json.loads(p.read_text())


def _resign(root: Path, index: int) -> None:
    """Rewrite the shard record's checksums of one sample's files as they now are."""
    p, rec = _record(root)
    paths = sample_paths(root, "train", index)
    rec["meta_sha256"][str(index)] = sha256_file(paths["meta"])
    rec["file_sha256"][str(index)] = {k: sha256_file(v) for k, v in paths.items() if k != "meta" and v.is_file()}
    p.write_text(json.dumps(seal(rec)))


def _set_threshold(root: Path, key: str, value) -> None:
    """The dataset (card and shard record alike) claims another render threshold."""
    card_p = root / "dataset_card.json"
    card = json.loads(card_p.read_text())
    card["settings"]["render"][key] = value
    card_p.write_text(json.dumps(seal(card)))
    p, rec = _record(root)
    rec["settings"]["render"][key] = value
    p.write_text(json.dumps(seal(rec)))


def _edit_meta(root: Path, index: int, fn) -> None:
    p = sample_paths(root, "train", index)["meta"]
    meta = read_meta(p)
    fn(meta)
    p.write_bytes(pickle.dumps(meta, protocol=2))
    _resign(root, index)


def _segm(root: Path, index: int) -> np.ndarray:
    return cv2.imread(str(sample_paths(root, "train", index)["segm"]), cv2.IMREAD_UNCHANGED)


def _write_png(root: Path, index: int, key: str, img: np.ndarray) -> None:
    assert cv2.imwrite(str(sample_paths(root, "train", index)[key]), img)
    _resign(root, index)


def _only(root: Path, pattern: str, hand=None, n: int = 1) -> list[str]:
    """verify finds problems, every one matching ``pattern`` (so no other check caught the tamper)."""
    probs = verify_dataset(root, hand=hand).problems
    assert probs, f"verify missed it ({pattern})"
    assert all(re.search(pattern, p) for p in probs), probs
    assert len(probs) == n, probs
    return probs


def _visible(root: Path, index: int) -> tuple[int, int, int]:
    """hand pixels (HO), object pixels in O, object pixels in HO: as verify counts them."""
    s = _segm(root, index)  # cv2 order: channel 0 = HO, 1 = H, 2 = O (as verify reads it)
    return int(np.isin(s[..., 0], (21, 22, 23, 24)).sum()), int((s[..., 2] == 100).sum()), int((s[..., 0] == 100).sum())


# -------------------------------------------------------------------- labels
def test_unknown_label(ds):
    s = _segm(ds, 0)
    ys, xs = np.nonzero(s[..., 0] > 0)  # a foreground pixel: the depth foreground still agrees
    s[ys[0], xs[0], 0] = 50
    _write_png(ds, 0, "segm", s)
    _only(ds, r"^train/00000000: segmentation has labels outside the ObMan set: \[50\]$")


def test_object_in_hand_view(ds):
    s = _segm(ds, 1)
    ys, xs = np.nonzero(s[..., 1] > 0)
    s[ys[0], xs[0], 1] = 100
    _write_png(ds, 1, "segm", s)
    _only(ds, r"^train/00000001: object label in the hand-only view$")


def test_hand_in_object_view(ds):
    s = _segm(ds, 0)
    ys, xs = np.nonzero(s[..., 2] == 100)
    s[ys[0], xs[0], 2] = 22
    _write_png(ds, 0, "segm", s)
    _only(ds, r"^train/00000000: hand label in the object-only view$")


# -------------------------------------------------------------------- visibility thresholds
@pytest.mark.parametrize("key, which, problem", [("min_hand_pixels", 0, "{n} hand pixels < {t}"),
                                                   ("min_obj_pixels", 1, "{n} object pixels (object view) < {t}")])
def test_too_few_visible_pixels(ds, key, which, problem):
    """The dataset claims a threshold one above its smallest count: exactly the samples under it
    are named, each with its own count (counted here from the segmentation)."""
    counts = [_visible(ds, i)[which] for i in range(N)]
    t = min(counts) + 1
    _set_threshold(ds, key, t)
    probs = verify_dataset(ds).problems
    assert sorted(probs) == sorted(f"train/{i:08d}: " + problem.format(n=c, t=t) for i, c in enumerate(counts) if c < t)


def test_too_few_hand_pixels_in_the_image(ds):
    """The same check from the pixels: the hand relabelled as forearm (still foreground)."""
    s = _segm(ds, 2)
    s[..., 0][np.isin(s[..., 0], (21, 22, 23, 24))] = 20
    _write_png(ds, 2, "segm", s)
    _only(ds, r"^train/00000002: 0 hand pixels < 12$")


def test_object_too_occluded(ds):
    ratios = [v[2] / v[1] for v in (_visible(ds, i) for i in range(N))]
    k = int(np.argmin(ratios))
    _set_threshold(ds, "min_obj_visibility", min(1.0, ratios[k] + 0.01))
    probs = _only(ds, r"^train/\d{8}: object visibility [\d.]+ < ", n=sum(r < ratios[k] + 0.01 for r in ratios))
    assert any(p.startswith(f"train/{k:08d}: object visibility {ratios[k]:.2f} < ") for p in probs)


# -------------------------------------------------------------------- depth
def test_depth_png_disagrees_with_exr(ds):
    p = sample_paths(ds, "train", 0)["depth"]
    d = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    fg = (d[..., 0] > 0) & (d[..., 0] < 200)  # keep the foreground and the 255 maximum
    assert fg.sum() > 3
    d[..., 0][fg] = np.clip(d[..., 0][fg].astype(int) + 40, 1, 254).astype(np.uint8)
    _write_png(ds, 0, "depth", d)
    # cv2 channel 0 of the PNG is the O view (BGR on disk, as the writer stores it) or HO: either
    # way only the PNG-vs-EXR check of one view can fire.
    _only(ds, r"^train/00000000: depth (HO|H|O): 8-bit decode differs from the EXR by [\d.]+ mm$")


def test_depth_disagrees_with_segmentation(ds):
    s = _segm(ds, 1)
    bg = np.argwhere(s[..., 1] == 0)  # hand view background
    n = int(depth_segm_tolerance(SIZE) * SIZE * SIZE) + 20
    assert len(bg) > n
    s[bg[:n, 0], bg[:n, 1], 1] = 22  # hand label where the depth has no hand
    _write_png(ds, 1, "segm", s)
    _only(ds, r"^train/00000001: depth H foreground disagrees with the segmentation on [\d.]+% of pixels$")


# -------------------------------------------------------------------- annotations
def test_hand_pose_does_not_reproduce_verts(ds, hand_model):
    def bend(meta):
        meta["hand_pose"] = np.asarray(meta["hand_pose"]).copy()
        meta["hand_pose"][6:9] += 0.3  # an index joint: the verts and keypoints no longer follow

    _edit_meta(ds, 2, bend)
    # The dataset's own hand model (hand_model/) is used, with or without the caller's.
    for hand in (None, hand_model):
        probs = _only(ds, r"^train/00000002: (hand_pose/shape/hand_trans reproduce verts_3d only to [\d.]+ mm$|"
                          r"coords_3d rows \[.*'index_tip'\] are not the hand's joints)", hand=hand, n=2)
        assert "index_tip" in probs[1]


def _move_keypoints(meta, rows, delta) -> None:
    """coords_3d rows moved by ``delta`` (m) or to another row's place, coords_2d re-projected (so only
    the hand-model check can see it)."""
    c = np.asarray(meta["coords_3d"], np.float64).copy()
    if callable(delta):
        c = delta(c)
    else:
        c[rows] += delta
    meta["coords_3d"] = c.astype(np.float32)
    K = np.asarray(meta["cam_intr"], np.float64)
    uv = (np.asarray(meta["coords_3d"], np.float64) * [1.0, -1.0, -1.0]) @ K.T
    meta["coords_2d"] = (uv[:, :2] / uv[:, 2:]).astype(np.float32)


def test_swapped_fingers_in_the_keypoints(ds):
    """ObMan's classic bug: the ring and little finger rows exchanged in coords_3d (and coords_2d)."""
    ring, pinky = [13, 14, 15, 16], [17, 18, 19, 20]

    def swap(c):
        c[ring + pinky] = c[pinky + ring]
        return c

    _edit_meta(ds, 0, lambda meta: _move_keypoints(meta, None, swap))
    _only(ds, r"^train/00000000: coords_3d rows \['ring1', 'ring2', 'ring3', 'ring_tip', 'pinky1', 'pinky2', "
              r"'pinky3', 'pinky_tip'\] are not the hand's joints and tip vertices")


# The tolerances below are the contract (docs/dataset_format.md, "What verify checks"), written out
# here so that loosening verify's constants fails these tests.
@pytest.mark.parametrize("off_m, caught", [(0.05e-3, False), (0.2e-3, True)])
def test_keypoint_tolerance(ds, off_m, caught):
    """A keypoint 0.05 mm off the posed hand passes; 0.2 mm is named (the tolerance: 0.1 mm)."""
    _edit_meta(ds, 1, lambda meta: _move_keypoints(meta, [8], [0.0, 0.0, off_m]))
    if caught:
        _only(ds, r"^train/00000001: coords_3d rows \['index_tip'\] are not the hand's joints")
    else:
        assert verify_dataset(ds).ok


@pytest.mark.parametrize("off_m, caught", [(0.05e-3, False), (0.2e-3, True)])
def test_vertex_tolerance(ds, off_m, caught):
    """A vertex 0.05 mm off the posed hand passes; 0.2 mm is named (the tolerance: 0.1 mm)."""
    def move(meta):
        v = np.asarray(meta["verts_3d"], np.float64).copy()
        v[100] += [off_m, 0.0, 0.0]
        meta["verts_3d"] = v.astype(np.float32)

    _edit_meta(ds, 2, move)
    if caught:
        _only(ds, r"^train/00000002: hand_pose/shape/hand_trans reproduce verts_3d only to 0\.20 mm$")
    else:
        assert verify_dataset(ds).ok


def _rewrite_depth(root: Path, index: int, view: str, fn) -> None:
    """One view's depth changed by ``fn`` (metres -> metres on the foreground), in the EXR and the 8-bit
    PNG alike (re-encoded, with the meta's ranges), so only the check against the meshes can see it."""
    import OpenEXR

    from obman_gen.dataset.depth8 import encode_depth8

    paths = sample_paths(root, "train", index)
    chans = {k: np.array(v.pixels, np.float32) for k, v in OpenEXR.File(str(paths["depth_exr"])).channels().items()}
    fg = chans[view] > 0
    chans[view][fg] = fn(chans[view][fg].astype(np.float64)).astype(np.float32)
    c = ("HO", "H", "O").index(view)
    png = cv2.imread(str(paths["depth"]), cv2.IMREAD_UNCHANGED)
    png[..., c], near, far = encode_depth8(np.where(fg, chans[view], np.inf))
    assert cv2.imwrite(str(paths["depth"]), png)
    # (OpenEXR.File takes the dict's arrays over as its channels.)
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, chans).write(
        str(paths["depth_exr"]))
    prefix = ("", "hand_", "obj_")[c]

    def ranges(meta):
        meta[f"{prefix}depth_min"], meta[f"{prefix}depth_max"] = far, near
        meta[f"{prefix}depth_near"], meta[f"{prefix}depth_far"] = near, far

    _edit_meta(root, index, ranges)


def test_depth_scaled_by_one_percent(ds):
    """A renderer that scales the HO depth by 1.01 (EXR and 8-bit consistent): the depth no longer
    matches the posed meshes."""
    _rewrite_depth(ds, 0, "HO", lambda d: 1.01 * d)
    _only(ds, r"^train/00000000: depth HO differs from the posed hand and object meshes by more than 0\.5 mm on "
              r"\d+ of \d+ pixels")


@pytest.mark.parametrize("off_m, caught", [(0.2e-3, False), (1e-3, True)])
def test_depth_geometry_tolerance(ds, off_m, caught):
    """The object view's depth moved back by 0.2 mm passes; by 1 mm it is named (the tolerance: 0.5 mm)."""
    _rewrite_depth(ds, 1, "O", lambda d: d + off_m)
    if caught:
        _only(ds, r"^train/00000001: depth O differs from the posed hand and object meshes")
    else:
        assert verify_dataset(ds).ok


def test_affine_transform_off_the_object_mask(ds):
    def shift(meta):
        A = np.asarray(meta["affine_transform"]).copy()
        A[:3, 3] += [0.04, 0.0, 0.0]  # 4 cm sideways at 0.5-0.8 m: several pixels at 48 px
        meta["affine_transform"] = A

    _edit_meta(ds, 0, shift)
    # The depth where the moved object still overlaps its pixels no longer matches it either.
    probs = _only(ds, r"^train/00000000: (only \d+% of the object model, moved by affine_transform, projects onto|"
                      r"depth (HO|O) differs from the posed hand and object meshes)", n=3)
    assert re.search(r"only \d+% of the object model", probs[0])


def test_coords_2d_off_the_projection_of_coords_3d(ds):
    def shift(meta):
        meta["coords_2d"] = np.asarray(meta["coords_2d"]) + [0.5, 0.0]  # half a pixel: still on the hand

    _edit_meta(ds, 1, shift)
    _only(ds, r"^train/00000001: coords_2d differs from the projection of coords_3d by 0\.5000 px$")


@pytest.mark.parametrize("off_px, caught", [(0.5e-3, False), (2e-3, True)])
def test_reprojection_tolerance(ds, off_px, caught):
    """coords_2d 0.0005 px off the projection passes; 0.002 px is named (the tolerance: 0.001 px)."""
    def shift(meta):
        meta["coords_2d"] = (np.asarray(meta["coords_2d"], np.float64) + [0.0, off_px])

    _edit_meta(ds, 2, shift)
    if caught:
        _only(ds, r"^train/00000002: coords_2d differs from the projection of coords_3d by 0\.0020 px$")
    else:
        assert verify_dataset(ds).ok


def test_cam_intr_is_not_the_dataset_camera(ds):
    def refocus(meta):
        K = np.asarray(meta["cam_intr"], np.float64).copy()
        K[0, 0] += 0.01  # a hundredth of a pixel: no projection moves visibly, the camera differs
        meta["cam_intr"] = K
        # The keypoints re-projected with that camera: only the camera check can catch it.
        X = np.asarray(meta["coords_3d"], np.float64) * [1.0, -1.0, -1.0]
        uv = X @ K.T
        meta["coords_2d"] = uv[:, :2] / uv[:, 2:]

    _edit_meta(ds, 0, refocus)
    _only(ds, r"^train/00000000: cam_intr \(focal [\d.]+, centre 24,24\) is not the dataset's camera")


def test_missing_meta_key(ds):
    _edit_meta(ds, 1, lambda meta: meta.pop("obj_depth_max"))
    _only(ds, r"^train/00000001: meta lacks \['obj_depth_max'\]$")


# -------------------------------------------------------------------- files and indices
def test_missing_file(ds):
    sample_paths(ds, "train", 2)["depth_exr"].unlink()
    _resign(ds, 2)  # the record no longer lists it: only the sample check can miss it
    _only(ds, r"^train/00000002: missing depth_exr \(.*00000002\.exr\)$")


def test_missing_object_model(ds):
    """The object model a sample names is gone (every sample of that object is named)."""
    meta = read_meta(sample_paths(ds, "train", 0)["meta"])
    model = ds / Path(meta["obj_path"]).with_suffix(".pkl")
    model.unlink()
    users = [i for i in range(N) if read_meta(sample_paths(ds, "train", i)["meta"])["obj_path"] == meta["obj_path"]]
    assert sorted(verify_dataset(ds).problems) == sorted(f"train/{i:08d}: object model {model} missing" for i in users)


def test_missing_file_is_also_missing_from_the_record(ds):
    sample_paths(ds, "train", 2)["rgb_obj"].unlink()
    probs = verify_dataset(ds).problems
    assert any(p.startswith("train/00000002: missing rgb_obj") for p in probs), probs
    assert any("train/rgb_obj/00000002.jpg of sample train/00000002 missing or changed" in p for p in probs), probs


def test_indices_not_dense(ds):
    """Sample 1 removed entirely (and from its record): the gap itself is the problem."""
    for v in sample_paths(ds, "train", 1).values():
        v.unlink()
    p, rec = _record(ds)
    del rec["meta_sha256"]["1"], rec["file_sha256"]["1"]
    rec["n_samples"] = 2
    p.write_text(json.dumps(seal(rec)))
    _only(ds, r"^train: sample indices are not dense 0\.\.1$")


def test_swapped_segmentations_and_depths_are_inconsistent(ds):
    """Two samples' segmentations swapped, record re-signed: the depth/segmentation check sees it."""
    a, b = sample_paths(ds, "train", 0)["segm"], sample_paths(ds, "train", 1)["segm"]
    da, db = a.read_bytes(), b.read_bytes()
    a.write_bytes(db)
    b.write_bytes(da)
    _resign(ds, 0)
    _resign(ds, 1)
    probs = verify_dataset(ds).problems
    assert any(p.startswith("train/00000000: ") for p in probs) and any(p.startswith("train/00000001: ") for p in probs)
    assert not any("shards/" in p for p in probs), probs


def test_swapped_rgb_is_caught_by_the_record(ds):
    """RGB images carry no annotation a check could compare: the shard record's checksums catch a swap."""
    a, b = sample_paths(ds, "train", 0)["rgb"], sample_paths(ds, "train", 1)["rgb"]
    da, db = a.read_bytes(), b.read_bytes()
    a.write_bytes(db)
    b.write_bytes(da)
    probs = verify_dataset(ds).problems
    assert sorted(probs) == sorted(f"shards/shard_0000.json: train/rgb/{i:08d}.jpg of sample train/{i:08d} missing "
                                   f"or changed since the shard completed" for i in (0, 1)), probs


def test_a_hand_model_that_is_not_here_is_named_with_the_fix(ds):
    """A dataset whose hand_model/ names a licensed MANO file this machine lacks: each sample says
    which file and how to point at it (its other checks still run), nothing crashes."""
    (ds / "hand_model" / "EMBEDDED_RIGHT.pkl").unlink()
    (ds / "hand_model" / "MANO_RIGHT.pkl.source.txt").write_text("/nowhere/MANO_RIGHT.pkl\nsha256 0\n")
    probs = verify_dataset(ds).problems
    named = [p for p in probs if "/nowhere/MANO_RIGHT.pkl (named there) is not on this machine" in p]
    assert len(named) == N and all("paths.mano_dir" in p for p in named), probs
