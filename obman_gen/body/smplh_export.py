"""An SMPL+H-format model file made from the embedded body and hand (no SMPL+H licence needed).

:func:`embedded_smplh_model` merges :class:`.model.BodyModel` (SMPL's 22 body joints plus a
left-hand mitten) and a right :class:`~obman_gen.hand.model.HandModel` mounted at the right wrist
(``BodyModel.hand_mount``) into the arrays of an SMPL+H release file: ``v_template``, ``f``,
52-joint ``weights`` / ``J_regressor`` / ``kintree_table`` (:data:`.smplh.SMPLH_JOINT_NAMES`
order, mapped by joint name), ``posedirs`` (the hand's pose correctives on SMPL+H's right-hand
joints, zero elsewhere), zero ``shapedirs`` and identity hand PCA. ``smplx`` loads the file
(:func:`.smplh.load_smplh`) like the real one, so the SMPL+H render path can be exercised and
looked at without the real model. Unlike the real SMPL+H it has no shape space (betas do nothing).

With ``hand_scale=1`` the SMPL+H right hand posed with a transferred MANO pose is the MANO-format
hand exactly; other scales (about the wrist) make it differ, as the real SMPL+H hand differs
from MANO's mean hand, so the Procrustes carry of the object is not the identity.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .smplh import N_SMPLH_JOINTS, SJ, SMPLH_JOINT_NAMES

#: Where the embedded body's left-hand mitten joint goes (SMPL+H has finger joints there instead).
LEFT_HAND_JOINT = "left_middle1"


def smplh_parents() -> np.ndarray:
    """(52,) SMPL+H kinematic tree: SMPL's 22 body joints, then each hand's fingers chained 1 -> 2 -> 3
    from its wrist (by name)."""
    from .skeleton import PARENTS

    par = np.empty(N_SMPLH_JOINTS, dtype=np.int64)
    par[:22] = PARENTS[:22]
    for j, name in enumerate(SMPLH_JOINT_NAMES[22:], start=22):
        side, finger = name.split("_", 1)
        k = int(finger[-1])
        par[j] = SJ[f"{side}_wrist"] if k == 1 else SJ[f"{side}_{finger[:-1]}{k - 1}"]
    return par


def _affine_regressor(verts: np.ndarray, points: np.ndarray, k: int = 32) -> np.ndarray:
    """(P,V) rows of least-norm affine weights on each point's k nearest vertices that reproduce
    the point exactly (``W @ verts == points``, rows summing to 1)."""
    W = np.zeros((len(points), len(verts)))
    d = np.linalg.norm(verts[None] - points[:, None], axis=2)
    idx = np.argsort(d, axis=1)[:, :k]
    for i, (p, nn) in enumerate(zip(points, idx)):
        A = np.vstack([verts[nn].T, np.ones(len(nn))])  # (4,k)
        W[i, nn] = np.linalg.pinv(A) @ np.append(p, 1.0)
    return W


def embedded_smplh_model(body, hand, hand_scale: float = 1.0, n_betas: int = 16) -> dict[str, np.ndarray]:
    """SMPL+H-format arrays (float32 blend shapes) of ``body`` holding the right ``hand`` at rest."""
    if hand.side != "right":
        raise ValueError(f"the SMPL+H export mounts a right hand, got a {hand.side} hand")
    M = np.asarray(body.hand_mount, float)
    if not np.allclose(M[:3, :3], np.eye(3)):
        raise ValueError("the body's hand mount rotates the hand; the MANO pose correctives would not transfer")
    bj = {n: i for i, n in enumerate(body.joint_names)}
    Jw = body.rest_joints[bj["right_wrist"]]
    local = lambda x: hand_scale * (np.asarray(x) - hand.rest_joints[0]) + M[:3, 3] + Jw  # noqa: E731
    hv, hj = local(hand.v_template), local(hand.rest_joints)
    Vb, Vh = len(body.v_template), len(hv)
    verts = np.concatenate([body.v_template, hv])
    faces = np.concatenate([body.faces, hand.faces + Vb])

    # Rest joints: the body's by name; the right hand's from the hand; the left fingers mirror the
    # right ones (x -> -x) about the left wrist.
    J = np.zeros((N_SMPLH_JOINTS, 3))
    J[:22] = body.rest_joints[[bj[n] for n in SMPLH_JOINT_NAMES[:22]]]
    hand_to_smplh = np.array([SJ["right_wrist"] if n == "wrist" else SJ[f"right_{n}"] for n in hand.joint_names])
    J[hand_to_smplh[1:]] = hj[1:]
    mirror = np.array([-1.0, 1.0, 1.0])
    for n in hand.joint_names[1:]:
        J[SJ[f"left_{n}"]] = J[SJ["left_wrist"]] + (hj[hand.joint_names.index(n)] - Jw) * mirror

    W = np.zeros((Vb + Vh, N_SMPLH_JOINTS))
    body_cols = np.array([SJ.get(n, SJ[LEFT_HAND_JOINT]) for n in body.joint_names])
    W[:Vb] = body.weights @ np.eye(N_SMPLH_JOINTS)[body_cols]  # column sums: the mitten and left_middle1 merge
    W[Vb:] = hand.weights @ np.eye(N_SMPLH_JOINTS)[hand_to_smplh]

    # Regressor: the hand's own rows (exact for the scaled hand: rows sum to 1); elsewhere affine
    # weights on nearby body vertices that give the joint exactly.
    reg = np.zeros((N_SMPLH_JOINTS, Vb + Vh))
    others = np.setdiff1d(np.arange(N_SMPLH_JOINTS), hand_to_smplh)
    reg[others, :Vb] = _affine_regressor(body.v_template, J[others])
    reg[hand_to_smplh, Vb:] = hand.J_regressor

    # Pose correctives: feature block of SMPL+H joint s (its R - I) is columns 9(s-1):9s.
    posedirs = np.zeros((Vb + Vh, 3, 9 * (N_SMPLH_JOINTS - 1)), dtype=np.float32)
    for k, s in enumerate(hand_to_smplh[1:], start=1):
        posedirs[Vb:, :, 9 * (s - 1):9 * s] = hand_scale * hand.posedirs[:, :, 9 * (k - 1):9 * k]
    par = smplh_parents()
    return {
        "v_template": verts, "f": faces.astype(np.uint32), "J": J,
        "weights": W, "J_regressor": reg, "posedirs": posedirs,
        "shapedirs": np.zeros((Vb + Vh, 3, n_betas), dtype=np.float32),
        "kintree_table": np.stack([np.where(par < 0, 4294967295, par), np.arange(N_SMPLH_JOINTS)]).astype(np.int64),
        "hands_componentsl": np.eye(45), "hands_componentsr": np.eye(45),
        "hands_meanl": np.zeros(45), "hands_meanr": np.zeros(45),
        "bs_style": np.asarray("lbs"), "bs_type": np.asarray("lrotmin"),
    }


def write_embedded_smplh(out_dir: str | os.PathLike, body, hand, gender: str = "neutral",
                         hand_scale: float = 1.0) -> Path:
    """Write ``<out_dir>/smplh/SMPLH_<GENDER>.npz`` (the layout ``paths.smplh_dir`` expects)."""
    path = Path(out_dir) / "smplh" / f"SMPLH_{gender.upper()}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}.npz")
    np.savez_compressed(tmp, **embedded_smplh_model(body, hand, hand_scale))
    os.replace(tmp, path)
    return path
