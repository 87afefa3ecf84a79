"""Tests for grasp_planner.quality (GWS, epsilon / volume, ObMan score)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog, minimize
from scipy.spatial import Delaunay, QhullError

from grasp_planner import quality
from grasp_planner.quality import epsilon_volume, friction_cone_wrenches, grasp_score

AXES6 = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)


def ellipsoid_grasp(n: int, seed: int, axes=(0.05, 0.03, 0.02)):
    """n contacts on an ellipsoid (metres) with outward normals, centre, max radius."""
    rng = np.random.default_rng(seed)
    a = np.asarray(axes)
    d = rng.normal(size=(n, 3))
    p = d / np.linalg.norm(d, axis=1, keepdims=True) * a
    normals = p / a**2  # gradient of sum (x/a)^2: outward, not unit (normalised by the code)
    return p, normals, np.zeros(3), float(a.max())


def random_rotation(seed: int) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def brute_force_epsilon(w: np.ndarray) -> float:
    """Inscribed-ball radius by enumerating all 6-subsets (no qhull).

    Assumes the origin is strictly inside: every facet plane is then a.w = 1
    with distance 1/|a|; a 6-subset spans a facet plane iff all wrenches lie on
    the origin's side of its plane.
    """
    w = np.unique(np.round(w, 12), axis=0)
    subsets = np.array(list(itertools.combinations(range(len(w)), 6)))
    a_mat = w[subsets]  # (S, 6, 6)
    ok = np.abs(np.linalg.det(a_mat)) > 1e-10
    a = np.linalg.solve(a_mat[ok], np.ones((ok.sum(), 6)))
    supporting = np.all(w @ a.T <= 1 + 1e-9, axis=0)
    assert supporting.any()
    return float(np.min(1.0 / np.linalg.norm(a[supporting], axis=1)))


def min_support(w: np.ndarray, seed: int = 0, n_dirs: int = 50_000) -> float:
    """min over unit u of max_w u.w (= epsilon when the origin is inside):
    random directions, then Nelder-Mead from the 10 best.  An upper bound."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n_dirs, 6))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    h = (u @ w.T).max(axis=1)

    def f(x):
        return (w @ x).max() / np.linalg.norm(x)

    opts = dict(xatol=1e-10, fatol=1e-12, maxiter=20_000)
    return min(minimize(f, x0, method="Nelder-Mead", options=opts).fun for x0 in u[np.argsort(h)[:10]])


# ----------------------------------------------------------------------------- wrenches


def test_wrench_layout_and_components():
    p, n, c, r = ellipsoid_grasp(5, seed=1)
    mu, k = 0.35, 8
    w = friction_cone_wrenches(p, n, c, r, mu, n_edges=k)
    assert w.shape == (5 * k, 6)
    f, tau = w[:, :3].reshape(5, k, 3), w[:, 3:].reshape(5, k, 3)
    n_hat = n / np.linalg.norm(n, axis=1, keepdims=True)
    # Force pushes into the object with unit normal component, friction mu.
    normal_part = np.einsum("ikj,ij->ik", f, -n_hat)
    np.testing.assert_allclose(normal_part, 1.0, atol=1e-12)
    tangential = f + n_hat[:, None, :]
    np.testing.assert_allclose(np.linalg.norm(tangential, axis=2), mu, atol=1e-12)
    np.testing.assert_allclose(tau, np.cross((p - c)[:, None, :], f) / r, atol=1e-12)
    # Edges equally spaced: consecutive tangential parts at 2 pi / k.
    cosang = np.einsum("ikj,ikj->ik", tangential, np.roll(tangential, -1, axis=1)) / mu**2
    np.testing.assert_allclose(cosang, np.cos(2 * np.pi / k), atol=1e-12)


def test_default_tangent_basis_is_documented_choice():
    # n = +x: least aligned axis is y (tie with z -> lowest index): t1 = x X y = z, t2 = x X z = -y.
    w = friction_cone_wrenches([[1.0, 0, 0]], [[1.0, 0, 0]], np.zeros(3), 1.0, 0.5, n_edges=4)
    np.testing.assert_allclose(w[:, :3], [[-1, 0, 0.5], [-1, -0.5, 0], [-1, 0, -0.5], [-1, 0.5, 0]], atol=1e-15)
    # n = (0.1, 0.9, 0.2) normalised: least aligned axis x.
    n = np.array([0.1, 0.9, 0.2]) / np.linalg.norm([0.1, 0.9, 0.2])
    w = friction_cone_wrenches([[0, 0, 0.0]], [n], np.zeros(3), 1.0, 1.0, n_edges=4)
    t1 = np.cross(n, [1, 0, 0])
    np.testing.assert_allclose(w[0, :3] + n, t1 / np.linalg.norm(t1), atol=1e-12)


