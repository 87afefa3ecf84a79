"""GraspIt-style search energy: virtual contacts attracted to the object, switching to
potential-quality epsilon once enough of them are close.

Virtual contacts are vertices on the palmar pads of the hand parts (see
:mod:`rigid_hand`). Contact energy per contact = distance to the surface / d0 +
alignment (1 + pad·n: 0 when the pad faces the surface, 2 when it faces away),
as GraspIt's ``CONTACT_ENERGY``. When at least ``min_close`` contacts are within
``close_dist`` and facing the surface, the energy subtracts ``w_quality``·epsilon of
those contacts (GraspIt's guided potential-quality energy).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_planner.object_field import ObjectField
from grasp_planner.quality import certainly_open, friction_cone_wrenches, wrench_space_quality
from grasp_planner.rigid_hand import RigidHand


#: metres a hand vertex may be inside the object (or an object point inside a part) before a pose collides
COLLISION_TOL = 0.001


@dataclass
class EnergyParams:
    d0: float = 0.01  # metres per unit of distance energy
    w_align: float = 0.5
    close_dist: float = 0.005
    min_close: int = 3
    w_quality: float = 5.0
    mu: float = 0.5
    n_edges_search: int = 4  # coarser cones during search; full 8 for the final quality
    max_quality_contacts: int = 4

    def __post_init__(self) -> None:
        # The search rates the quality term lazily because it can only lower the energy.
        if self.w_quality < 0:
            raise ValueError(f"EnergyParams.w_quality must be >= 0 (got {self.w_quality})")


@dataclass
class QualityTerm:
    """The potential-quality part of a batch's contact energy, rated on demand.

    ``rows`` (R,): the hands of the batch with ``min_close`` close contacts that the cheap
    closure tests could not prove open; :meth:`bonus` rates some of them (their 6-D hulls are
    the dear part), so a search rates only the hands whose energy it will use.
    """

    rows: np.ndarray  # (R,) batch rows
    wrenches: np.ndarray  # (sum of counts * m, 6) every row's cone wrenches, row after row
    starts: np.ndarray  # (R,) first wrench of each row
    counts: np.ndarray  # (R,) contacts of each row
    m: int  # cone edges per contact
    w_quality: float

    def bonus(self, which: np.ndarray) -> np.ndarray:
        """(len(which),) energy that batch rows ``which`` (a subset of ``rows``) lose to their
        potential quality: ``w_quality`` x epsilon where positive, else 0."""
        at = np.searchsorted(self.rows, which)
        out = np.zeros(len(which))
        for k, g in enumerate(at):
            eps, _ = wrench_space_quality(self.wrenches[self.starts[g]:self.starts[g] + self.counts[g] * self.m])
            if eps > 0:
                out[k] = self.w_quality * eps
        return out


@dataclass
class EnergyTerms:
    """A batch's contact energy in parts: energy = ``contact`` less ``quality``'s bonus on its rows."""

    contact: np.ndarray  # (B,) distance and alignment energy
    n_close: np.ndarray  # (B,) close virtual contacts
    deepest: np.ndarray  # (B,) m, least signed distance of a virtual contact (negative inside)
    quality: QualityTerm


def contact_energy_terms(hand: RigidHand, field: ObjectField, R: np.ndarray, P: np.ndarray,
                         params: EnergyParams) -> EnergyTerms:
    """The contact energy of posed hands with its quality term left unrated.

    R (B,16,3,3), P (B,16,3): part rotations and joint positions (object frame, metres) from
    :meth:`RigidHand.forward_kinematics`."""
    pts = hand.pose_vertices(R, P, hand.virtual_contacts)  # (B,C,3)
    pads = np.einsum("bcij,cj->bci", R[:, hand.vc_part], hand.pad_dirs[hand.vc_part])
    sd, q, n = field.query(pts)
    align = 1.0 + np.einsum("bci,bci->bc", pads, n)
    d = np.abs(sd)
    e = (d / params.d0 + params.w_align * align).mean(axis=1)
    close = (d < params.close_dist) & (align < 0.7)
    n_close = close.sum(axis=1)
    m = params.n_edges_search
    rows = np.flatnonzero(n_close >= params.min_close)
    if not len(rows):
        return EnergyTerms(e, n_close, sd.min(axis=1), QualityTerm(rows, np.zeros((0, 6)), rows, rows, m,
                                                                    params.w_quality))
    # The closest few contacts carry the potential quality; more only slow qhull down.
    chosen = []
    for b in rows:
        idx = np.flatnonzero(close[b])
        chosen.append(idx[np.argsort(d[b, idx])[: params.max_quality_contacts]])
    counts = np.fromiter(map(len, chosen), np.int64, len(chosen))
    bi, ci = np.repeat(rows, counts), np.concatenate(chosen)
    # Every candidate's cone wrenches in one call (each contact's rows are its own).
    w = friction_cone_wrenches(q[bi, ci], n[bi, ci], field.center_mass, field.max_radius, params.mu, n_edges=m)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]) * m
    # The cheap closure tests batched over the candidates with as many contacts (most end there).
    open_ = np.zeros(len(rows), bool)
    for c in np.unique(counts):
        group = np.flatnonzero(counts == c)
        open_[group] = certainly_open(w[starts[group, None] + np.arange(c * m)])  # (G, c*m, 6) sets
    keep = ~open_
    return EnergyTerms(e, n_close, sd.min(axis=1),
                       QualityTerm(rows[keep], w, starts[keep], counts[keep], m, params.w_quality))


def contact_energy(hand: RigidHand, field: ObjectField, R: np.ndarray, P: np.ndarray,
                   params: EnergyParams) -> tuple[np.ndarray, np.ndarray]:
    """(B,) energies and (B,) number of close virtual contacts for posed hands (R,P)."""
    t = contact_energy_terms(hand, field, R, P, params)
    if len(t.quality.rows):
        t.contact[t.quality.rows] -= t.quality.bonus(t.quality.rows)
    return t.contact, t.n_close


def collides(hand: RigidHand, field: ObjectField, R: np.ndarray, P: np.ndarray, tol: float = COLLISION_TOL,
             vertex_ids: np.ndarray | None = None) -> np.ndarray:
    """(B,) True where a hand vertex is deeper than ``tol`` inside the object or an object
    surface point lies inside a part's hull (deeper than ``tol``)."""
    v = hand.pose_vertices(R, P, vertex_ids)
    hit = (field.signed_distance(v, below=-tol) < -tol).any(axis=1)
    rest = np.flatnonzero(~hit)  # a hand already in the object needs no hull test
    if len(rest):
        inside = hand.points_inside_parts(R[rest], P[rest], field.collision_points, margin=tol,
                                          tree=field.collision_tree).sum(axis=1) > 0
        hit[rest] = inside
    return hit
