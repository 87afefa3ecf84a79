"""Mounting the MANO-style right hand on the body's right wrist, and fitting the body to a hand.

The hand's own frame (embedded hand: wrist joint at the origin, fingers -x, palm -y,
thumb +z) is, at rest, the body frame translated to the right wrist joint
(``BodyModel.hand_mount`` = identity). For a posed body:

    R_w, t_w = right_wrist_frame(transforms)                  # body -> world at the wrist
    hand world verts = R_w @ (hand_local - J0) + t_w

where ``hand_local`` are the vertices of ``HandModel.forward`` with the grasp's finger pose
and a zero global rotation, and ``J0`` is the hand's wrist joint (the origin for the
embedded hand). Equivalently, pose the hand with global rotation ``rotvec(R_w)`` and
translation ``t_w - J0`` (:func:`hand_placement`, :func:`attach_hand`): MANO rotates
about the wrist joint, so the two agree exactly. The body's forearm end is skinned
rigidly to ``right_wrist``, so it meets the hand's stump the same way in every pose.

The inverse, :func:`fit_body_to_wrist`: given the hand's world wrist frame (from the
grasp: ``R_w = R(global_rot)``, ``t_w = J0 + trans``, or :func:`hand_wrist_frame` of a
forward pass), draw an anatomically valid body pose (arm angles within
:data:`.poses.RANGES`, so the forearm leaves the hand along the hand frame's +x within
the wrist's flexion/deviation limits) and solve the root transform in closed form so
the body's right wrist frame equals the requested one exactly.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from .camera import covers_camera
from .poses import sample_body_pose
from .skeleton import J

RIGHT_WRIST = J["right_wrist"]


def right_wrist_frame(transforms: np.ndarray, hand_mount: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """World frame (R (3,3), t (3,)) at the right wrist for joint transforms (J,4,4) or (B,J,4,4)
    (batched input gives (B,3,3), (B,3)). The hand's local (wrist-relative) coordinates map to
    world as R @ x + t. ``hand_mount``: the body's (4,4) hand mount (identity if None)."""
    G = np.asarray(transforms, dtype=np.float64)[..., RIGHT_WRIST, :, :]
    if hand_mount is not None:
        G = G @ np.asarray(hand_mount, dtype=np.float64)
    return G[..., :3, :3].copy(), G[..., :3, 3].copy()


