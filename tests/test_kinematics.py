"""The one forward kinematics and linear blend skinning (obman_gen.geometry.kinematics): a written-out
3-joint chain, numpy against torch, batch shapes."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from obman_gen.geometry.kinematics import forward_kinematics, linear_blend_skinning, rodrigues, to_homogeneous

# Rotations by +90 degrees, written out.
RZ90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
RX90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
CHAIN_PARENTS = [-1, 0, 1]
CHAIN_REST = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [3.0, 0.0, 0.0]])  # bones of 1 m and 2 m along +x


def _chain_local() -> np.ndarray:
    """(1,3,3,3): root +90 deg about z, joint 1 +90 deg about z, joint 2 +90 deg about x."""
    return np.stack([RZ90, RZ90, RX90])[None]


def test_chain_against_written_out_transforms():
    rot, pos = forward_kinematics(_chain_local(), CHAIN_REST, CHAIN_PARENTS)
    rz180 = np.diag([-1.0, -1.0, 1.0])
    expected_rot = np.stack([RZ90, rz180, rz180 @ RX90])
    # The root turns the first bone (1 m along x) onto +y; joint 1 then turns the second (2 m) onto -x.
    expected_pos = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-2.0, 1.0, 0.0]])
    np.testing.assert_allclose(rot[0], expected_rot, atol=1e-15)
    np.testing.assert_allclose(pos[0], expected_pos, atol=1e-15)
    # A point 0.5 m beyond joint 2 along its rest bone direction and one 0.1 m above it (+z at rest).
    p = np.array([3.5, 0.0, 0.0])
    np.testing.assert_allclose(rot[0, 2] @ (p - CHAIN_REST[2]) + pos[0, 2], [-2.5, 1.0, 0.0], atol=1e-15)
    q = np.array([3.0, 0.0, 0.1])
    # Joint 2's +90 deg about x sends +z to -y, then the chain's 180 deg about z sends -y to +y.
    np.testing.assert_allclose(rot[0, 2] @ (q - CHAIN_REST[2]) + pos[0, 2], [-2.0, 1.1, 0.0], atol=1e-15)


def test_chain_root_position_moves_everything():
    shift = np.array([[0.25, -0.5, 2.0]])
    rot, pos = forward_kinematics(_chain_local(), CHAIN_REST, CHAIN_PARENTS)
    rot2, pos2 = forward_kinematics(_chain_local(), CHAIN_REST, CHAIN_PARENTS, root_pos=CHAIN_REST[0] + shift)
    np.testing.assert_array_equal(rot2, rot)
    np.testing.assert_allclose(pos2, pos + shift[:, None], atol=1e-15)


def test_rest_pose_is_the_identity():
    local = np.broadcast_to(np.eye(3), (2, 3, 3, 3))
    rot, pos = forward_kinematics(local, CHAIN_REST, CHAIN_PARENTS)
    np.testing.assert_array_equal(rot, local)
    np.testing.assert_array_equal(pos, np.broadcast_to(CHAIN_REST, (2, 3, 3)))
    verts = np.array([[0.2, 0.1, 0.0], [1.5, -0.1, 0.3], [3.2, 0.0, 0.0]])
    w = np.array([[1.0, 0.0, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(linear_blend_skinning(verts, w, CHAIN_REST, rot, pos), np.broadcast_to(verts, (2, 3, 3)),
                               atol=1e-15)


def test_skinning_blends_the_rigid_maps():
    rot, pos = forward_kinematics(_chain_local(), CHAIN_REST, CHAIN_PARENTS)
    v = np.array([[0.5, 0.0, 0.0], [2.0, 0.0, 0.1], [3.5, 0.0, 0.0]])
    w = np.array([[1.0, 0.0, 0.0], [0.0, 0.25, 0.75], [0.0, 0.0, 1.0]])
    out = linear_blend_skinning(v, w, CHAIN_REST, rot, pos)[0]

    def rigid(j, p):
        return rot[0, j] @ (p - CHAIN_REST[j]) + pos[0, j]

    np.testing.assert_allclose(out[0], [0.0, 0.5, 0.0], atol=1e-15)  # on the first bone, turned onto +y
    np.testing.assert_allclose(out[1], 0.25 * rigid(1, v[1]) + 0.75 * rigid(2, v[1]), atol=1e-15)
    np.testing.assert_allclose(out[2], [-2.5, 1.0, 0.0], atol=1e-15)


# A branching tree (a palm with two fingers of two joints) for the random checks.
TREE_PARENTS = np.array([-1, 0, 1, 0, 3, 4])


def _random_tree(rng: np.random.Generator, batch: tuple[int, ...]):
    rest = rng.normal(scale=0.05, size=(len(TREE_PARENTS), 3))
    local = Rotation.random(int(np.prod(batch, dtype=int)) * len(TREE_PARENTS), random_state=rng).as_matrix()
    verts = rng.normal(scale=0.05, size=(40, 3))
    w = rng.random((40, len(TREE_PARENTS))) ** 3
    return rest, local.reshape(batch + (len(TREE_PARENTS), 3, 3)), verts, w / w.sum(1, keepdims=True)


def test_numpy_and_torch_agree():
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(0)
    rest, local, verts, w = _random_tree(rng, (5,))
    root = rng.normal(size=(5, 3))
    rot, pos = forward_kinematics(local, rest, TREE_PARENTS, root_pos=root)
    v = linear_blend_skinning(verts, w, rest, rot, pos)
    for dtype, tol in ((torch.float64, 1e-13), (torch.float32, 1e-5)):
        t = lambda a: torch.as_tensor(a, dtype=dtype)  # noqa: E731
        rot_t, pos_t = forward_kinematics(t(local), t(rest), [int(p) for p in TREE_PARENTS], root_pos=t(root))
        v_t = linear_blend_skinning(t(verts), t(w), t(rest), rot_t, pos_t)
        assert rot_t.dtype == pos_t.dtype == v_t.dtype == dtype
        np.testing.assert_allclose(rot_t.numpy(), rot, rtol=0, atol=tol)
        np.testing.assert_allclose(pos_t.numpy(), pos, rtol=0, atol=tol)
        np.testing.assert_allclose(v_t.numpy(), v, rtol=0, atol=tol)


def test_torch_gradients_flow():
    torch = pytest.importorskip("torch")
    rest, local, verts, w = _random_tree(np.random.default_rng(1), (2,))
    local_t = torch.tensor(local, requires_grad=True)
    rest_t = torch.tensor(rest, requires_grad=True)
    rot, pos = forward_kinematics(local_t, rest_t, TREE_PARENTS)
    linear_blend_skinning(torch.tensor(verts), torch.tensor(w), rest_t, rot, pos).sum().backward()
    assert torch.isfinite(local_t.grad).all() and local_t.grad.abs().sum() > 0
    assert torch.isfinite(rest_t.grad).all()


def test_batch_shapes():
    rng = np.random.default_rng(2)
    rest, local, verts, w = _random_tree(rng, (2, 3))
    J = len(TREE_PARENTS)
    rot, pos = forward_kinematics(local, rest, TREE_PARENTS)
    assert rot.shape == (2, 3, J, 3, 3) and pos.shape == (2, 3, J, 3)
    v = linear_blend_skinning(verts, w, rest, rot, pos)
    assert v.shape == (2, 3, len(verts), 3)
    # Each batch entry on its own, unbatched: the same numbers.
    r1, p1 = forward_kinematics(local[1, 2], rest, TREE_PARENTS)
    assert r1.shape == (J, 3, 3) and p1.shape == (J, 3)
    np.testing.assert_array_equal(r1, rot[1, 2])
    np.testing.assert_allclose(p1, pos[1, 2], rtol=0, atol=1e-15)
    np.testing.assert_allclose(linear_blend_skinning(verts, w, rest, r1, p1), v[1, 2], rtol=0, atol=1e-15)
    # Rest joints and vertices given per batch entry: the same as shared ones.
    rest_b = np.broadcast_to(rest, (2, 3, J, 3))
    verts_b = np.broadcast_to(verts, (2, 3) + verts.shape)
    rb, pb = forward_kinematics(local, rest_b, TREE_PARENTS)
    np.testing.assert_array_equal(rb, rot)
    np.testing.assert_allclose(pb, pos, rtol=0, atol=1e-15)
    np.testing.assert_allclose(linear_blend_skinning(verts_b, w, rest_b, rb, pb), v, rtol=0, atol=1e-15)
    G = to_homogeneous(rot, pos)
    assert G.shape == (2, 3, J, 4, 4)
    np.testing.assert_array_equal(G[..., 3, :], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (2, 3, J, 4)))


def test_parents_must_come_first():
    local = np.broadcast_to(np.eye(3), (1, 3, 3, 3))
    with pytest.raises(ValueError, match="parent"):
        forward_kinematics(local, CHAIN_REST, [-1, 2, 0])
    with pytest.raises(ValueError, match="parents"):
        forward_kinematics(local, CHAIN_REST, [-1, 0])


def test_rodrigues_matches_scipy_and_is_exact_at_zero():
    rv = np.random.default_rng(3).normal(size=(4, 5, 3))
    rv[0, 0] = 0.0
    R = rodrigues(rv)
    assert R.shape == (4, 5, 3, 3)
    np.testing.assert_array_equal(R[0, 0], np.eye(3))
    np.testing.assert_allclose(R, Rotation.from_rotvec(rv.reshape(-1, 3)).as_matrix().reshape(R.shape), atol=1e-14)