def test_explicit_tangents_are_projected():
    n = np.array([[0.0, 0.0, 2.0]])
    t = np.array([[1.0, 1.0, 5.0]])  # has a normal component, must be projected away
    w = friction_cone_wrenches([[0, 0, 1.0]], n, np.zeros(3), 1.0, 0.5, n_edges=4, tangents=t)
    np.testing.assert_allclose(w[0, :3], [0.5 / np.sqrt(2), 0.5 / np.sqrt(2), -1.0], atol=1e-12)
    with pytest.raises(ValueError, match="tangents"):
        friction_cone_wrenches([[0, 0, 1.0]], n, np.zeros(3), 1.0, 0.5, tangents=[[0, 0, 3.0]])


# ----------------------------------------------------------------------------- epsilon / volume


def test_sphere_six_contacts_matches_brute_force():
    mu, k = 0.5, 4  # 24 wrenches: all 6-subsets can be enumerated
    eps, vol = epsilon_volume(AXES6, AXES6, np.zeros(3), 1.0, mu, n_edges=k)
    assert eps > 0.05
    w = friction_cone_wrenches(AXES6, AXES6, np.zeros(3), 1.0, mu, n_edges=k)
    assert eps == pytest.approx(brute_force_epsilon(w), abs=1e-9)
    # Volume: sum of a Delaunay triangulation's simplices (different qhull path).
    tri = Delaunay(w)
    simplex_vol = np.abs(np.linalg.det(w[tri.simplices[:, 1:]] - w[tri.simplices[:, :1]])) / 720.0
    assert vol == pytest.approx(simplex_vol.sum(), rel=1e-9)


def test_sphere_default_edges_support_function():
    eps, _ = epsilon_volume(AXES6, AXES6, np.zeros(3), 1.0, 0.4)
    w = friction_cone_wrenches(AXES6, AXES6, np.zeros(3), 1.0, 0.4)
    assert eps > 0
    assert eps - 1e-9 <= min_support(w) <= eps * 1.02


def test_random_grasp_epsilon_is_inscribed_radius():
    p, n, c, r = ellipsoid_grasp(12, seed=0)
    eps, vol = epsilon_volume(p, n, c, r, 0.4)
    assert eps > 0 and vol > 0
    w = friction_cone_wrenches(p, n, c, r, 0.4)
    # No direction has support below eps, and (refined) some come within 2%.
    assert eps - 1e-9 <= min_support(w, seed=3) <= eps * 1.02
    # Ball points at 0.999 eps are convex combinations of the wrenches (LP, no qhull).
    rng = np.random.default_rng(5)
    for u in rng.normal(size=(10, 6)):
        x = 0.999 * eps * u / np.linalg.norm(u)
        a_eq = np.vstack([w.T, np.ones(len(w))])
        res = linprog(np.zeros(len(w)), A_eq=a_eq, b_eq=np.append(x, 1.0), bounds=(0, None), method="highs")
        assert res.status == 0


def test_box_frictionless_force_closure():
    # 12 frictionless contacts on a cube, offset so normals make torques: closure
    # needs >= 7 frictionless contacts in 6-D.
    q = 0.5
    p = np.array(
        [[1, q, 0], [1, -q, 0], [-1, 0, q], [-1, 0, -q],
         [0, 1, q], [0, 1, -q], [q, -1, 0], [-q, -1, 0],
         [q, 0, 1], [-q, 0, 1], [0, q, -1], [0, -q, -1]], float)  # fmt: skip
    n = np.where(np.abs(p) == 1, p, 0.0)
    eps, vol = epsilon_volume(p, n, np.zeros(3), np.sqrt(3), 0.0, n_edges=3)
    assert eps > 0 and vol > 0
    w = friction_cone_wrenches(p, n, np.zeros(3), np.sqrt(3), 0.0, n_edges=3)
    assert eps == pytest.approx(brute_force_epsilon(w), abs=1e-9)


def test_sphere_without_friction_is_degenerate():
    # Every normal passes through the centre: no torque at all, rank 3.
    assert epsilon_volume(AXES6, AXES6, np.zeros(3), 1.0, 0.0) == (-1.0, 0.0)
    assert epsilon_volume(AXES6, AXES6, np.zeros(3), 1.0, 0.3)[0] > 0


