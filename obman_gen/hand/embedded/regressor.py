"""The joint regressor: each joint as a non-negative combination of a ring of skin vertices.

For joint ``j`` the support is the band of vertices of its chain that lie near
the plane through the joint orthogonal to its bone, i.e. a ring of skin
around the joint. The weights are non-negative, sum to 1, reproduce the rest
joint exactly (``J_regressor @ v_template == J`` to ~1e-9 m), and in the least
squares sense also reproduce the joint's analytic displacement under each
shape component, so joints follow the skin when ``betas`` change. A small
pull toward uniform weights spreads each row over its ring.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import linprog, minimize, nnls

from ..schema import N_JOINTS
from .skeleton import FINGER_JOINTS, JOINT_FINGER, Skeleton
from .skinning import CHAINS, ChainCoords

#: Half-thickness of the band (m) and its radius as a multiple of the bone half-width.
BAND = 0.0045
RADIUS = 1.9
MIN_SUPPORT = 10


def _in_hull(pts: np.ndarray, x: np.ndarray) -> bool:
    """Whether x is a convex combination of pts (an LP feasibility problem)."""
    A = np.concatenate([pts.T, np.ones((1, len(pts)))])
    res = linprog(np.zeros(len(pts)), A_eq=A, b_eq=np.concatenate([x, [1.0]]), bounds=(0, None), method="highs")
    return res.status == 0


def _support(skel: Skeleton, verts: np.ndarray, coords: ChainCoords, j: int) -> np.ndarray:
    """Vertex ids of the skin ring around joint j: a band across the bone, widened until it
    has at least ``MIN_SUPPORT`` vertices and surrounds the joint."""
    if j == 0:
        # The wrist: the skin ring around the forearm stump at the joint's plane.
        u, r, mine = np.array([1.0, 0.0, 0.0]), 0.05, np.ones(len(verts), bool)
    else:
        finger = JOINT_FINGER[j]
        u = skel.direction[j]
        r = RADIUS * skel.r_start[j] * (1.15 if j == FINGER_JOINTS["thumb"][0] else 1.0)
        mine = coords.chain == CHAINS.index(finger)
        if j == FINGER_JOINTS[finger][0]:
            mine |= coords.s < 0  # a chain's root joint sits in the palm; palm skin may help
    rel = verts - skel.J[j]
    along = rel @ u
    radial = np.linalg.norm(rel - along[:, None] * u, axis=1)
    for grow in (1.0, 1.5, 2.0, 2.5, 3.0, 4.0):
        idx = np.flatnonzero(mine & (np.abs(along) < grow * BAND) & (radial < (1 + 0.25 * (grow - 1)) * r))
        if len(idx) >= MIN_SUPPORT and _in_hull(verts[idx], skel.J[j]):
            return idx
    raise RuntimeError(f"no skin ring found around joint {j}")


def _solve_row(Vs: np.ndarray, target: np.ndarray, Ds: np.ndarray, dtarget: np.ndarray) -> np.ndarray:
    """Non-negative weights w (n,): Vs^T w = target and sum w = 1 exactly, tracking Ds in least squares.

    Args:
        Vs: (n,3) support vertices; target: (3,) joint. Ds: (n,3,S) their shape directions;
        dtarget: (3,S) the joint's shape displacements.
    """
    n = len(Vs)
    A_eq = np.concatenate([Vs.T, np.ones((1, n))])
    b_eq = np.concatenate([target, [1.0]])
    D = Ds.transpose(1, 2, 0).reshape(-1, n)
    d = dtarget.reshape(-1)
    lam = 0.15  # pull toward uniform weights, spreading the row over the ring
    scale = 1.0 / max(np.abs(D).max(), 1e-12)
    # Start: the least-squares optimum with the equalities as heavily weighted rows.
    big = 1e3
    w0, _ = nnls(np.concatenate([big * A_eq * [[1], [1], [1], [0.05]], D * scale, lam * np.eye(n)]),
                 np.concatenate([big * b_eq * [1, 1, 1, 0.05], d * scale, np.full(n, lam / n)]), maxiter=50 * n)

    def f(w):
        r1 = (D @ w - d) * scale
        r2 = lam * (w - 1.0 / n)
        return 0.5 * (r1 @ r1 + r2 @ r2), (D.T @ r1) * scale + lam * r2

    res = minimize(f, w0, jac=True, method="SLSQP", bounds=[(0.0, None)] * n,
                   constraints=[{"type": "eq", "fun": lambda w: A_eq @ w - b_eq, "jac": lambda w: A_eq}],
                   options={"ftol": 1e-16, "maxiter": 500})
    w = np.clip(res.x, 0.0, None)
    # Polish the equalities on the active set (the step is tiny, so w stays non-negative).
    act = w > 1e-9
    for _ in range(3):
        w[act] += np.linalg.lstsq(A_eq[:, act], b_eq - A_eq @ w, rcond=None)[0]
    if w.min() < 0 or np.abs(A_eq @ w - b_eq).max() > 1e-9:
        raise RuntimeError("joint regressor row could not reproduce its joint exactly")
    return w


def joint_regressor(skel: Skeleton, verts: np.ndarray, coords: ChainCoords, shapedirs: np.ndarray,
                    joint_dirs: np.ndarray) -> np.ndarray:
    """(16,V) dense regressor; rows non-negative, summing to 1, exact on the rest joints.

    Args:
        shapedirs: (V,3,S) vertex shape directions; joint_dirs: (16,3,S) joint displacements to track.
    """
    R = np.zeros((N_JOINTS, len(verts)))
    for j in range(N_JOINTS):
        idx = _support(skel, verts, coords, j)
        R[j, idx] = _solve_row(verts[idx], skel.J[j], shapedirs[idx], joint_dirs[j])
    return R
