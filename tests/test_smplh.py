"""SMPL+H through smplx on a fabricated small SMPL+H-format model, and the AMASS MoCap reader."""
from __future__ import annotations

import sys

import numpy as np
from chumpy_pickle import pickle_with_chumpy
import pytest
import scipy.sparse
from scipy.spatial.transform import Rotation

pytest.importorskip("smplx")

from obman_gen.body.mocap import MocapFileError, MocapPoses, split_of  # noqa: E402
from obman_gen.body.smplh import (SJ, SMPLH_JOINT_NAMES, SMPLHFileError, carry_object,  # noqa: E402
                                  fit_to_hand, load_smplh, procrustes, transfer_mano_pose)
from obman_gen.body.skeleton import BODY_PART_LABELS  # noqa: E402
from obman_gen.hand.schema import JOINT_NAMES as MANO_NAMES  # noqa: E402

from fakes import PER_JOINT, SMPLH_PARENTS as PARENTS, fake_smplh_model as _fake_smplh  # noqa: E402,F401


@pytest.fixture(scope="module")
def fake():
    return _fake_smplh()


@pytest.fixture(scope="module")
def body(tmp_path_factory, fake):
    d = tmp_path_factory.mktemp("models")
    (d / "smplh").mkdir()
    np.savez(d / "smplh" / "SMPLH_NEUTRAL.npz", **fake)
    return load_smplh(d, "neutral")


def _owner(j: int) -> slice:
    return slice(PER_JOINT * j, PER_JOINT * (j + 1))


def test_joint_names_layout():
    assert len(SMPLH_JOINT_NAMES) == 52
    assert SMPLH_JOINT_NAMES[37:52] == tuple(f"right_{n}" for n in MANO_NAMES[1:])
    assert SMPLH_JOINT_NAMES[22:37] == tuple(f"left_{n}" for n in MANO_NAMES[1:])


def test_loads_and_zero_pose_is_template(body, fake):
    assert body.n_verts == 52 * PER_JOINT
    assert np.array_equal(body.parents[1:], PARENTS[1:])
    out = body.pose(np.zeros(63))
    assert out.verts.shape == (1, body.n_verts, 3) and out.joints.shape == (1, 52, 3)
    assert np.allclose(out.verts[0], fake["v_template"], atol=1e-6)
    assert np.allclose(out.joints[0], fake["J_regressor"] @ fake["v_template"], atol=1e-6)


def test_numpy_fk_matches_smplx(body):
    rng = np.random.default_rng(3)
    B = 2
    bp, go, tr = rng.normal(scale=0.4, size=(B, 21, 3)), rng.normal(size=(B, 3)), rng.normal(size=(B, 3))
    hand, betas = rng.normal(scale=0.3, size=(B, 45)), rng.normal(size=(B, 10))
    out = body.pose(bp, hand, go, tr, betas)
    assert np.allclose(out.transforms[:, :, :3, 3], out.joints, atol=1e-5)


def test_transfer_by_name_moves_only_right_index(body, fake):
    mano = np.zeros(48)
    mano[3:6] = [0.0, 0.0, 1.2]  # MANO joint 1 = index1
    rh = transfer_mano_pose(mano)
    assert np.allclose(rh[:3], [0.0, 0.0, 1.2]) and np.allclose(rh[3:], 0)
    rest, posed = body.pose(np.zeros(63)), body.pose(np.zeros(63), right_hand_pose=mano[3:])
    chain = {SJ["right_index1"], SJ["right_index2"], SJ["right_index3"]}
    rotated = {j for j in range(52)
               if np.abs(posed.transforms[0, j, :3, :3] - rest.transforms[0, j, :3, :3]).max() > 1e-9}
    assert rotated == chain
    moved = {j for j in range(52) if np.abs(posed.joints[0, j] - rest.joints[0, j]).max() > 1e-6}  # smplx's
    assert moved == chain - {SJ["right_index1"]}
    # vertices: off the chain, only the pose blend shapes of index1's rotation act
    feat = np.zeros(51 * 9)
    j1 = SJ["right_index1"] - 1
    feat[9 * j1:9 * j1 + 9] = (Rotation.from_rotvec(mano[3:6]).as_matrix() - np.eye(3)).ravel()
    blend = fake["posedirs"] @ feat
    off = np.ones(body.n_verts, bool)
    for j in chain:
        off[_owner(j)] = False
    assert np.allclose(posed.verts[0, off] - rest.verts[0, off], blend[off], atol=1e-6)
    assert np.abs(posed.verts[0, ~off] - rest.verts[0, ~off] - blend[~off]).max() > 5e-3
    # A model listing ring before pinky (the upstream GraspIt converter's order) maps by name too.
    names = list(MANO_NAMES)
    names[7:10], names[10:13] = names[10:13], names[7:10]
    pose = np.zeros((16, 3))
    pose[names.index("ring2")] = [0.3, 0.1, -0.2]
    rh = transfer_mano_pose(pose.ravel(), names).reshape(15, 3)
    assert np.allclose(rh[SJ["right_ring2"] - 37], [0.3, 0.1, -0.2])
    assert np.count_nonzero(np.abs(rh).sum(1)) == 1