@pytest.mark.parametrize("mu", [0.0, 0.5, 2.0])
def test_antipodal_pair_never_closure(mu):
    # Point contacts cannot resist torque about the line joining them (no
    # torsional friction): wrench rank <= 5 with or without friction.
    p = np.array([[0.03, 0.0, 0.0], [-0.03, 0.0, 0.0]])
    w = friction_cone_wrenches(p, p, np.zeros(3), 0.03, mu)
    assert np.linalg.matrix_rank(w - w.mean(0)) <= 5
    assert epsilon_volume(p, p, np.zeros(3), 0.03, mu) == (-1.0, 0.0)


def test_single_and_no_contact():
    assert epsilon_volume([[0, 0, 1.0]], [[0, 0, 1.0]], np.zeros(3), 1.0, 1.0) == (-1.0, 0.0)
    assert epsilon_volume(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(3), 1.0, 0.5) == (-1.0, 0.0)


def test_one_sided_contacts_origin_outside():
    # All contacts on the upper cap: every force has fz < 0, nothing pushes up.
    rng = np.random.default_rng(2)
    d = rng.normal(size=(10, 3))
    d[:, 2] = np.abs(d[:, 2]) + 1.0
    p = d / np.linalg.norm(d, axis=1, keepdims=True)
    w = friction_cone_wrenches(p, p, np.zeros(3), 1.0, 0.3)
    assert np.linalg.matrix_rank(w - w.mean(0)) == 6  # full rank: the hull path decides
    assert epsilon_volume(p, p, np.zeros(3), 1.0, 0.3) == (-1.0, 0.0)


def test_scale_and_translation_invariance():
    p, n, c, r = ellipsoid_grasp(10, seed=4)
    ref = epsilon_volume(p, n, c, r, 0.4)
    assert ref[0] > 0
    s = 7.3
    np.testing.assert_allclose(epsilon_volume(p * s, n, c * s, r * s, 0.4), ref, rtol=1e-9)
    t = np.array([0.4, -1.2, 3.0])
    np.testing.assert_allclose(epsilon_volume(p + t, n, c + t, r, 0.4), ref, rtol=1e-9)
    # Centre matters: the same contacts about an off-centre point differ.
    assert abs(epsilon_volume(p, n, c + [0.02, 0, 0], r, 0.4)[0] - ref[0]) > 1e-3


def test_rotation_invariance_with_rotated_tangents():
    p, n, c, r = ellipsoid_grasp(10, seed=4)
    t = np.cross(n, [0.3, 0.5, 0.8])
    ref = epsilon_volume(p, n, c, r, 0.4, tangents=t)
    rot = random_rotation(9)
    got = epsilon_volume(p @ rot.T, n @ rot.T, c @ rot.T, r, 0.4, tangents=t @ rot.T)
    np.testing.assert_allclose(got, ref, rtol=1e-9)


def test_more_friction_never_hurts():
    # w(mu) = (1 - mu/mu') w(0) + (mu/mu') w(mu') and w(0) is the mean of the
    # mu' edges, so the hulls are nested: epsilon and volume non-decreasing.
    p, n, c, r = ellipsoid_grasp(10, seed=6)
    res = np.array([epsilon_volume(p, n, c, r, mu) for mu in (0.1, 0.2, 0.4, 0.8, 1.5)])
    assert np.all(np.diff(res[:, 0]) >= -1e-12)
    assert np.all(np.diff(res[:, 1]) > 0)
    assert res[-1, 0] > res[0, 0]


def test_n_edges_nested_and_converging():
    # Edges of n_edges=k are a subset of those of 2k (same t1, angles 2 pi j / k),
    # so the hulls are nested: epsilon and volume non-decreasing along
    # 4 -> 8 -> 16 -> 32, with shrinking increments (the inscribed polygonal cone
    # converges to the circular one).  Non-nested counts (e.g. 24 vs 32) need
    # not be ordered, so they are not tested.
    p, n, c, r = ellipsoid_grasp(8, seed=7)
    res = np.array([epsilon_volume(p, n, c, r, 0.5, n_edges=k) for k in (4, 8, 16, 32)])
    assert res[0, 0] > 0
    steps = np.diff(res, axis=0)
    assert np.all(steps >= -1e-12)
    assert np.all(steps[-1] < steps[-2])
    np.testing.assert_allclose(res[-1], res[-2], rtol=3e-2)


def test_invariant_to_contact_order_and_normal_scale():
    p, n, c, r = ellipsoid_grasp(10, seed=8)
    ref = epsilon_volume(p, n, c, r, 0.4)
    perm = np.random.default_rng(0).permutation(10)
    np.testing.assert_allclose(epsilon_volume(p[perm], n[perm], c, r, 0.4), ref, rtol=1e-9)
    scaled = n * np.linspace(0.1, 10, 10)[:, None]
    np.testing.assert_allclose(epsilon_volume(p, scaled, c, r, 0.4), ref, rtol=1e-9)


