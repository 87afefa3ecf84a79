"""Grasp quality: L1 grasp wrench space, epsilon and volume, ObMan ranking score.

This mirrors GraspIt's ``L1GWS`` + ``QualEpsilon`` / ``QualVolume`` (the measures
ObMan ranks its grasps with, via ikalevatykh/mano_grasp):

* Every contact gets a point-contact-with-friction cone linearised by
  ``n_edges`` edges (GraspIt: 8).  Edge ``k`` of contact ``i`` is the unit
  wrench ``w = [f, (r x f) / max_radius]`` with ``f = n_in + mu (cos t_k t1 +
  sin t_k t2)``: the normal component has magnitude 1, so forces are in units
  of "one normal force" and the whole wrench space is dimensionless.  Dividing
  the torque by ``max_radius`` (GraspIt: the object's max distance from its
  centre of mass to a vertex) makes torques commensurate with forces and the
  measures invariant to the object's size.
* The L1 GWS is the convex hull of all edge wrenches of all contacts (qhull via
  :class:`scipy.spatial.ConvexHull`), the origin is *not* added.
* ``epsilon`` (GraspIt ``QualEpsilon::evaluate``) = radius of the largest
  origin-centred ball inside the hull = min over hull facets of ``-offset``
  for qhull's unit-normal facet equations ``a.w + offset <= 0``.  It is -1.0
  when the grasp is not force closure: origin outside the hull, or hull
  degenerate (rank of the centred wrenches < 6, i.e. fewer than 7 affinely
  independent wrenches; qhull failure) - GraspIt then has no hyperplanes and
  also returns -1.
* ``volume`` (GraspIt ``QualVolume``) = the hull's 6-D volume (qhull
  ``totvol``), 0.0 when degenerate.
* :func:`grasp_score` is the ObMan ranking ``G = gamma_palm sqrt(N_p) ||[eps, v]||``.

Sign convention.  ``normals`` are the object's *outward* unit normals (what a
mesh gives).  The hand pushes on the object, so the contact force applied to
the object points into it: ``n_in = -n``.  For an even ``n_edges`` the edge
set of a cone is symmetric in the tangent plane, so flipping the normal sign
maps the whole wrench set to its negation; the hull is then point-reflected,
which leaves both epsilon (an origin-centred ball) and volume unchanged - the
sign matters for the wrenches themselves, not for the two measures.

qhull options.  Plain ``"Qx"`` (qhull's/scipy's default in 6-D: exact
pre-merges), accurate to ~1e-15 here.  GraspIt itself calls ``qhull Pp n Qx
C-0.0001``; the centrum pre-merge ``C-0.0001`` moves facets by up to ~3e-4 and
changes volumes by ~1e-5 relative, so we do not use it.  Only if that plain
run raises (near-degenerate but full-rank input) do we retry once with ``"QJ"``
(joggled input, as other GraspIt-derived planners such as Simox use); qhull's
joggle uses a fixed seed, so results stay deterministic.  Never pass ``Qbb``:
scipy's ConvexHull then rescales the caller's array in place and returns
equations in the scaled space.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial import ConvexHull as _ConvexHull3D  # the projections' hulls (kept apart from the 6-D one)

__all__ = ["friction_cone_wrenches", "epsilon_volume", "grasp_score"]

QHULL_OPTIONS = "Qx"
QHULL_FALLBACK_OPTIONS = "QJ"
# Origin this close to a facet (in wrench units, where normal forces are 1)
# counts as on the boundary: epsilon 0.0 rather than -1.0.  Covers qhull
# round-off (~1e-15 with Qx, ~1e-10 with QJ's joggle).
ORIGIN_TOL = 1e-9
# Singular values below RANK_RTOL * largest count as zero in the rank test.
RANK_RTOL = 1e-10
_NO_CLOSURE = (-1.0, 0.0)


def _as_vectors(name: str, a: ArrayLike, n: int | None = None) -> np.ndarray:
    """Validate an (N, 3) float array of finite values (N == n if given)."""
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} must have {n} rows like points, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values")
    return arr


def _unit(name: str, v: np.ndarray, min_norm: float = 1e-12) -> np.ndarray:
    """Row-normalise (N, 3) vectors, refusing (near-)zero rows."""
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    if np.any(norm < min_norm):
        bad = int(np.argmax(norm[:, 0] < min_norm))
        raise ValueError(f"{name}[{bad}] has (near-)zero length")
    return v / norm


def _tangent_basis(n: np.ndarray, tangents: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal (t1, t2), each (N, 3), with t1, t2, n right-handed.

    Without ``tangents``: t1 = normalize(n x e), e the coordinate axis least
    aligned with n (lowest index on ties) - never parallel to n, deterministic.
    With ``tangents``: t1 = tangents projected orthogonal to n, normalised.
    """
    if tangents is None:
        e = np.eye(3)[np.argmin(np.abs(n), axis=1)]
        t1 = np.cross(n, e)
    else:
        t1 = tangents - np.sum(tangents * n, axis=1, keepdims=True) * n
    # Unit-length rows here, so 1e-9 means "tangent within ~1e-9 rad of n".
    t1 = _unit("tangents (projected orthogonal to normals)", t1, 1e-9)
    return t1, np.cross(n, t1)