def test_fit_to_hand_puts_wrist_on_frame(body):
    rng = np.random.default_rng(5)
    R_w = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    t_w = np.array([0.1, -0.2, 0.6])
    betas = rng.normal(size=10)
    for body_pose in (rng.normal(scale=0.3, size=(21, 3)), None):
        fit = fit_to_hand(body, R_w, t_w, body_pose=body_pose, rng=rng, betas=betas)
        out = body.pose(fit["body_pose"], None, fit["global_orient"], fit["transl"], betas)
        G = out.transforms[0, SJ["right_wrist"]]
        assert np.allclose(G[:3, :3], R_w, atol=1e-9)
        assert np.allclose(out.joints[0, SJ["right_wrist"]], t_w, atol=1e-5)  # smplx's own joint
        # the flat hand's child joints sit where the requested frame puts them
        J = body.rest_joints(betas)
        i1 = SJ["right_index1"]
        want = t_w + R_w @ (J[i1] - J[SJ["right_wrist"]])
        assert np.allclose(out.joints[0, i1], want, atol=1e-5)


def test_procrustes_recovers_rigid_transform():
    rng = np.random.default_rng(7)
    src = rng.normal(size=(15, 3))
    R = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    t = rng.normal(size=3)
    R2, t2 = procrustes(src, src @ R.T + t)
    assert np.allclose(R2, R, atol=1e-10) and np.allclose(t2, t, atol=1e-10)
    R3, _ = procrustes(src, src * [-1, 1, 1])  # a reflection is never returned
    assert np.isclose(np.linalg.det(R3), 1.0)


def test_carry_object_follows_smplh_hand():
    rng = np.random.default_rng(8)
    mano_joints = rng.normal(scale=0.05, size=(16, 3))
    R = Rotation.from_rotvec([0.3, -1.0, 0.5]).as_matrix()
    t = np.array([0.2, 0.5, -0.1])
    smplh_joints = rng.normal(size=(52, 3))
    smplh_joints[37:52] = mano_joints[1:] @ R.T + t  # same finger order as MANO: mapped by name
    obj = rng.normal(size=(30, 3))
    moved, R2, t2 = carry_object(mano_joints, smplh_joints, obj)
    assert np.allclose(moved, obj @ R.T + t, atol=1e-10)


def test_face_part_labels(body):
    lab = body.face_part_labels()
    per = 8  # faces per joint
    assert lab[SJ["pelvis"] * per] == BODY_PART_LABELS["hips"]
    assert lab[SJ["right_wrist"] * per] == BODY_PART_LABELS["rightHand"]
    assert lab[SJ["left_wrist"] * per] == BODY_PART_LABELS["leftHand"]
    assert lab[SJ["right_thumb3"] * per] == BODY_PART_LABELS["rightHandIndex1"]
    assert lab[SJ["left_index2"] * per] == BODY_PART_LABELS["leftHandIndex1"]
    assert lab[SJ["right_elbow"] * per] == BODY_PART_LABELS["rightForeArm"]


def test_missing_model_names_path_and_source(tmp_path):
    with pytest.raises(SMPLHFileError) as e:
        load_smplh(tmp_path / "nowhere", "male")
    msg = str(e.value)
    assert "nowhere" in msg and "mano.is.tue.mpg.de" in msg and "smplh_dir" in msg and "embedded" in msg
    (tmp_path / "smplh").mkdir()
    with pytest.raises(SMPLHFileError, match="SMPLH_FEMALE"):
        load_smplh(tmp_path, "female")