def test_normal_sign_does_not_change_measures_for_even_edges():
    # Flipping n negates the whole (symmetric) edge set: hull point-reflected.
    p, n, c, r = ellipsoid_grasp(10, seed=8)
    w_in = friction_cone_wrenches(p, n, c, r, 0.4)
    w_out = friction_cone_wrenches(p, -n, c, r, 0.4)
    assert not np.allclose(w_in, w_out)
    np.testing.assert_allclose(epsilon_volume(p, -n, c, r, 0.4), epsilon_volume(p, n, c, r, 0.4), rtol=1e-9)


def test_deterministic_and_input_untouched():
    p, n, c, r = ellipsoid_grasp(10, seed=10)
    p0, n0 = p.copy(), n.copy()
    a = epsilon_volume(p, n, c, r, 0.4)
    assert epsilon_volume(p, n, c, r, 0.4) == a
    np.testing.assert_array_equal(p, p0)
    np.testing.assert_array_equal(n, n0)


def test_joggle_fallback(monkeypatch):
    p, n, c, r = ellipsoid_grasp(10, seed=11)
    ref = epsilon_volume(p, n, c, r, 0.4)
    real = quality.ConvexHull
    calls = []

    def plain_fails(points, qhull_options=None):
        calls.append(qhull_options)
        if qhull_options == quality.QHULL_OPTIONS:
            raise QhullError("forced")
        return real(points, qhull_options=qhull_options)

    monkeypatch.setattr(quality, "ConvexHull", plain_fails)
    got = epsilon_volume(p, n, c, r, 0.4)
    assert calls == ["Qx", "QJ"]
    np.testing.assert_allclose(got, ref, rtol=1e-7)
    assert epsilon_volume(p, n, c, r, 0.4) == got  # joggle is seeded: repeatable

    def always_fails(points, qhull_options=None):
        raise QhullError("forced")

    monkeypatch.setattr(quality, "ConvexHull", always_fails)
    assert epsilon_volume(p, n, c, r, 0.4) == (-1.0, 0.0)


def test_near_degenerate_full_rank_input_is_handled():
    # Contacts almost on a line: rank 6 only through ~1e-7 offsets.
    x = np.linspace(-1, 1, 8)
    rng = np.random.default_rng(12)
    p = np.stack([x, 1e-7 * rng.normal(size=8), 1e-7 * rng.normal(size=8)], axis=1)
    n = rng.normal(size=(8, 3))
    eps, vol = epsilon_volume(p, n, np.zeros(3), 1.0, 0.5)
    assert np.isfinite(eps) and np.isfinite(vol) and vol >= 0
    assert eps == -1.0 or eps < 1e-5


# ----------------------------------------------------------------------------- validation


GOOD = dict(points=np.eye(3), normals=np.eye(3), center=np.zeros(3), max_radius=1.0, mu=0.5)


@pytest.mark.parametrize(
    "bad",
    [
        dict(points=np.ones((3, 2))),
        dict(points=np.ones(3)),
        dict(normals=np.eye(3)[:2]),
        dict(normals=np.ones((3, 4))),
        dict(normals=np.array([[1.0, 0, 0], [0, 0, 0], [0, 0, 1]])),
        dict(points=np.array([[np.nan, 0, 0], [0, 1, 0], [0, 0, 1]])),
        dict(center=np.zeros(2)),
        dict(max_radius=0.0),
        dict(max_radius=-1.0),
        dict(max_radius=np.inf),
        dict(mu=-0.1),
        dict(mu=np.nan),
        dict(n_edges=2),
        dict(n_edges=8.0),
        dict(tangents=np.ones((2, 3))),
    ],
)
def test_bad_inputs_raise(bad):
    kwargs = {**GOOD, **bad}
    with pytest.raises(ValueError):
        epsilon_volume(**kwargs)
    with pytest.raises(ValueError):
        friction_cone_wrenches(**kwargs)


# ----------------------------------------------------------------------------- score


def test_grasp_score_formula():
    assert grasp_score(0.3, 0.4, False, 1) == pytest.approx(0.5)
    assert grasp_score(0.3, 0.4, True, 1) == pytest.approx(1.5)
    assert grasp_score(0.3, 0.4, True, 4) == pytest.approx(3.0)
    assert grasp_score(0.3, 0.4, False, 9) == pytest.approx(1.5)
    assert grasp_score(0.0, 0.0, True, 5) == 0.0
    assert isinstance(grasp_score(0.1, 0.2, True, 3), float)


