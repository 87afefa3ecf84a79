"""Canonical hand postures (grasp taxonomy) as joint angles, solved by small IKs.

A posture is a (15,3) array of [flexion, abduction, twist] angles (rad) of joints
1..15 about their ``joint_axes`` (see :mod:`.kinematics`). The precision grips
(pinch, tripod, lateral pinch, sphere) and the wrap grips (cylinder) are solved
by bounded least squares on the skeleton, so they really close on their
targets within the joint limits; the rest are set by hand from anatomy.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .collisions import CollisionModel
from .kinematics import fk_dofs
from .skeleton import FINGER_JOINTS, Skeleton

LONG = ("index", "middle", "ring", "pinky")
THUMB_PAD = 0.008  # thumb pad half-thickness (m), skin to bone axis


def empty() -> np.ndarray:
    return np.zeros((15, 3))


def set_finger(d: np.ndarray, finger: str, mcp: float, pip: float, dip: float, abd: float = 0.0) -> np.ndarray:
    """Write flexions (and MCP abduction) of a long finger into a (15,3) posture."""
    j1, j2, j3 = FINGER_JOINTS[finger]
    d[j1 - 1, 0], d[j1 - 1, 1] = mcp, abd
    d[j2 - 1, 0] = pip
    d[j3 - 1, 0] = dip
    return d


def set_thumb(d: np.ndarray, cmc: tuple[float, float, float], mcp: float, ip: float) -> np.ndarray:
    """Write the thumb: CMC (flexion, abduction, twist), MCP and IP flexion."""
    j1, j2, j3 = FINGER_JOINTS["thumb"]
    d[j1 - 1] = cmc
    d[j2 - 1, 0] = mcp
    d[j3 - 1, 0] = ip
    return d


@dataclass(frozen=True)
class Landmarks:
    """Rest positions of points used by the IKs: pads, tips, lateral sides (per finger)."""

    points: np.ndarray   # (P,3)
    joint: np.ndarray    # (P,) joint each point moves with
    index: dict          # name -> row


def landmarks(skel: Skeleton) -> Landmarks:
    pts, jts, idx = [], [], {}

    def add(name, p, j):
        idx[name] = len(pts)
        pts.append(p)
        jts.append(j)

    for finger, (j1, j2, j3) in FINGER_JOINTS.items():
        u, n = skel.direction[j3], skel.dorsal[j3]
        sq = skel.squash[j3]
        along = 0.55 * skel.length[j3]
        r = skel.r_start[j3] + (skel.r_end[j3] - skel.r_start[j3]) * 0.6
        add(f"{finger}_pad", skel.J[j3] + along * u - sq * r * n, j3)          # on the skin
        add(f"{finger}_padn", skel.J[j3] + along * u - (sq * r + 0.01) * n, j3)  # 1 cm out along the normal
        # The fingertip pad, nearer the tip: where a tip-to-tip pinch touches.
        along_t = 0.86 * skel.length[j3]
        r_t = 0.9 * skel.r_end[j3]
        add(f"{finger}_tpad", skel.J[j3] + along_t * u - sq * r_t * n, j3)
        add(f"{finger}_tpadn", skel.J[j3] + along_t * u - (sq * r_t + 0.01) * n, j3)
        add(f"{finger}_tip", skel.bone_end[j3], j3)
        for j in (j1, j2, j3):
            mid = skel.J[j] + 0.5 * skel.length[j] * skel.direction[j]
            add(f"{finger}_mid{j}", mid, j)
            # Where a thumb pad lies on the dorsal side of this phalanx.
            add(f"{finger}_over{j}", mid + (skel.squash[j] * skel.r_start[j] + THUMB_PAD) * skel.dorsal[j], j)
        # Where a thumb pad touches the radial (thumb-facing) side of the middle phalanx (lateral pinch).
        f_axis = skel.joint_axes[j2, 0]
        add(f"{finger}_lat", skel.J[j2] + 0.45 * skel.length[j2] * skel.direction[j2]
            + (skel.r_start[j2] + THUMB_PAD) * f_axis, j2)
    return Landmarks(np.array(pts), np.array(jts), idx)


class PostureSolver:
    """Bounded IK over chosen DOFs of a posture, with soft interpenetration penalties."""

    def __init__(self, skel: Skeleton, collision: CollisionModel | None = None):
        self.skel = skel
        self.collision = collision
        self.lm = landmarks(skel)
        self.lo = skel.joint_limits[1:, :, 0]
        self.hi = skel.joint_limits[1:, :, 1]

    def points(self, dofs: np.ndarray) -> dict[str, np.ndarray]:
        """Posed landmarks of one posture (15,3), by name."""
        return {k: v[0] for k, v in self.points_batch(dofs[None]).items()}

    def points_batch(self, dofs: np.ndarray) -> dict[str, np.ndarray]:
        """Posed landmarks (B,3) by name for postures (B,15,3)."""
        p = fk_dofs(self.skel.J, self.skel.joint_axes, dofs, self.lm.points, self.lm.joint)
        return {k: p[:, i] for k, i in self.lm.index.items()}

    def solve(self, start: np.ndarray, free: list[int], residual, reg: float = 0.02) -> np.ndarray:
        """Minimise ``residual(points) ++ reg * (x - start)`` over the DOFs of joints ``free``.

        ``residual`` maps a dict of posed landmarks with a leading batch axis (B,3)
        to residuals (B, R); the Jacobian is taken by batched finite differences.
        """
        start = np.clip(start, self.lo, self.hi)
        mask = np.zeros((15, 3), bool)
        mask[[j - 1 for j in free]] = True
        lo, hi = self.lo[mask], self.hi[mask]
        x0 = np.clip(start[mask], lo + 1e-9, hi - 1e-9)
        eps = 1e-6

        def batch(xs):
            d = np.repeat(start[None], len(xs), axis=0)
            d[:, mask] = xs
            r = [np.asarray(residual(self.points_batch(d))).reshape(len(xs), -1), reg * (xs - x0)]
            if self.collision is not None:
                fingers, palm = self.collision.penetration(d)
                r += [4.0 * np.maximum(fingers + 0.0005, 0.0), 4.0 * np.maximum(palm, 0.0)]
            return np.concatenate(r, axis=1)

        def fun(x):
            return batch(x[None])[0]

        def jac(x):
            # Forward differences, stepping away from the bound that is nearer.
            step = np.where(x + eps <= hi, eps, -eps)
            xs = np.concatenate([x[None], x[None] + np.diag(step)])
            r = batch(xs)
            return ((r[1:] - r[0]) / step[:, None]).T

        sol = least_squares(fun, x0, jac=jac, bounds=(lo, hi), xtol=1e-10, ftol=1e-10, max_nfev=200,
                            tr_solver="lsmr")
        out = start.copy()
        out[mask] = sol.x
        return out


def _thumb_joints() -> list[int]:
    return list(FINGER_JOINTS["thumb"])


def canonical_postures(skel: Skeleton, collision: CollisionModel | None = None) -> dict[str, np.ndarray]:
    """Named base postures (15,3) of the grasp taxonomy used to fit the pose space.

    With a ``collision`` model the IKs also keep the fingers apart and out of the palm.
    """
    S = PostureSolver(skel, collision)
    P: dict[str, np.ndarray] = {}
    P["flat"] = empty()

    relaxed = empty()
    for f, k in zip(LONG, (0.0, 0.08, 0.16, 0.24)):
        set_finger(relaxed, f, 0.30 + k, 0.45 + k, 0.25 + 0.5 * k)
    set_thumb(relaxed, (0.15, 0.10, 0.10), 0.20, 0.20)
    P["relaxed"] = relaxed

    spread = empty()
    for f, abd in zip(LONG, (0.30, 0.08, -0.18, -0.40)):
        set_finger(spread, f, 0.0, 0.05, 0.05, abd)
    set_thumb(spread, (-0.35, -0.30, 0.0), 0.0, 0.0)
    P["spread"] = spread

    hook = empty()
    for f in LONG:
        set_finger(hook, f, 0.10, 1.55, 1.05)
    set_thumb(hook, (0.10, 0.10, 0.10), 0.15, 0.15)
    P["hook"] = hook

    fist = empty()
    for f, k in zip(LONG, (0.0, 0.03, 0.06, 0.09)):
        set_finger(fist, f, 1.40 + k, 1.75, 0.95)
    set_thumb(fist, (0.55, 0.25, 0.35), 0.45, 0.45)
    # Thumb across the middle phalanges of index and middle, pad on the index; the fingers
    # only give way where they would sink into the palm.
    i2, m2 = FINGER_JOINTS["index"][1], FINGER_JOINTS["middle"][1]
    P["fist"] = S.solve(fist, _thumb_joints() + [j for f in LONG for j in FINGER_JOINTS[f]],
                        lambda p: p["thumb_pad"] - (0.7 * p[f"index_over{i2}"] + 0.3 * p[f"middle_over{m2}"]))

    # Precision pinch: thumb pad on index pad; the other fingers relaxed or curled away.
    pinch0 = relaxed.copy()
    set_finger(pinch0, "index", 0.55, 0.75, 0.45)
    set_thumb(pinch0, (0.45, 0.30, 0.35), 0.30, 0.30)
    P["pinch"] = S.solve(pinch0, _thumb_joints() + list(FINGER_JOINTS["index"]),
                         lambda p: _pads_touch(p, "thumb", "index", "tpad"))
    # Thumb tip to middle fingertip, the index out of the way.
    pm0 = relaxed.copy()
    set_finger(pm0, "middle", 0.6, 0.8, 0.45)
    set_finger(pm0, "index", 0.25, 0.3, 0.2, 0.1)
    set_thumb(pm0, (0.55, 0.30, 0.40), 0.30, 0.30)
    P["pinch_middle"] = S.solve(pm0, _thumb_joints() + list(FINGER_JOINTS["middle"]) + list(FINGER_JOINTS["index"]),
                                lambda p: _pads_touch(p, "thumb", "middle", "tpad"))
    ok = P["pinch"].copy()
    for f in ("middle", "ring", "pinky"):
        set_finger(ok, f, 0.10, 0.15, 0.10, {"middle": 0.0, "ring": -0.12, "pinky": -0.30}[f])
    P["ok_sign"] = ok

    # Tripod: thumb between index and middle pads.
    tri0 = relaxed.copy()
    set_finger(tri0, "index", 0.6, 0.8, 0.45)
    set_finger(tri0, "middle", 0.65, 0.85, 0.45)
    set_thumb(tri0, (0.5, 0.3, 0.4), 0.3, 0.3)
    P["tripod"] = S.solve(tri0, _thumb_joints() + list(FINGER_JOINTS["index"]) + list(FINGER_JOINTS["middle"]),
                          lambda p: np.concatenate([
                              p["thumb_padn"] - 0.5 * (p["index_padn"] + p["middle_padn"]),
                              _norm(p["index_pad"] - p["middle_pad"])[:, None] - 0.019], axis=1))

    # Lateral (key) pinch: thumb pad on the radial side of the curled index.
    key0 = P["fist"].copy()
    set_finger(key0, "index", 0.75, 1.30, 0.60)
    set_thumb(key0, (0.10, -0.10, 0.20), 0.20, 0.20)
    P["lateral_pinch"] = S.solve(key0, _thumb_joints(), lambda p: p["thumb_pad"] - p["index_lat"])

    point = P["fist"].copy()
    set_finger(point, "index", 0.05, 0.10, 0.05)
    P["point"] = point

    # Power (cylindrical) grasps: every phalanx midpoint and pad on a cylinder across the palm.
    for r in (0.015, 0.025, 0.035, 0.045):
        P[f"cylinder_{int(r * 1000)}mm"] = _cylinder(S, relaxed, r)
    # Precision sphere grasps: all five pads on a sphere in front of the palm.
    for r in (0.020, 0.035, 0.050):
        P[f"sphere_{int(r * 1000)}mm"] = _sphere(S, relaxed, r)
    return P


def _unit(x: np.ndarray) -> np.ndarray:
    return x / max(np.linalg.norm(x), 1e-12)


def _norm(x: np.ndarray) -> np.ndarray:
    return np.linalg.norm(x, axis=-1)


def _pads_touch(p: dict, a: str, b: str, pad: str = "pad") -> np.ndarray:
    """Pads of two fingers touching, face to face: (B,6)."""
    return np.concatenate([p[f"{a}_{pad}"] - p[f"{b}_{pad}"],
                           0.5 * ((p[f"{a}_{pad}n"] - p[f"{a}_{pad}"]) + (p[f"{b}_{pad}n"] - p[f"{b}_{pad}"]))], axis=1)


def _cylinder(S: PostureSolver, start: np.ndarray, r: float) -> np.ndarray:
    """Wrap grasp of a cylinder of radius r lying across the palm (axis ~ z, tilted toward the thumb)."""
    skel = S.skel
    axis = _unit(np.array([0.35, 0.0, 1.0]))
    palm_y = -0.016  # palmar skin under the MCPs
    centre = np.array([-0.070, palm_y - r, 0.0])

    def radial(p):
        q = p - centre
        return _norm(q - (q @ axis)[:, None] * axis)

    def res(p):
        out = []
        for f in LONG:
            j1, j2, j3 = FINGER_JOINTS[f]
            out += [radial(p[f"{f}_mid{j}"]) - (r + skel.r_start[j]) for j in (j1, j2, j3)]
            out += [radial(p[f"{f}_pad"]) - r]
        t1, t2, t3 = FINGER_JOINTS["thumb"]
        out += [radial(p[f"thumb_mid{t3}"]) - (r + skel.r_start[t3]), radial(p["thumb_pad"]) - r]
        return np.stack(out, axis=1)

    x = start.copy()
    for f in LONG:
        set_finger(x, f, 0.6, 0.9, 0.5)
    set_thumb(x, (0.5, 0.3, 0.4), 0.3, 0.3)
    free = [j for f in LONG for j in FINGER_JOINTS[f]] + _thumb_joints()
    return S.solve(x, free, res, reg=0.01)


def _sphere(S: PostureSolver, start: np.ndarray, r: float) -> np.ndarray:
    """Precision grasp of a sphere of radius r: the five pads on its surface, thumb opposite."""
    centre = np.array([-0.125 + 0.3 * r, -0.040 - 0.6 * r, 0.010])

    def res(p):
        out = [_norm(p[f"{f}_pad"] - centre) - r for f in LONG + ("thumb",)]
        # Pads face the centre.
        out += [0.5 * (_norm(p[f"{f}_padn"] - centre) - r - 0.01) for f in LONG + ("thumb",)]
        return np.stack(out, axis=1)

    x = start.copy()
    for f in LONG:
        set_finger(x, f, 0.5, 0.6, 0.4)
    set_thumb(x, (0.5, 0.3, 0.4), 0.3, 0.3)
    free = [j for f in LONG + ("thumb",) for j in FINGER_JOINTS[f]]
    return S.solve(x, free, res, reg=0.01)
