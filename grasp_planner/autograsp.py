"""Auto-grasp: close every flexion DOF toward its limit until its part touches the object.

GraspIt's rule: when a link touches, the joints proximal to it (in its finger's
chain, itself included) stop, while distal joints keep closing. A move that would
push a part deeper than ``pen_tol`` into the object is undone and retried with
half the step, so parts come to rest within ``touch_tol`` of the surface.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_planner.eigengrasp import EigengraspBasis
from grasp_planner.object_field import ObjectField
from grasp_planner.rigid_hand import N_PARTS, RigidHand, local_rotations


@dataclass
class CloseParams:
    step: float = 0.06  # radians per iteration at start
    min_step: float = 0.004  # stop refining below this (~0.2 mm at a 5 cm lever)
    touch_tol: float = 0.0015  # metres: a part this close counts as touching
    pen_tol: float = 0.0005  # metres: deeper than this is interpenetration
    max_iters: int = 120


def finger_chains(hand: RigidHand) -> list[list[int]]:
    """Joint ids of each finger from proximal to distal (joint j drives part j)."""
    chains = []
    for j in range(1, N_PARTS):
        if hand.parents[j] == 0:
            chain = [j]
            while True:
                kids = [c for c in range(1, N_PARTS) if hand.parents[c] == chain[-1]]
                if not kids:
                    break
                chain.append(kids[0])
            chains.append(chain)
    return chains


def flexion_room(hand: RigidHand, finger_pose: np.ndarray) -> np.ndarray:
    """(B,15) radians each joint may still flex before its limit (posture flexion read by
    projecting its axis-angle on the flexion axis)."""
    axes = hand.model.joint_axes[1:, 0]
    current = np.einsum("bjc,jc->bj", finger_pose.reshape(-1, 15, 3), axes)
    return np.maximum(hand.model.joint_limits[1:, 0, 1] - current, 0.0)


def part_distances(hand: RigidHand, fld: ObjectField, R: np.ndarray, P: np.ndarray,
                   inside: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """(B,16) min signed distance of each part's vertices to the object, and (B,16) count of
    object points inside each part's hull (None with ``inside=False``: the hull test is most
    of the cost, and a touch test needs only the distances)."""
    v = hand.pose_vertices(R, P)
    sd = fld.signed_distance(v)
    order, starts = hand.vertices_by_part
    dmin = np.minimum.reduceat(sd[:, order], starts, axis=1)
    if not inside:
        return dmin, None
    return dmin, hand.points_inside_parts(R, P, fld.collision_points, margin=0.0005, tree=fld.collision_tree)


class _PartMeasures:
    """Each closing hand's part distances and inside counts (:func:`part_distances`) at the
    flexion each part was last measured at.

    Closing moves a few joints at a time and the wrist not at all: a part none of whose joints
    (its own and the proximal ones) moved since it was measured stands where it stood, so only
    the moved parts are measured again (the palm, about a third of the vertices, once).
    """

    def __init__(self, hand: RigidHand, fld: ObjectField, rotvec: np.ndarray, trans: np.ndarray, pose: np.ndarray):
        self.hand, self.fld, self.rotvec, self.trans, self.pose = hand, fld, rotvec, trans, pose
        B = len(rotvec)
        self.flex = np.zeros((B, N_PARTS, 15))  # flexion at each part's last measure
        self.measured = np.zeros((B, N_PARTS), bool)
        self.counted = np.zeros((B, N_PARTS), bool)  # inside count measured at that flexion too
        self.d = np.zeros((B, N_PARTS))
        self.inside = np.zeros((B, N_PARTS), np.int64)
        # deps[j, c]: part j moves with DOF column c (joint c + 1 on the path from j to the wrist).
        self.deps = np.zeros((N_PARTS, 15), bool)
        for j in range(1, N_PARTS):
            k = j
            while k != 0:
                self.deps[j, k - 1] = True
                k = hand.parents[k]
        order, starts = hand.vertices_by_part
        self.order, self.starts = order, starts
        self.sizes = np.diff(np.append(starts, len(order)))

    def __call__(self, f: np.ndarray, rows: np.ndarray, inside: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """(b,16) distances and (b,16) inside counts (None without ``inside``) of hands ``rows``
        at flexion ``f`` (b,15), as :func:`part_distances` gives them."""
        hand = self.hand
        moved = ((f[:, None, :] != self.flex[rows]) & self.deps).any(axis=2) | ~self.measured[rows]
        if inside:
            moved |= ~self.counted[rows]
        rb = np.flatnonzero(moved.any(axis=1))
        if len(rb):
            hands = rows[rb]
            R, P = hand.forward_kinematics(self.rotvec[hands], self.trans[hands],
                                           local_rotations(hand.model, self.pose[hands], f[rb]))
            bi, ji = np.nonzero(moved[rb])  # (hand in rb, part) pairs to measure
            n = self.sizes[ji]
            seg = np.repeat(np.arange(len(ji)), n)
            first = np.concatenate([[0], np.cumsum(n)[:-1]])
            vid = self.order[self.starts[ji][seg] + np.arange(len(seg)) - first[seg]]
            b, j = bi[seg], ji[seg]
            v = np.einsum("nij,nj->ni", R[b, j], hand.rest_verts[vid] - hand.rest_joints[j]) + P[b, j]
            at = (hands[bi], ji)
            self.d[at] = np.minimum.reduceat(self.fld.signed_distance(v), first)
            self.flex[at], self.measured[at] = f[rb][bi], True
            if inside:
                counts = hand.points_inside_parts(R, P, self.fld.collision_points, margin=0.0005,
                                                  parts=np.unique(ji), tree=self.fld.collision_tree)
                self.inside[at] = counts[bi, ji]
            self.counted[at] = inside
        return self.d[rows], (self.inside[rows] if inside else None)


def close_fingers(hand: RigidHand, fld: ObjectField, basis: EigengraspBasis, rotvec: np.ndarray, trans: np.ndarray,
                  amp: np.ndarray, params: CloseParams | None = None,
                  finger_pose: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Close a batch of hands.

    Args:
        rotvec, trans: (B,3) wrist pose (fixed while closing). amp: (B,k) eigengrasp amplitudes,
            or ``finger_pose`` (B,45) to start from directly.

    Returns:
        finger_pose (B,45) of the start posture, flex (B,15) closing angles added about each
        joint's flexion axis, and part distances (B,16) at the end (metres, signed).
    """
    params = params or CloseParams()
    pose = basis.posture(amp) if finger_pose is None else finger_pose
    B = len(rotvec)
    room = flexion_room(hand, pose)
    flex = np.zeros((B, 15))
    step = np.full((B, 15), params.step)
    active = room > 1e-6
    chains = finger_chains(hand)

    evaluate = _PartMeasures(hand, fld, rotvec, trans, pose)

    for _ in range(params.max_iters):
        # Only hands with a joint still closing are posed: late iterations move a few stragglers.
        rows = np.flatnonzero(active.any(axis=1))
        if len(rows) == 0:
            break
        fl, st_all, ac_all = flex[rows], step[rows], active[rows]
        trial = np.where(ac_all, np.minimum(fl + st_all, room[rows]), fl)
        td, tin = evaluate(trial, rows)
        bad = (td < -params.pen_tol) | (tin > 0)  # (b,16) part would interpenetrate
        for chain in chains:
            jc = np.asarray(chain) - 1  # DOF columns
            # A bad part blames the moving joints at or proximal to it in this finger.
            bad_c = bad[:, chain]
            blame = np.cumsum(bad_c[:, ::-1], axis=1)[:, ::-1] > 0  # joint i blamed if any part >= i is bad
            moved = trial[:, jc] > fl[:, jc]
            undo = blame & moved
            keep = moved & ~undo
            # Apply non-blamed moves; halve the step of blamed joints (or stop them).
            cols = fl[:, jc]
            cols[keep] = trial[:, jc][keep]
            fl[:, jc] = cols
            st = st_all[:, jc]
            st[undo] *= 0.5
            st_all[:, jc] = st
            act = ac_all[:, jc]
            act[undo & (st < params.min_step)] = False
            act[fl[:, jc] >= room[rows][:, jc] - 1e-9] = False
            ac_all[:, jc] = act
        # A hand whose every move was kept stands where it was just evaluated: re-pose only the others.
        dm = td
        redo = np.flatnonzero(np.any(fl != trial, axis=1))
        if len(redo):
            dm[redo], _ = evaluate(fl[redo], rows[redo], inside=False)
        touching = dm < params.touch_tol
        for chain in chains:
            jc = np.asarray(chain) - 1
            # A touching part stops its own joint and every joint proximal to it.
            t = touching[:, chain]
            stop = np.cumsum(t[:, ::-1], axis=1)[:, ::-1] > 0
            act = ac_all[:, jc]
            act[stop] = False
            ac_all[:, jc] = act
        flex[rows], step[rows], active[rows] = fl, st_all, ac_all
    dmin, _ = evaluate(flex, np.arange(B), inside=False)
    return pose, flex, dmin
