"""The shipped embedded hand in real MANO clients: smplx's ``MANO`` (on the registry, so always
run) and manopth's unmodified ``ManoLayer`` (not on the registry: run when ``OBMAN_GEN_MANOPTH``
names a manopth checkout; chumpy does not import on Python 3.11, so a small stand-in is given).

Both load the MANO-format file as it sits next to a dataset; with the stored pose conventions
(absolute axis-angle, ``flat_hand_mean=True``) their joints are ours, and their fingertip
vertex ids land on our fingertips."""
from __future__ import annotations

import os
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import torch

from obman_gen.hand.schema import KEYPOINT_NAMES

N_POSES = 5


@pytest.fixture(scope="module")
def mano_root(tmp_path_factory, hand_model) -> Path:
    """A folder like MANO's release: the exported embedded hands under MANO's file names."""
    from obman_gen.assets import embedded_hand_bytes

    root = tmp_path_factory.mktemp("mano_root")
    for side in ("right", "left"):
        (root / f"MANO_{side.upper()}.pkl").write_bytes(embedded_hand_bytes(side))
    return root


@pytest.fixture(scope="module")
def poses(hand_model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """N random plausible poses (absolute axis-angle, PCA-sampled), shapes and translations."""
    rng = np.random.default_rng(11)
    pca = rng.normal(0.0, 1.0, (N_POSES, 45)) * np.sqrt(hand_model.hands_coeffs.var(0))
    pose = hand_model.pca_to_pose(rng.normal(0.0, 0.8, (N_POSES, 3)), pca)
    return pose, rng.normal(0.0, 0.8, (N_POSES, 10)), rng.normal(0.0, 0.1, (N_POSES, 3))


@pytest.mark.parametrize("side", ["right", "left"])
def test_smplx_mano_gives_our_joints_and_fingertips(mano_root, side, poses, request):
    smplx = pytest.importorskip("smplx")
    model = request.getfixturevalue("hand_model" if side == "right" else "left_hand_model")
    pose, betas, trans = poses
    ours = model.forward(pose=pose, betas=betas, trans=trans)
    t = lambda a: torch.tensor(a, dtype=torch.float32)  # noqa: E731
    layer = smplx.MANO(str(mano_root), is_rhand=side == "right", use_pca=False, flat_hand_mean=True)
    out = layer(global_orient=t(pose[:, :3]), hand_pose=t(pose[:, 3:]), betas=t(betas), transl=t(trans))
    np.testing.assert_allclose(out.vertices.detach().numpy(), ours.verts, atol=1e-5)
    np.testing.assert_allclose(out.joints.detach().numpy(), ours.joints, atol=1e-5)
    # smplx's own fingertip ids (thumb..pinky, VERTEX_IDS['mano']) on our fingertips
    tips = layer.vertex_joint_selector(out.vertices, out.joints)[:, 16:].detach().numpy()
    ours_tips = ours.keypoints[:, [KEYPOINT_NAMES.index(f"{f}_tip") for f in ("thumb", "index", "middle", "ring", "pinky")]]
    assert np.linalg.norm(tips - ours_tips, axis=-1).max() <= 0.003
    # The convention that must be passed: smplx's default adds hands_mean to the stored pose.
    off = smplx.MANO(str(mano_root), is_rhand=side == "right", use_pca=False)(
        global_orient=t(pose[:, :3]), hand_pose=t(pose[:, 3:]), betas=t(betas), transl=t(trans))
    assert np.linalg.norm(off.vertices.detach().numpy() - ours.verts, axis=-1).max() > 0.01


def _chumpy_stand_in() -> dict[str, types.ModuleType]:
    """The few chumpy names manopth's loader touches, on plain numpy (chumpy breaks on numpy >= 1.24)."""

    class Ch(np.ndarray):
        @property
        def r(self) -> np.ndarray:
            return np.asarray(self)

    def array(x):
        return np.asarray(x, dtype=np.float64).view(Ch)

    ch = types.ModuleType("chumpy")
    ch.Ch, ch.array = Ch, array
    ch.vstack = lambda xs: np.vstack([np.asarray(x) for x in xs]).view(Ch)
    sub = types.ModuleType("chumpy.ch")
    sub.MatVecMult = lambda A, x: np.asarray(A @ np.asarray(x)).view(Ch)
    ch.ch = sub
    return {"chumpy": ch, "chumpy.ch": sub}


@pytest.mark.skipif(not os.environ.get("OBMAN_GEN_MANOPTH"),
                    reason="set OBMAN_GEN_MANOPTH to a manopth checkout (github.com/hassony2/manopth)")
@pytest.mark.parametrize("side", ["right", "left"])
def test_manopth_manolayer_gives_our_21_keypoints(mano_root, side, poses, monkeypatch, request):
    for name, mod in _chumpy_stand_in().items():
        monkeypatch.setitem(sys.modules, name, mod)
    monkeypatch.syspath_prepend(os.environ["OBMAN_GEN_MANOPTH"])
    from manopth.manolayer import ManoLayer

    model = request.getfixturevalue("hand_model" if side == "right" else "left_hand_model")
    pose, betas, trans = poses
    ours = model.forward(pose=pose, betas=betas, trans=trans)
    layer = ManoLayer(mano_root=str(mano_root), side=side, use_pca=False, flat_hand_mean=True, ncomps=45)
    t = lambda a: torch.tensor(a, dtype=torch.float32)  # noqa: E731
    verts, joints = layer(t(pose), t(betas), t(trans))
    # manopth returns millimetres and the 21 keypoints in ObMan's order, tips from ids 745, 317, 444, 556, 673
    np.testing.assert_allclose(verts.numpy() / 1000.0, ours.verts, atol=1e-5)
    np.testing.assert_allclose(joints.numpy() / 1000.0, ours.keypoints, atol=1e-5)