def test_grasp_score_vectorised_and_validated():
    eps = np.array([0.3, 0.1, 0.0])
    vol = np.array([0.4, 0.0, 0.2])
    palm = np.array([True, False, True])
    parts = np.array([4, 2, 1])
    got = grasp_score(eps, vol, palm, parts)
    np.testing.assert_allclose(got, [3.0, 0.1 * np.sqrt(2), 0.6])
    with pytest.raises(ValueError):
        grasp_score(0.1, 0.1, True, -1)


def test_lp_outside_test_agrees_with_qhull() -> None:
    """The LP shortcut only ever says "outside" where qhull's epsilon is negative, and says it
    for contacts that cannot close (normals all in one half-space), so skipping qhull there
    changes no result."""
    from grasp_planner.quality import _hull, origin_outside_hull

    rng = np.random.default_rng(7)
    outside_seen = inside_seen = 0
    for trial in range(40):
        n_c = int(rng.integers(6, 17))
        normals = rng.normal(size=(n_c, 3))
        if trial % 2:  # one-sided: every outward normal has a positive z, no closure possible
            normals[:, 2] = np.abs(normals[:, 2]) + 0.5
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        points = 0.05 * normals
        w = friction_cone_wrenches(points, normals, np.zeros(3), 0.05, 0.3, 8)
        hull = _hull(w)
        eps = -np.max(hull.equations[:, -1]) if hull is not None else -1.0
        if origin_outside_hull(w):
            outside_seen += 1
            assert eps < 0, (trial, eps)
        elif eps > 1e-6:
            inside_seen += 1
    assert outside_seen >= 15 and inside_seen >= 10, (outside_seen, inside_seen)


def test_projection_test_never_rejects_a_force_closure_grasp() -> None:
    """The 3-D projection shortcut is a necessary condition: wherever qhull's 6-D epsilon is
    positive the projections enclose the origin, and it rejects most one-sided contact sets."""
    from grasp_planner.quality import _hull, projections_enclose_origin

    rng = np.random.default_rng(11)
    rejected = closure = 0
    for trial in range(60):
        n_c = int(rng.integers(3, 7))
        normals = rng.normal(size=(n_c, 3))
        if trial % 3 == 0:
            normals[:, 1] = np.abs(normals[:, 1]) + 0.3  # one-sided
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        points = 0.04 * normals + rng.normal(scale=0.005, size=(n_c, 3))
        w = friction_cone_wrenches(points, normals, np.zeros(3), 0.05, 0.5, 4)
        hull = _hull(w)
        eps = -np.max(hull.equations[:, -1]) if hull is not None else -1.0
        if eps > 1e-9:
            closure += 1
            assert projections_enclose_origin(w), trial
        if not projections_enclose_origin(w):
            rejected += 1
            assert eps <= 1e-9
    assert closure >= 5 and rejected >= 10, (closure, rejected)


def test_batched_cheap_tests_agree_with_one_set_at_a_time_and_never_reject_closure() -> None:
    """certainly_open over a batch gives each set's own answer, marks every set whose exact
    epsilon is positive as open, and ends the flat and one-sided sets (as the search needs)."""
    from grasp_planner.quality import certainly_open

    rng = np.random.default_rng(5)
    sets, eps = [], []
    for trial in range(80):
        normals = rng.normal(size=(4, 3))
        if trial % 4 == 0:
            normals[:, 2] = np.abs(normals[:, 2]) + 4.0  # all pushing one way
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        points = 0.04 * normals + rng.normal(scale=0.006, size=(4, 3))
        if trial % 4 == 1:  # contacts on one line through the centre: no torque about it (rank 5)
            normals = normals[0] * np.array([1.0, -1.0, 1.0, -1.0])[:, None]
            points = 0.04 * normals * np.array([1.0, 1.0, 0.5, 0.5])[:, None]
        w = friction_cone_wrenches(points, normals, np.zeros(3), 0.05, 0.5, 4)
        sets.append(w)
        eps.append(quality.wrench_space_quality(w)[0])
    batch = certainly_open(np.stack(sets))
    assert batch.tolist() == [bool(certainly_open(w[None])[0]) for w in sets]
    eps = np.asarray(eps)
    assert not batch[eps > 0].any()
    assert (eps > 0).sum() >= 5 and batch.sum() >= 30, ((eps > 0).sum(), batch.sum())
    assert batch[0::4].all() and batch[1::4].all()  # one-sided, and flat
    assert certainly_open(np.zeros((3, 6, 6))).all()  # fewer than 7 wrenches