def test_chumpy_pickle_loads_through_fallback(tmp_path, fake):
    (tmp_path / "smplh").mkdir()
    (tmp_path / "smplh" / "SMPLH_male.pkl").write_bytes(pickle_with_chumpy(
        {**fake, "J_regressor": scipy.sparse.csc_matrix(fake["J_regressor"])},
        as_ch=("v_template", "weights", "posedirs"),
        drop=("hands_componentsl", "hands_componentsr", "hands_meanl", "hands_meanr")))  # release naming
    cache = tmp_path / "cache"
    b = load_smplh(tmp_path, "male", cache_dir=cache)
    assert "chumpy" not in sys.modules
    assert b.loaded_from.parent == cache and b.loaded_from.suffix == ".npz"
    out = b.pose(np.zeros((21, 3)))
    assert np.allclose(out.verts[0], fake["v_template"], atol=1e-6)
    assert np.allclose(b.model.shapedirs.numpy(), fake["shapedirs"][:, :, :b.num_betas], atol=1e-6)
    b2 = load_smplh(tmp_path / "smplh" / "SMPLH_male.pkl", "male", cache_dir=cache)  # the cache is reused
    assert b2.loaded_from == b.loaded_from


# ----------------------------------------------------------------------------- MoCap

def _write_amass(path, T, seed, width=156, **extra):
    rng = np.random.default_rng(seed)
    np.savez(path, poses=rng.normal(scale=0.3, size=(T, width)), trans=rng.normal(size=(T, 3)),
             betas=np.zeros(16), mocap_framerate=120.0, **extra)


def test_mocap_split_by_file_and_sampling(tmp_path):
    names = [f"subject{i:02d}_seq{i % 3}_poses.npz" for i in range(30)]
    for i, n in enumerate(names):
        _write_amass(tmp_path / n, T=5 + i, seed=i)
    m = MocapPoses([tmp_path])
    # deterministic, by file name, independent of order; every file in exactly one split
    m2 = MocapPoses(sorted((tmp_path / n for n in names), reverse=True))
    for s in ("train", "val", "test"):
        assert m.files(s) == m2.files(s)
        assert all(split_of(p) == s for p in m.files(s))
    assert sum(len(m.files(s)) for s in ("train", "val", "test")) == 30
    assert len(m.files("train")) > len(m.files("val"))
    rng = np.random.default_rng(0)
    poses = [m.sample(rng, "train") for _ in range(20)]
    assert all(p.shape == (21, 3) for p in poses)
    # every drawn pose is a frame of a train file: body part = columns 3:66
    train_frames = np.concatenate([np.load(p)["poses"][:, 3:66] for p in m.files("train")])
    for p in poses:
        assert np.min(np.abs(train_frames - p.ravel()).max(1)) < 1e-12
    a = [MocapPoses([tmp_path]).sample(np.random.default_rng(4), "train") for _ in range(2)]
    assert np.array_equal(a[0], a[1])


def test_mocap_bad_files_named(tmp_path):
    np.savez(tmp_path / "noposes.npz", trans=np.zeros((3, 3)))
    with pytest.raises(MocapFileError, match="noposes.npz.*poses"):
        MocapPoses([tmp_path / "noposes.npz"])
    _write_amass(tmp_path / "narrow.npz", T=4, seed=0, width=72)  # SMPL, not SMPL+H
    with pytest.raises(MocapFileError, match=r"narrow.npz.*\(4, 72\)"):
        MocapPoses([tmp_path / "narrow.npz"])
    with pytest.raises(MocapFileError, match="missing.npz"):
        MocapPoses([tmp_path / "missing.npz"])


def test_fit_to_hand_with_mocap(body, tmp_path):
    for i in range(6):
        _write_amass(tmp_path / f"s{i}.npz", T=3, seed=i)
    m = MocapPoses([tmp_path], fractions=(1.0, 0.0, 0.0))
    R_w, t_w = Rotation.from_rotvec([0.4, 0.2, -1.0]).as_matrix(), np.array([0.0, 0.1, 0.5])
    fit = fit_to_hand(body, R_w, t_w, rng=np.random.default_rng(1), mocap=m)
    R, t = body.right_wrist_frame(fit["body_pose"], fit["global_orient"], fit["transl"])
    assert np.allclose(R, R_w, atol=1e-9) and np.allclose(t, t_w, atol=1e-9)


