"""The 45-D pose space: sampled plausible postures and the PCA basis fitted to them.

Postures are drawn from the grasp taxonomy of :mod:`.postures` (flat, relaxed,
spread, hook, fist, point, precision pinch with the index or the middle
finger, OK sign, tripod, lateral pinch,
cylinder wraps of several radii, precision sphere grasps) and from mixtures of
two of them, perturbed by posture synergies: a per-finger curl, a whole-hand
curl, a spread, and independent per-joint noise. Every sample is clamped to the
joint limits and rejected if two fingers interpenetrate (bone capsules) or a
finger sinks into the palm (see :mod:`.collisions`). PCA of the samples'
MANO axis-angle (joints 1..15) gives ``hands_mean``, ``hands_components`` (rows
by decreasing variance) and ``hands_coeffs``.
"""
from __future__ import annotations

import numpy as np

from ...seeding import derive_rng
from .collisions import CollisionModel
from .postures import LONG
from .skeleton import FINGER_JOINTS, Skeleton

#: Relative frequency of each base posture family (a name prefix of the canonical postures).
FAMILY_WEIGHTS: dict[str, float] = {
    "flat": 0.04, "relaxed": 0.12, "spread": 0.04, "hook": 0.05, "fist": 0.08, "point": 0.04,
    "pinch": 0.12, "ok_sign": 0.04, "tripod": 0.08, "lateral_pinch": 0.06,
    "cylinder": 0.20, "sphere": 0.15,
}
P_MIX = 0.3            # probability that a sample blends two base postures


def _families(postures: dict[str, np.ndarray]) -> tuple[list[str], np.ndarray]:
    names, w = [], []
    for fam, weight in FAMILY_WEIGHTS.items():
        members = [k for k in postures if k == fam or k.startswith(fam + "_") and fam in ("cylinder", "sphere", "pinch")]
        for k in members:
            names.append(k)
            w.append(weight / len(members))
    w = np.array(w)
    return names, w / w.sum()


def perturb(base: np.ndarray, rng: np.random.Generator, skel: Skeleton) -> np.ndarray:
    """Synergy + per-joint noise on postures (B,15,3), clamped to the joint limits."""
    B = len(base)
    d = base.copy()
    curl_all = rng.normal(0.0, 0.08, B)
    spread = rng.normal(0.0, 0.08, B)
    for f, gain in zip(LONG, (1.0, 0.3, -0.6, -1.2)):
        j1, j2, j3 = (j - 1 for j in FINGER_JOINTS[f])
        curl = rng.normal(0.0, 0.12, B) + curl_all
        d[:, j1, 0] += curl + rng.normal(0.0, 0.06, B)
        d[:, j2, 0] += curl + rng.normal(0.0, 0.06, B)
        d[:, j3, 0] += 0.8 * curl + rng.normal(0.0, 0.05, B)
        d[:, j1, 1] += gain * spread + rng.normal(0.0, 0.04, B)
        d[:, j1, 2] += rng.normal(0.0, 0.02, B)
        for j in (j2, j3):
            d[:, j, 1:] += rng.normal(0.0, 0.004, (B, 2))
    t1, t2, t3 = (j - 1 for j in FINGER_JOINTS["thumb"])
    d[:, t1] += rng.normal(0.0, 0.08, (B, 3))
    d[:, t2, 0] += rng.normal(0.0, 0.07, B)
    d[:, t2, 1:] += rng.normal(0.0, 0.03, (B, 2))
    d[:, t3, 0] += rng.normal(0.0, 0.07, B)
    d[:, t3, 1:] += rng.normal(0.0, 0.004, (B, 2))
    lo, hi = skel.joint_limits[1:, :, 0], skel.joint_limits[1:, :, 1]
    return np.clip(d, lo, hi)


def sample_postures(skel: Skeleton, postures: dict[str, np.ndarray], collision: CollisionModel,
                    n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` valid postures (n,15,3) and the index (n,) of the base posture each came from."""
    rng = derive_rng(seed, "embedded_hand", "postures")
    names, prob = _families(postures)
    bases = np.stack([postures[k] for k in names])
    out, origin = [], []
    got = 0
    for _ in range(60):
        B = 512
        k1 = rng.choice(len(names), size=B, p=prob)
        k2 = rng.choice(len(names), size=B, p=prob)
        alpha = np.where(rng.random(B) < P_MIX, rng.uniform(0.2, 0.8, B), 0.0)
        base = (1 - alpha)[:, None, None] * bases[k1] + alpha[:, None, None] * bases[k2]
        d = perturb(base, rng, skel)
        ok = collision.valid(d)
        out.append(d[ok])
        origin.append(k1[ok])
        got += int(ok.sum())
        if got >= n:
            break
    dofs = np.concatenate(out)[:n]
    if len(dofs) < n:
        raise RuntimeError(f"only {len(dofs)} of {n} postures passed the interpenetration checks")
    return dofs, np.concatenate(origin)[:n]


def fit_pca(pose45: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PCA of (N,45) axis-angle: mean (45,), components (45,45) rows by decreasing variance, coeffs (N,45)."""
    mean = pose45.mean(axis=0)
    X = pose45 - mean
    _, _, Vt = np.linalg.svd(X, full_matrices=True)
    # Deterministic signs: the largest-magnitude entry of each axis is positive.
    sign = np.sign(Vt[np.arange(len(Vt)), np.argmax(np.abs(Vt), axis=1)])
    Vt = Vt * sign[:, None]
    return mean, Vt, X @ Vt.T