def hand_wrist_frame(hand_output, b: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """World wrist frame (R, t) of a posed hand (``HandModel.forward`` output, batch item b)."""
    return hand_output.transforms[b, 0, :3, :3].copy(), hand_output.joints[b, 0].copy()


def hand_wrist_joint(hand_model, betas: np.ndarray | None = None) -> np.ndarray:
    """(3,) the hand's rest wrist joint J0 (for shape ``betas``)."""
    if betas is None:
        return hand_model.rest_joints[0].copy()
    v = hand_model.v_template + np.einsum("vcs,s->vc", hand_model.shapedirs, np.asarray(betas, float).ravel())
    return hand_model.J_regressor[0] @ v


def hand_placement(hand_model, wrist_R: np.ndarray, wrist_t: np.ndarray,
                   betas: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(global_rot (3,), trans (3,)) that put the hand's wrist frame at (wrist_R, wrist_t)."""
    return Rotation.from_matrix(wrist_R).as_rotvec(), np.asarray(wrist_t, float) - hand_wrist_joint(hand_model, betas)


def attach_hand(hand_model, hand_pose: np.ndarray, wrist_R: np.ndarray, wrist_t: np.ndarray,
                betas: np.ndarray | None = None):
    """``HandOutput`` of the hand with finger pose ``hand_pose`` (48,) (its global rotation is
    replaced) mounted at the world wrist frame (wrist_R, wrist_t)."""
    rot, trans = hand_placement(hand_model, wrist_R, wrist_t, betas)
    pose = np.asarray(hand_pose, dtype=np.float64).reshape(-1).copy()
    pose[:3] = rot
    return hand_model.forward(pose=pose[None], betas=None if betas is None else np.atleast_2d(betas),
                              trans=trans[None])


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _limb_points(body, G: np.ndarray, side: str) -> np.ndarray:
    """Sample points on one forearm and hand (world) for the collision test."""
    s = body.scale
    P = G[:, :3, 3]
    sx = -1.0 if side == "right" else 1.0  # fingers point along -x (right) / +x (left) at rest
    R, t = G[J[f"{side}_wrist"], :3, :3], P[J[f"{side}_wrist"]]
    hand = np.array([[0.02, 0, 0], [0.06, 0, 0], [0.11, 0, 0], [0.16, 0, 0], [0.07, 0, 0.04], [0.07, 0, -0.03]])
    hand = t + (s * hand * [sx, 1.0, 1.0]) @ R.T
    elbow = P[J[f"{side}_elbow"]]
    return np.concatenate([hand, elbow + np.linspace(0.3, 1.0, 4)[:, None] * (t - elbow)])


def arm_clear(body, transforms: np.ndarray) -> bool:
    """Coarse self-collision test: neither forearm+hand passes through the trunk, the head,
    the thighs or the other upper arm. ``transforms``: (J,4,4) of one pose (any root)."""
    s = body.scale
    G = np.asarray(transforms)
    P = G[:, :3, 3]
    up = G[J["spine3"], :3, :3] @ np.array([0.0, 1.0, 0.0])
    head_c = P[J["head"]] + G[J["head"], :3, :3] @ (s * np.array([0.0, 0.07, 0.02]))
    for side, other in (("right", "left"), ("left", "right")):
        pts = _limb_points(body, G, side)
        if np.any(_segment_distance(pts, P[J["pelvis"]] - 0.05 * s * up, P[J["neck"]]) < 0.17 * s):
            return False
        if np.any(np.linalg.norm(pts - head_c, axis=1) < 0.13 * s):
            return False
        for leg in ("left", "right"):
            if np.any(_segment_distance(pts, P[J[f"{leg}_hip"]], P[J[f"{leg}_knee"]]) < 0.10 * s):
                return False
        if np.any(_segment_distance(pts, P[J[f"{other}_shoulder"]], P[J[f"{other}_elbow"]]) < 0.06 * s):
            return False
    return True


def fit_body_to_wrist(body, wrist_R: np.ndarray, wrist_t: np.ndarray, rng: np.random.Generator,
                      base_pose: np.ndarray | None = None, up_hint: np.ndarray | None = None,
                      n_candidates: int = 8, avoid_camera: bool = False, near: float = 0.1,
                      accept: Callable[[np.ndarray, np.ndarray, np.ndarray], bool] | None = None,
                      max_draws: int = 200) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A body pose whose right wrist frame is exactly (wrist_R, wrist_t).

    Args:
        wrist_R, wrist_t: the hand's world wrist frame (see the module doc).
        rng: draws the body poses (:func:`.poses.sample_body_pose`).
        base_pose: (J,3) use this pose (e.g. from MoCap) instead of drawing one; only the root
            is solved.
        up_hint: (3,) world direction the torso should point up along if possible: among
            ``n_candidates`` valid draws the one whose pelvis up axis is closest to it wins
            (None: the first valid draw).
        avoid_camera: reject draws whose posed body :func:`covers_camera` (world = camera frame,
            looking down -z) with ``near``.
        accept: optional extra test ``accept(body_pose, root_rot, root_trans) -> bool``.
        max_draws: give up drawing after this many; the best invalid draw is returned then
            (callers re-check, e.g. with :func:`covers_camera`).

    Returns:
        body_pose (J,3) (pelvis entry zero unless ``base_pose`` had one), root_rot (3,),
        root_trans (3,) for :meth:`BodyModel.pose`.
    """
    wrist_R = np.asarray(wrist_R, dtype=np.float64)
    wrist_t = np.asarray(wrist_t, dtype=np.float64)
    up = None if up_hint is None else np.asarray(up_hint, float) / np.linalg.norm(up_hint)
    best, best_score, fallback = None, -np.inf, None
    n_valid = 0
    for draw in range(max_draws):
        pose = np.array(base_pose, dtype=np.float64) if base_pose is not None else sample_body_pose(rng)
        G0 = body.joint_transforms(pose)[0]
        R0, t0 = right_wrist_frame(G0, body.hand_mount)
        R_root = wrist_R @ R0.T
        t_root = wrist_t - R_root @ t0
        cand = (pose, Rotation.from_matrix(R_root).as_rotvec(), t_root)
        score = 0.0 if up is None else float(up @ (R_root @ G0[0, :3, :3] @ np.array([0.0, 1.0, 0.0])))
        if fallback is None or score > fallback[0]:
            fallback = (score, cand)
        valid = base_pose is not None or arm_clear(body, G0)
        if valid and avoid_camera:
            verts = body.pose(pose, cand[1], cand[2])[0][0]
            valid = not covers_camera(verts, near)
        if valid and accept is not None:
            valid = bool(accept(*cand))
        if valid:
            n_valid += 1
            if score > best_score:
                best, best_score = cand, score
            if up is None or n_valid >= n_candidates:
                break
        if base_pose is not None:
            break
    return best if best is not None else fallback[1]