def friction_cone_wrenches(
    points: ArrayLike,
    normals: ArrayLike,
    center: ArrayLike,
    max_radius: float,
    mu: float,
    n_edges: int = 8,
    tangents: ArrayLike | None = None,
) -> np.ndarray:
    """Unit wrenches of the linearised friction-cone edges of all contacts.

    Args:
        points: (N, 3) contact points on the object, metres.
        normals: (N, 3) outward object surface normals (normalised here).
        center: (3,) torque origin (the object's centre of mass), metres.
        max_radius: > 0, metres; torques are divided by it (GraspIt: max
            distance from the centre of mass to an object vertex).
        mu: >= 0 Coulomb friction coefficient.
        n_edges: >= 3 cone edges per contact (GraspIt: 8).
        tangents: optional (N, 3) first tangent direction per contact
            (projected orthogonal to the normal); default see ``_tangent_basis``.

    Returns:
        (N * n_edges, 6) wrenches ``[fx, fy, fz, tx, ty, tz]``, contact-major
        (row ``i * n_edges + k`` is edge k of contact i), dimensionless:
        ``f = -n + mu (cos th_k t1 + sin th_k t2)`` with ``th_k = 2 pi k /
        n_edges`` (force the hand applies, pushing into the object) and
        ``tau = ((p - center) x f) / max_radius``.
    """
    p = _as_vectors("points", points)
    n = _unit("normals", _as_vectors("normals", normals, p.shape[0]))
    c = np.asarray(center, dtype=np.float64)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ValueError(f"center must be a finite (3,) vector, got shape {c.shape}")
    if not (np.ndim(max_radius) == 0 and np.isfinite(max_radius) and max_radius > 0):
        raise ValueError(f"max_radius must be a finite positive scalar, got {max_radius!r}")
    if not (np.ndim(mu) == 0 and np.isfinite(mu) and mu >= 0):
        raise ValueError(f"mu must be a finite non-negative scalar, got {mu!r}")
    if isinstance(n_edges, bool) or not isinstance(n_edges, (int, np.integer)) or n_edges < 3:
        raise ValueError(f"n_edges must be an integer >= 3, got {n_edges!r}")
    t = None if tangents is None else _as_vectors("tangents", tangents, p.shape[0])

    t1, t2 = _tangent_basis(n, t)
    theta = 2.0 * np.pi * np.arange(n_edges) / n_edges
    # (N, K, 3): inward unit normal plus mu times the k-th tangent direction.
    f = -n[:, None, :] + float(mu) * (
        np.cos(theta)[None, :, None] * t1[:, None, :]
        + np.sin(theta)[None, :, None] * t2[:, None, :]
    )
    tau = np.cross((p - c)[:, None, :], f) / float(max_radius)
    return np.concatenate([f, tau], axis=-1).reshape(-1, 6)


