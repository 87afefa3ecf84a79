"""Cheap interpenetration checks of a posture: bone capsules and the palm's distance field.

Each finger bone is a capsule (the first bone of a chain starts 30% along,
past the webbed / thenar-embedded base). Two bones of different fingers
interpenetrate when their axes come closer than the sum of their radii: the
half-widths for two long fingers (they meet side by side), the mean of
half-width and half-thickness when the thumb is involved (it meets the fingers
pad to pad, or across their backs); a finger sinks into the palm when probe points along its bones get
deeper into the palm's own skin field than they sit at rest.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .kinematics import fk_dofs
from .skeleton import FINGER_JOINTS, JOINT_FINGER, Skeleton

FINGER_TOL = 0.0010    # allowed capsule overlap between fingers (m): soft tissue
PALM_TOL = 0.0025      # allowed extra sinking of a finger into the palm (m)


def segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Distance between segments [p1,q1] and [p2,q2], broadcast over leading axes (...,3) -> (...)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.sum(d1 * d1, -1)
    e = np.sum(d2 * d2, -1)
    f = np.sum(d2 * r, -1)
    c = np.sum(d1 * r, -1)
    b = np.sum(d1 * d2, -1)
    den = a * e - b * b
    s = np.where(den > 1e-16, np.clip((b * f - c * e) / np.maximum(den, 1e-16), 0, 1), 0.0)
    t = (b * s + f) / e
    t_c = np.clip(t, 0, 1)
    s = np.where(t < 0, np.clip(-c / a, 0, 1), np.where(t > 1, np.clip((b - c) / a, 0, 1), s))
    t = t_c
    return np.linalg.norm(p1 + s[..., None] * d1 - (p2 + t[..., None] * d2), axis=-1)


class CollisionModel:
    """Bone capsules of the posed skeleton and the palm's distance field."""

    def __init__(self, skel: Skeleton, palm_sdf: Callable[[np.ndarray], np.ndarray]):
        """Args: palm_sdf: signed distance (N,3) -> (N,) to the palm (wrist part) skin at rest."""
        self.skel = skel
        self.palm_sdf = palm_sdf
        bones = np.arange(1, 16)
        start = skel.J[bones].copy()
        end = skel.bone_end[bones].copy()
        u = skel.direction[bones]
        first = np.isin(bones, [js[0] for js in FINGER_JOINTS.values()])
        # Skip the webbed / thenar-embedded base of each chain's first bone.
        start[first] += (0.30 * skel.length[bones][first])[:, None] * u[first]
        tip = np.isin(bones, [js[2] for js in FINGER_JOINTS.values()])
        end[tip] -= skel.r_end[bones][tip][:, None] * u[tip]
        # Half-width and half-thickness of each bone (mean of both ends).
        r = 0.5 * (skel.r_start[bones] + skel.r_end[bones])
        self.radius_wide = r
        self.radius_thin = skel.squash[bones] * r
        self.points = np.concatenate([start, end])
        self.point_joint = np.concatenate([bones, bones])
        finger = np.array([JOINT_FINGER[j] for j in bones])
        ia, ib = np.triu_indices(15, 1)
        keep = finger[ia] != finger[ib]
        self.pairs = (ia[keep], ib[keep])
        # Long fingers meet side by side (widths count); the thumb meets them pad to pad or
        # across their backs (between width and thickness).
        thumb = finger == "thumb"
        ia, ib = self.pairs
        mixed = 0.5 * (self.radius_thin + self.radius_wide)
        self.pair_radius = np.where(thumb[ia] | thumb[ib], mixed[ia] + mixed[ib],
                                    self.radius_wide[ia] + self.radius_wide[ib])
        # Palm probes: points along the middle/distal bones and the outer half of the first ones.
        firsts = [js[0] for js in FINGER_JOINTS.values()]
        lasts = [js[2] for js in FINGER_JOINTS.values()]
        probes, pj, pr = [], [], []
        for j in bones:
            if j == FINGER_JOINTS["thumb"][0]:
                continue  # the thumb metacarpal lies inside the thenar
            for t in ((0.6, 1.0) if j in firsts else (0.0, 0.5, 1.0)):
                L = skel.length[j] - (skel.r_end[j] if j in lasts else 0.0)
                probes.append(skel.J[j] + t * L * skel.direction[j])
                pj.append(j)
                pr.append(skel.squash[j] * (skel.r_start[j] + t * (skel.r_end[j] - skel.r_start[j])))
        self.probes = np.array(probes)
        self.probe_joint = np.array(pj)
        self.probe_radius = np.array(pr)

        # A probe may not sink deeper into the palm than it sits at rest (the finger bases are
        # embedded in the webs and pads by construction).
        rest = palm_sdf(self.probes) - self.probe_radius
        self.probe_floor = np.minimum(rest, 0.0)

    def penetration(self, dofs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Interpenetration (m, positive when violating, before tolerances) of postures (B,15,3).

        Returns:
            finger-finger capsule overlaps (B, n_pairs) and palm sinking of the probes (B, n_probes).
        """
        pts = np.concatenate([self.points, self.probes])
        pj = np.concatenate([self.point_joint, self.probe_joint])
        p = fk_dofs(self.skel.J, self.skel.joint_axes, dofs, pts, pj)
        seg_a, seg_b = p[:, :15], p[:, 15:30]
        probes = p[:, 30:]
        ia, ib = self.pairs
        dist = segment_distance(seg_a[:, ia], seg_b[:, ia], seg_a[:, ib], seg_b[:, ib])
        fingers = self.pair_radius - dist
        d_palm = self.palm_sdf(probes.reshape(-1, 3)).reshape(probes.shape[:2]) - self.probe_radius
        return fingers, self.probe_floor - d_palm

    def valid(self, dofs: np.ndarray) -> np.ndarray:
        """(B,) True where a posture (B,15,3) has no finger-finger or finger-palm interpenetration."""
        fingers, palm = self.penetration(dofs)
        return np.all(fingers < FINGER_TOL, axis=1) & np.all(palm < PALM_TOL, axis=1)