# ----------------------------------------------------------------------------- the embedded body as SMPL+H

@pytest.fixture(scope="module")
def embedded_smplh(tmp_path_factory, hand_model):
    from obman_gen.body.smplh_export import write_embedded_smplh
    from obman_gen.body.body_file import embedded_body

    d = tmp_path_factory.mktemp("embedded_smplh")
    body = embedded_body()
    write_embedded_smplh(d, body, hand_model, gender="male")
    return load_smplh(d, "male"), body


def test_embedded_export_holds_the_mano_hand_exactly(embedded_smplh, hand_model):
    """smplx loads the export; posed with a transferred MANO pose on a fitted root, its right hand
    *is* the MANO-format hand: the by-name transfer and the wrist frames agree."""
    from obman_gen.body.smplh_export import smplh_parents

    smplh, body = embedded_smplh
    Vb = len(body.v_template)
    assert smplh.n_verts == Vb + hand_model.n_verts
    assert np.array_equal(smplh.parents[1:], smplh_parents()[1:])
    assert all(SMPLH_JOINT_NAMES[p].split("_")[0] == n.split("_")[0]
               for n, p in zip(SMPLH_JOINT_NAMES[22:], smplh_parents()[22:]))  # fingers hang off their own wrist
    rng = np.random.default_rng(11)
    pose = np.concatenate([rng.normal(size=3), rng.normal(scale=0.4, size=45)])
    trans = np.array([0.05, -0.1, -0.6])
    mano = hand_model.forward(pose=pose[None], trans=trans[None])
    fit = fit_to_hand(smplh, Rotation.from_rotvec(pose[:3]).as_matrix(), hand_model.rest_joints[0] + trans, rng=rng)
    out = smplh.pose(fit["body_pose"], transfer_mano_pose(pose[3:], hand_model.joint_names), fit["global_orient"],
                     fit["transl"], mano_right_hand=False)
    np.testing.assert_allclose(out.verts[0, Vb:], mano.verts[0], atol=2e-6)
    mi = [hand_model.joint_names.index(n[len("right_"):]) for n in SMPLH_JOINT_NAMES[37:]]
    np.testing.assert_allclose(out.joints[0, 37:], mano.joints[0, mi], atol=2e-6)
    lab = smplh.face_part_labels()
    assert set(np.unique(lab[len(body.faces):])) == {BODY_PART_LABELS["rightHand"], BODY_PART_LABELS["rightHandIndex1"]}
    assert set(np.unique(lab)) == set(range(1, 25))


def test_fit_smplh_to_wrist_draws_clear_poses(embedded_smplh):
    from types import SimpleNamespace

    from obman_gen.body.attach import arm_clear
    from obman_gen.body.smplh import body_scale, fit_smplh_to_wrist

    smplh, _ = embedded_smplh
    assert 0.95 < body_scale(smplh) < 1.05  # the embedded skeleton is the design skeleton
    rng = np.random.default_rng(2)
    for k in range(4):
        R_w, t_w = Rotation.random(random_state=k).as_matrix(), rng.normal(scale=0.1, size=3) + [0, 0, -0.6]
        fit = fit_smplh_to_wrist(smplh, R_w, t_w, rng, up_hint=np.array([0.0, 1.0, 0.0]))
        G = smplh.joint_transforms(fit["body_pose"], fit["global_orient"], fit["transl"])
        np.testing.assert_allclose(G[SJ["right_wrist"], :3, :3], R_w, atol=1e-9)
        np.testing.assert_allclose(G[SJ["right_wrist"], :3, 3], t_w, atol=1e-9)
        assert arm_clear(SimpleNamespace(scale=body_scale(smplh)), G)
    base = rng.normal(scale=0.2, size=(21, 3))  # a MoCap frame is used as it is
    fit = fit_smplh_to_wrist(smplh, np.eye(3), np.zeros(3), rng, base_pose=base)
    assert np.array_equal(fit["body_pose"], base)