def _hull(w: np.ndarray, joggle: bool = False) -> ConvexHull | None:
    """qhull with the plain options, then the joggle fallback (joggle first with ``joggle``);
    None if both fail."""
    for options in (QHULL_FALLBACK_OPTIONS, QHULL_OPTIONS) if joggle else (QHULL_OPTIONS, QHULL_FALLBACK_OPTIONS):
        try:
            # Copy: qhull must never see (or be able to touch) the caller's array.
            return ConvexHull(np.array(w, dtype=np.float64, order="C"), qhull_options=options)
        except QhullError:
            continue
    return None


def projection_inradius(w: np.ndarray) -> float:
    """The smaller inradius about the origin of the 3-D hulls of the force part and of the torque
    part of wrenches ``w`` (M, 6); -1.0 when either cannot surround the origin (flat, or all on one
    side of a plane through it).

    It bounds epsilon from above: a linear projection of the 6-D ball of radius epsilon inside the
    hull is the 3-D ball of that radius inside the projected hull. So when it is not positive no
    6-D ball fits, and a search can tell from it alone that a candidate cannot reach a given
    energy. Two 3-D hulls cost a fraction of the 6-D one, and most potential-quality evaluations
    in the search (93% measured on a bottle) fail here.
    """
    r = np.inf
    for part in (w[:, :3], w[:, 3:]):
        mean = part.mean(axis=0)
        if np.all(part @ mean > 1e-9):  # the mean direction separates them from the origin: no hull needed
            return -1.0
        try:
            h = _ConvexHull3D(np.array(part, dtype=np.float64, order="C"))
        except QhullError:
            return -1.0  # flat projection: the 6-D hull is flat too
        r = min(r, float(-np.max(h.equations[:, -1])))
    return r


def projections_enclose_origin(w: np.ndarray, tol: float = 1e-12) -> bool:
    """False when the force part or the torque part of wrenches ``w`` (M, 6) alone cannot
    surround the origin (by more than ``tol``): then epsilon is not positive
    (:func:`projection_inradius`)."""
    return projection_inradius(w) >= tol


def certainly_open(w: np.ndarray) -> np.ndarray:
    """(B,) True where the wrench sets ``w`` (B, M, 6) are certainly not force closure by the
    cheapest tests, batched: fewer than 7 wrenches, rank of the centred wrenches below 6, or the
    force part or the torque part all on one side of the plane through the origin normal to its
    mean. False leaves the question open (the projections' hulls and the 6-D hull decide).

    Why batched: a search rates thousands of small wrench sets, and these tests end about 70% of
    them (measured on a bottle) for a fraction of one call's overhead each.
    """
    w = np.asarray(w, dtype=np.float64)
    if w.shape[1] < 7:
        return np.ones(len(w), dtype=bool)
    # Degenerate (flat) hull: fewer than 7 affinely independent wrenches. Decided here, not by
    # qhull, so that e.g. an antipodal pair (no torque about its axis) is reliably "no closure"
    # and never joggled into a sliver.
    s = np.linalg.svd(w - w.mean(axis=1, keepdims=True), compute_uv=False)
    flat = (s[:, 0] == 0.0) | (np.count_nonzero(s > RANK_RTOL * s[:, :1], axis=1) < 6)
    # The mean direction separates a part from the origin: no hull about the origin.
    one_side = np.zeros(len(w), dtype=bool)
    for part in (w[..., :3], w[..., 3:]):
        mean = part.mean(axis=1)
        one_side |= np.all(np.einsum("bmi,bi->bm", part, mean) > 1e-9, axis=1)
    return flat | one_side


def epsilon_upper_bound(w: np.ndarray) -> float:
    """An upper bound on the epsilon of wrenches ``w`` (M, 6) from the cheap tests alone
    (:func:`certainly_open`, :func:`projection_inradius`); -1.0 when they prove no force closure."""
    if certainly_open(w[None])[0]:
        return -1.0
    r = projection_inradius(w)
    return r if r >= 1e-12 else -1.0


