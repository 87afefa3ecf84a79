"""Fabricated model files in the licensed formats (small, random, well-formed), shared by the tests
of the MANO and SMPL+H readers."""
from __future__ import annotations

import numpy as np
import scipy.sparse

MANO_V = 778
MANO_PARENTS = [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14]


def fake_mano_model(seed: int = 0) -> dict:
    """A MANO-release-style model dict (random but well-formed: 778 vertices, 16 joints, sparse regressor)."""
    rng = np.random.default_rng(seed)
    J = np.zeros((16, 3))
    for i in range(1, 16):
        J[i] = J[MANO_PARENTS[i]] + rng.normal(scale=0.02, size=3) + [-0.02, 0, 0]
    v = J[rng.integers(0, 16, MANO_V)] + rng.normal(scale=0.01, size=(MANO_V, 3))
    w = rng.random((MANO_V, 16)) ** 4
    w /= w.sum(1, keepdims=True)
    reg = rng.random((16, MANO_V)) * (rng.random((16, MANO_V)) < 0.05)
    reg[np.arange(16), np.arange(16)] += 1.0
    reg /= reg.sum(1, keepdims=True)
    comps = np.linalg.qr(rng.normal(size=(45, 45)))[0].T
    return {
        "v_template": v,
        "shapedirs": rng.normal(scale=0.002, size=(MANO_V, 3, 10)),
        "posedirs": rng.normal(scale=0.001, size=(MANO_V, 3, 135)),
        "J_regressor": scipy.sparse.csc_matrix(reg),
        "weights": w,
        "kintree_table": np.array([[4294967295] + MANO_PARENTS[1:], list(range(16))], dtype=np.uint32),
        "f": rng.integers(0, MANO_V, (1538, 3)).astype(np.uint32),
        "hands_components": comps,
        "hands_mean": rng.normal(scale=0.2, size=45),
        "hands_coeffs": rng.normal(size=(20, 45)),
        "J": reg @ v,
        "bs_style": "lbs",
        "bs_type": "lrotmin",
    }


BODY_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
PER_JOINT = 6  # octahedron around each joint


def _smplh_parents() -> list[int]:
    par = list(BODY_PARENTS)
    for wrist in (20, 21):
        for _finger in range(5):
            first = len(par)
            par += [wrist, first, first + 1]
    return par


SMPLH_PARENTS = _smplh_parents()


def fake_smplh_model(seed: int = 0) -> dict:
    """A 52-joint SMPL+H-format model: one small octahedron per joint, rigidly skinned to it."""
    rng = np.random.default_rng(seed)
    J = np.zeros((52, 3))
    for j in range(1, 52):
        off = rng.normal(scale=0.05, size=3)
        if j >= 22:  # fingers: along -x (right) / +x (left) from the wrist
            off = rng.normal(scale=0.01, size=3) + [0.03 if j < 37 else -0.03, 0, 0]
        J[j] = J[SMPLH_PARENTS[j]] + off
    octa = 0.01 * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    v = (J[:, None, :] + octa[None]).reshape(-1, 3)
    V = len(v)
    owner = np.repeat(np.arange(52), PER_JOINT)
    w = np.zeros((V, 52))
    w[np.arange(V), owner] = 1.0
    reg = np.zeros((52, V))
    reg[owner, np.arange(V)] = 1.0 / PER_JOINT
    tri = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    f = (tri[None] + PER_JOINT * np.arange(52)[:, None, None]).reshape(-1, 3)
    kt = np.array([[4294967295] + SMPLH_PARENTS[1:], list(range(52))], dtype=np.int64)
    return {
        "v_template": v,
        "f": f.astype(np.uint32),
        "shapedirs": rng.normal(scale=0.002, size=(V, 3, 16)),
        "posedirs": rng.normal(scale=0.001, size=(V, 3, 51 * 9)),
        "J_regressor": reg,
        "weights": w,
        "kintree_table": kt,
        "hands_componentsl": np.eye(45),
        "hands_componentsr": np.eye(45),
        "hands_meanl": rng.normal(scale=0.1, size=45),
        "hands_meanr": rng.normal(scale=0.1, size=45),
        "bs_style": "lbs",
        "bs_type": "lrotmin",
    }
