"""The body's skin as an implicit surface: primitives on the rest skeleton, smooth-unioned.

Primitives are round cones, ellipsoids and spheres (:mod:`obman_gen.hand.embedded.sdf`)
for the torso, neck, head (cranium, jaw, chin, cheeks, brow, nose, eye sockets,
eyes, lips, ears), arms, a left mitten hand (palm, thumb, fused fingers) and legs
(thighs, knees, calves, feet); the right forearm and the left one are lofts fitted
to the hand's wrist stump (:mod:`.wrist`). Each primitive belongs to a joint (the
rigid part it moves with, used for skinning and segmentation) and is combined
with the field so far by a smooth union (or a smooth subtraction for the eye
sockets) of its own blend size. The body is in the T-pose frame of
:mod:`.skeleton`; sizes are at the design scale and multiplied by ``scale``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..hand.embedded import sdf
from .skeleton import BODY_PART_LABELS, JOINT_LABEL, J, rest_joints
from .wrist import ForearmLoft, WristProfile

FAR = 1.0


@dataclass
class BodyShapeParams:
    """Shape knobs (dimensionless multipliers; 1 = the design body)."""

    scale: float = 1.0      # overall size (hand length / design hand length)
    girth: float = 1.0      # torso and limb thickness
    shoulders: float = 1.0  # breadth of the chest and shoulder girdle
    hips: float = 1.0       # breadth of the pelvis

    @classmethod
    def sample(cls, rng: np.random.Generator, scale: float = 1.0) -> "BodyShapeParams":
        return cls(scale=scale, girth=float(rng.uniform(0.9, 1.15)), shoulders=float(rng.uniform(0.94, 1.06)),
                   hips=float(rng.uniform(0.94, 1.08)))


@dataclass
class Primitive:
    """``fn(points) -> (N,)`` signed distance, its bounding box, joint, label and blend."""

    fn: Callable[[np.ndarray], np.ndarray]
    lo: np.ndarray
    hi: np.ndarray
    joint: int
    k: float
    subtract: bool = False
    label: int = 0  # 0: the joint's label

    def __post_init__(self):
        if not self.label:
            self.label = int(JOINT_LABEL[self.joint])

    @property
    def margin(self) -> float:
        """Outside its box grown by this much a primitive is skipped: there it cannot change the
        field within ~2 cm of the surface (where meshing and projection look)."""
        return self.k + 0.02


def _ellipsoid(c, r, joint, k, axes=None, **kw) -> Primitive:
    c, r = np.asarray(c, float), np.asarray(r, float)
    ax = np.eye(3) if axes is None else np.asarray(axes, float)
    ext = np.abs(ax.T) @ r
    return Primitive(lambda p: sdf.ellipsoid(p, c, ax, r), c - ext, c + ext, joint, k, **kw)


def _sphere(c, r, joint, k, **kw) -> Primitive:
    c = np.asarray(c, float)
    return Primitive(lambda p: np.linalg.norm(p - c, axis=1) - r, c - r, c + r, joint, k, **kw)


def _cone(a, b, ra, rb, joint, k, up=None, squash=1.0, **kw) -> Primitive:
    a, b = np.asarray(a, float), np.asarray(b, float)
    rmax = max(ra, rb)
    if up is None or squash == 1.0:
        fn = lambda p: sdf.round_cone(p, a, b, ra, rb)  # noqa: E731
    else:
        ab = (b - a) / np.linalg.norm(b - a)
        up = np.asarray(up, float)
        up = up - (up @ ab) * ab
        up /= np.linalg.norm(up)
        fn = lambda p: sdf.squashed_round_cone(p, a, b, ra, rb, up, squash)  # noqa: E731
    return Primitive(fn, np.minimum(a, b) - rmax, np.maximum(a, b) + rmax, joint, k, **kw)


def _loft(loft: ForearmLoft, origin: np.ndarray, mirror: bool, joint: int, k: float) -> Primitive:
    """A forearm loft placed at a wrist; ``mirror`` flips x (the left arm)."""
    sx = -1.0 if mirror else 1.0
    origin = np.asarray(origin, float)

    def fn(p):
        q = p - origin
        q = q * np.array([sx, 1.0, 1.0])
        return loft(q)

    lo, hi = loft.bounds()
    if mirror:
        lo, hi = lo * [-1, 1, 1], hi * [-1, 1, 1]
        lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
    return Primitive(fn, origin + lo, origin + hi, joint, k)


@dataclass
class BodySDF:
    """The skin's signed distance field; call it on (N,3) body-frame points -> (N,)."""

    params: BodyShapeParams
    wrist: WristProfile
    joints: np.ndarray = field(init=False)
    prims: list[Primitive] = field(init=False)
    loft: ForearmLoft = field(init=False)

    def __post_init__(self):
        self.joints = rest_joints(self.params.scale)
        self.prims = self._primitives()

    # -- construction -------------------------------------------------------------------------
    def _primitives(self) -> list[Primitive]:
        P = self.params
        s, g, sh, hp = P.scale, P.girth, P.shoulders, P.hips
        Jt = self.joints
        out: list[Primitive] = []

        def X(v, wide=1.0):
            """Design-scale point -> scaled point, with the x offset scaled by ``wide``."""
            v = np.asarray(v, float)
            return s * np.array([v[0] * wide, v[1], v[2]])

        def both(make):
            """Add a left-side primitive (x >= 0 in design coordinates) and its mirror."""
            for m in (1.0, -1.0):
                out.append(make(m))

        # ---- torso ---------------------------------------------------------------------------
        out.append(_ellipsoid(X([0, -0.03, -0.005]), s * np.array([0.160 * hp, 0.115, 0.105 * g]), J["pelvis"], 0.0))
        both(lambda m: _ellipsoid(X([0.068 * m, -0.085, -0.045], hp), s * np.array([0.088, 0.10, 0.078 * g]),
                                  J["pelvis"], 0.04 * s))
        out.append(_ellipsoid(X([0, 0.10, 0.005]), s * np.array([0.138 * g, 0.13, 0.102 * g]), J["spine1"], 0.05 * s))
        out.append(_ellipsoid(X([0, 0.22, -0.005]), s * np.array([0.145 * sh, 0.12, 0.104 * g]), J["spine2"],
                              0.05 * s))
        out.append(_ellipsoid(X([0, 0.325, -0.005]), s * np.array([0.158 * sh, 0.135, 0.108 * g]), J["spine3"],
                              0.05 * s))
        both(lambda m: _ellipsoid(X([0.068 * m, 0.34, 0.045], sh), s * np.array([0.072, 0.055, 0.05 * g]),
                                  J["spine3"], 0.03 * s))
        # Shoulder girdle and trapezius slopes (collars).
        both(lambda m: _cone(X([0.0, 0.415, -0.04]), X([0.165 * m, 0.425, -0.045], sh), 0.062 * s * g,
                             0.055 * s * g, J["left_collar" if m > 0 else "right_collar"], 0.035 * s))
        both(lambda m: _cone(X([0.03 * m, 0.485, -0.045]), X([0.16 * m, 0.445, -0.05], sh), 0.045 * s,
                             0.04 * s, J["left_collar" if m > 0 else "right_collar"], 0.03 * s))
        # ---- neck and head -------------------------------------------------------------------
        out.append(_cone(X([0, 0.44, -0.035]), X([0, 0.60, -0.012]), 0.058 * s * g, 0.050 * s, J["neck"], 0.03 * s))
        hj = J["head"]
        out.append(_ellipsoid(X([0, 0.665, -0.012]), s * np.array([0.076, 0.10, 0.095]), hj, 0.03 * s))
        out.append(_ellipsoid(X([0, 0.618, 0.032]), s * np.array([0.060, 0.072, 0.062]), hj, 0.03 * s))
        out.append(_sphere(X([0, 0.558, 0.070]), 0.022 * s, hj, 0.025 * s))
        both(lambda m: _cone(X([0.052 * m, 0.60, -0.01]), X([0.012 * m, 0.553, 0.066]), 0.018 * s, 0.016 * s,
                             hj, 0.02 * s))
        both(lambda m: _sphere(X([0.045 * m, 0.638, 0.058]), 0.022 * s, hj, 0.02 * s))
        out.append(_cone(X([-0.037, 0.676, 0.077]), X([0.037, 0.676, 0.077]), 0.0135 * s, 0.0135 * s, hj,
                         0.015 * s))
        both(lambda m: _sphere(X([0.033 * m, 0.654, 0.099]), 0.0175 * s, hj, 0.008 * s, subtract=True))
        both(lambda m: _sphere(X([0.033 * m, 0.654, 0.076]), 0.0125 * s, hj, 0.004 * s))
        out.append(_cone(X([0, 0.662, 0.088]), X([0, 0.622, 0.110]), 0.008 * s, 0.0105 * s, hj, 0.008 * s))
        both(lambda m: _sphere(X([0.0115 * m, 0.621, 0.098]), 0.0085 * s, hj, 0.010 * s))
        out.append(_cone(X([-0.021, 0.592, 0.087]), X([0.021, 0.592, 0.087]), 0.0075 * s, 0.0075 * s, hj,
                         0.01 * s))
        out.append(_cone(X([-0.018, 0.578, 0.085]), X([0.018, 0.578, 0.085]), 0.0070 * s, 0.0070 * s, hj,
                         0.01 * s))
        both(lambda m: _ellipsoid(X([0.079 * m, 0.647, -0.008]), s * np.array([0.011, 0.030, 0.018]), hj,
                                  0.006 * s))
        # ---- arms ----------------------------------------------------------------------------
        self.loft = ForearmLoft(self.wrist, x_end=float(np.linalg.norm(Jt[J["right_elbow"]] - Jt[J["right_wrist"]])),
                                elbow_ry=0.036 * s * g, elbow_rz=0.041 * s * g)
        for side, m in (("left", 1.0), ("right", -1.0)):
            S, E, W = Jt[J[f"{side}_shoulder"]], Jt[J[f"{side}_elbow"]], Jt[J[f"{side}_wrist"]]
            sj, ej = J[f"{side}_shoulder"], J[f"{side}_elbow"]
            out.append(_ellipsoid(S + s * np.array([0.008 * m, 0.012, 0.0]), s * np.array([0.068, 0.056, 0.058]) * g,
                                  sj, 0.035 * s))
            out.append(_cone(S + s * np.array([0.02 * m, 0, 0]), E, 0.047 * s * g, 0.037 * s * g, sj, 0.03 * s))
            out.append(_ellipsoid(0.5 * (S + E) + s * np.array([0.01 * m, -0.002, 0.022]),
                                  s * np.array([0.085, 0.036 * g, 0.030 * g]), sj, 0.03 * s))
            out.append(_ellipsoid(0.5 * (S + E) + s * np.array([-0.01 * m, 0.004, -0.024]),
                                  s * np.array([0.09, 0.037 * g, 0.030 * g]), sj, 0.03 * s))
            out.append(_sphere(E, 0.036 * s * g, ej, 0.02 * s))
            out.append(_loft(self.loft, W, mirror=(side == "left"), joint=ej, k=0.02 * s))
        # ---- left mitten hand ----------------------------------------------------------------
        W, K = Jt[J["left_wrist"]], Jt[J["left_hand"]]
        wj, hj2 = J["left_wrist"], J["left_hand"]
        fingers = BODY_PART_LABELS["leftHandIndex1"]
        y = np.array([0.0, 1.0, 0.0])
        out.append(_cone(W + s * np.array([0.008, 0.0, 0.0]), K + s * np.array([0.0, 0.0, -0.003]), 0.028 * s,
                         0.040 * s, wj, 0.012 * s, up=y, squash=0.42))
        out.append(_cone(W + s * np.array([0.018, -0.008, 0.018]), W + s * np.array([0.055, -0.010, 0.034]),
                         0.016 * s, 0.012 * s, wj, 0.012 * s))
        out.append(_cone(W + s * np.array([0.05, -0.010, 0.036]), W + s * np.array([0.093, -0.014, 0.066]),
                         0.0115 * s, 0.0092 * s, wj, 0.01 * s, label=fingers))
        out.append(_cone(K + s * np.array([-0.006, 0.0, 0.0]), K + s * np.array([0.082, -0.014, 0.002]), 0.040 * s,
                         0.031 * s, hj2, 0.012 * s, up=y, squash=0.30))
        # ---- legs ----------------------------------------------------------------------------
        for side, m in (("left", 1.0), ("right", -1.0)):
            Hp, Kn, A, F = (Jt[J[f"{side}_{n}"]] for n in ("hip", "knee", "ankle", "foot"))
            hj3, kj, aj, fj = (J[f"{side}_{n}"] for n in ("hip", "knee", "ankle", "foot"))
            out.append(_cone(Hp + s * np.array([-0.004 * m, -0.03, 0.0]), Kn, 0.088 * s * g, 0.054 * s * g, hj3,
                             0.04 * s))
            out.append(_ellipsoid(0.55 * Hp + 0.45 * Kn + s * np.array([0.0, 0.0, 0.022]),
                                  s * np.array([0.068 * g, 0.15, 0.065 * g]), hj3, 0.04 * s))
            out.append(_sphere(Kn, 0.050 * s * g, kj, 0.03 * s))
            out.append(_sphere(Kn + s * np.array([0.0, 0.004, 0.038]), 0.028 * s, kj, 0.02 * s))
            out.append(_cone(Kn, A, 0.049 * s * g, 0.033 * s, kj, 0.03 * s))
            out.append(_ellipsoid(0.7 * Kn + 0.3 * A + s * np.array([0.0, -0.02, -0.035]),
                                  s * np.array([0.050 * g, 0.11, 0.048 * g]), kj, 0.035 * s))
            out.append(_sphere(A, 0.034 * s, aj, 0.02 * s))
            out.append(_sphere(A + s * np.array([0.0, -0.035, -0.03]), 0.037 * s, aj, 0.02 * s))
            out.append(_cone(A + s * np.array([0.0, -0.04, -0.005]), F, 0.040 * s, 0.046 * s, aj, 0.025 * s,
                             up=y, squash=0.62))
            out.append(_cone(F + s * np.array([0.0, -0.004, 0.0]), F + s * np.array([0.006 * m, -0.01, 0.065]),
                             0.045 * s, 0.036 * s, fj, 0.02 * s, up=y, squash=0.5))
        return out

    # -- evaluation ---------------------------------------------------------------------------
    def __call__(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64)
        order = None
        if len(p) > 1 and np.any(np.diff(p[:, 0]) < 0):
            order = np.argsort(p[:, 0], kind="stable")
            p = p[order]
        x = p[:, 0]
        d = np.full(len(p), FAR)
        for prim in self.prims:
            m = prim.margin
            i0, i1 = np.searchsorted(x, [prim.lo[0] - m, prim.hi[0] + m])
            if i1 <= i0:
                continue
            q = p[i0:i1]
            ok = ((q[:, 1] >= prim.lo[1] - m) & (q[:, 1] <= prim.hi[1] + m)
                  & (q[:, 2] >= prim.lo[2] - m) & (q[:, 2] <= prim.hi[2] + m))
            idx = np.flatnonzero(ok) + i0
            if not len(idx):
                continue
            f = prim.fn(p[idx])
            if prim.subtract:
                d[idx] = sdf.smax(d[idx], -f, prim.k)
            else:
                d[idx] = sdf.smin(d[idx], f, prim.k)
        if order is not None:
            out = np.empty_like(d)
            out[order] = d
            d = out
        return d

    def value_and_gradient(self, p: np.ndarray, eps: float = 2e-5) -> tuple[np.ndarray, np.ndarray]:
        """(N,) values and (N,3) forward-difference gradients, in one batched evaluation."""
        n = len(p)
        offs = np.concatenate([np.zeros((1, 3)), eps * np.eye(3)])
        vals = self((p[None] + offs[:, None]).reshape(-1, 3)).reshape(4, n)
        return vals[0], ((vals[1:4] - vals[0]) / eps).T

    def gradient(self, p: np.ndarray, eps: float = 2e-5) -> np.ndarray:
        return self.value_and_gradient(p, eps)[1]

    def nearest_primitive(self, p: np.ndarray) -> np.ndarray:
        """(N,) index of the union primitive nearest each point (by its own distance)."""
        best = np.full(len(p), np.inf)
        arg = np.zeros(len(p), dtype=np.int64)
        for i, prim in enumerate(self.prims):
            if prim.subtract:
                continue
            f = prim.fn(p)
            better = f < best
            best[better], arg[better] = f[better], i
        return arg

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.min([q.lo for q in self.prims if not q.subtract], axis=0) - 0.01
        hi = np.max([q.hi for q in self.prims if not q.subtract], axis=0) + 0.01
        return lo, hi

    def primitive_joints(self) -> np.ndarray:
        return np.array([q.joint for q in self.prims], dtype=np.int64)

    def primitive_labels(self) -> np.ndarray:
        return np.array([q.label for q in self.prims], dtype=np.int64)