def origin_outside_hull(w: np.ndarray) -> bool:
    """True when the origin is certainly outside the convex hull of wrenches ``w`` (M, 6).

    A feasibility LP (HiGHS): is there a convex combination of the rows that is 0? Infeasible
    means the origin lies outside by more than the solver's tolerance (~1e-7, far above
    ``ORIGIN_TOL``), so the grasp is not force closure and qhull is not needed. Why: in 6-D a
    hull of a hundred-odd wrenches costs ~0.2 s, the LP ~5 ms, and most executions of a
    search fail closure. Any other solver outcome returns False (qhull decides).
    """
    m = len(w)
    res = linprog(np.zeros(m), A_eq=np.vstack([w.T, np.ones((1, m))]), b_eq=np.r_[np.zeros(6), 1.0],
                  bounds=(0, None), method="highs")
    return res.status == 2


def epsilon_volume(
    points: ArrayLike,
    normals: ArrayLike,
    center: ArrayLike,
    max_radius: float,
    mu: float,
    n_edges: int = 8,
    tangents: ArrayLike | None = None,
) -> tuple[float, float]:
    """GraspIt epsilon and volume of the L1 grasp wrench space.

    Arguments as in :func:`friction_cone_wrenches` (points and outward normals
    (N, 3) in metres; N may be 0).

    Returns:
        ``(epsilon, volume)``, dimensionless.  epsilon = distance from the origin
        to the nearest hull facet (> 0 for force closure; 0.0 when the origin is
        within ``ORIGIN_TOL`` of the boundary); ``(-1.0, 0.0)`` when the origin
        is outside the hull or the hull is degenerate (rank of the centred
        wrenches < 6, qhull failure).  volume = 6-D hull volume.
    """
    return wrench_space_quality(friction_cone_wrenches(points, normals, center, max_radius, mu, n_edges, tangents))


def wrench_space_quality(w: np.ndarray, joggle: bool = False) -> tuple[float, float]:
    """:func:`epsilon_volume` of given wrenches (M, 6) (as :func:`friction_cone_wrenches` makes
    them): a search builds the wrenches of many candidate grasps in one call, then rates each.

    ``joggle=True`` runs qhull on joggled input first (``QJ``): about 2x faster in 6-D, with
    epsilon and volume within ~1e-8 relative of the exact hull (measured: 4.5e-9). Good for
    ranking many candidates; recompute the ones kept without it."""
    if epsilon_upper_bound(w) <= 0:
        return _NO_CLOSURE
    if w.shape[0] > 40 and origin_outside_hull(w):  # below ~40 wrenches qhull is as cheap as the LP
        return _NO_CLOSURE
    hull = _hull(w, joggle)
    if hull is None:
        return _NO_CLOSURE
    eps = float(-np.max(hull.equations[:, -1]))
    if eps < -ORIGIN_TOL:
        return _NO_CLOSURE
    return max(eps, 0.0), float(hull.volume)


def grasp_score(
    epsilon: ArrayLike, volume: ArrayLike, palm_contact: ArrayLike, n_parts: ArrayLike
) -> float | np.ndarray:
    """ObMan ranking score ``G = (3 if palm_contact else 1) sqrt(n_parts) ||[epsilon, volume]||_2``.

    As in mano_grasp's ``grasp_from_robot_state``; n_parts counts the distinct
    hand parts in contact, palm included.  The formula is applied as is: a
    non-force-closure grasp (epsilon = -1) gets a *large* norm, so drop
    epsilon < 0 grasps before ranking (mano_grasp keeps only epsilon > -1).

    Args broadcast together (scalars or arrays).  Returns a float for scalar
    inputs, else an ndarray of the broadcast shape.
    """
    eps = np.asarray(epsilon, dtype=np.float64)
    vol = np.asarray(volume, dtype=np.float64)
    parts = np.asarray(n_parts, dtype=np.float64)
    palm = np.asarray(palm_contact)
    if np.any(parts < 0) or not np.all(np.isfinite(parts)):
        raise ValueError("n_parts must be finite and >= 0")
    g = np.where(palm.astype(bool), 3.0, 1.0) * np.sqrt(parts) * np.hypot(eps, vol)
    return float(g) if g.ndim == 0 else g
