"""Where the body meets the hand: the hand's wrist-stump profile and the forearm loft built on it.

The hand mesh ends in a short forearm stump closed by a (rounded) cut. The body's
right forearm is a *loft* along the hand frame's +x axis whose cross-section at
the seam plane ``x_seam`` is the hand mesh's own section polygon there (its
polar radius tabulated at 720 angles, shrunk by :data:`SHRINK`), widening
smoothly toward the elbow's ellipse. Proximal of the seam
the forearm is outside the hand's rounded cut (it hides it); distal of the seam
the hand flares wider than the forearm, whose capped end stays hidden inside the
hand. So the silhouettes of hand and forearm meet at the seam without a gap or a
step, whatever the hand's global placement, because the forearm's distal part is
skinned rigidly to the right wrist joint, i.e. to the hand's frame.

Hand frame conventions (the embedded hand's): wrist joint at the origin, fingers
along -x (the forearm extends along +x), palm facing -y, thumb toward +z.
Polar angle of a cross-section point: ``theta = atan2(y - cy, z - cz)`` (0 toward
the thumb, +90 degrees toward the dorsum).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..hand.embedded.sdf import smax

if TYPE_CHECKING:  # trimesh only where the profile is measured (a body build), not where it is used
    import trimesh

#: The forearm's seam section is this much (m) inside the hand's, so the hand covers the join.
SHRINK = 0.0003
#: Distal of the seam the forearm narrows this fast (m per m) and is capped this far (m) in.
INNER_TAPER = 0.25
INNER_DEPTH = 0.008
#: Proximal of the seam the forearm must cover the hand's stump from ``COVER[0]`` to ``COVER[1]``
#: (m) toward the elbow: a faceted or slanted stump can widen there at some angle.
COVER = (0.001, 0.004)


@dataclass(frozen=True)
class WristProfile:
    """The hand stump's cross-section at the seam plane, in the hand frame.

    ``x_seam``: seam plane (m); ``centre``: (cy, cz) polar centre; ``radii``: (N,) the
    section polygon's exact polar radius at N uniform angles ``theta_i = -pi + 2 pi i / N``
    (interpolated linearly, periodically, in between).
    """

    x_seam: float
    centre: np.ndarray
    radii: np.ndarray
    #: (N,) how much (m) the forearm must widen just proximal of the seam to cover the stump there
    lift: np.ndarray | None = None

    def radius(self, theta: np.ndarray) -> np.ndarray:
        return _periodic(self.radii, theta)

    def lift_at(self, theta: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(theta)) if self.lift is None else _periodic(self.lift, theta)

    def half_extents(self) -> tuple[float, float]:
        """(ry, rz): the profile's half-height (dorsal-palmar) and half-width (radial-ulnar)."""
        t = np.linspace(-np.pi, np.pi, 721)
        r = self.radius(t)
        return float(np.ptp(r * np.sin(t)) / 2), float(np.ptp(r * np.cos(t)) / 2)


def _periodic(table: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Linear periodic interpolation of a table at angles -pi + 2 pi i / N."""
    n = len(table)
    t = (np.asarray(theta) + np.pi) * (n / (2 * np.pi))
    i0 = np.floor(t).astype(np.int64)
    w = t - i0
    i0 %= n
    return (1.0 - w) * table[i0] + w * table[(i0 + 1) % n]


def _section_segments(mesh: trimesh.Trimesh, x: float) -> np.ndarray:
    """(S,2,2) the mesh's section at plane x as 2D (y,z) segments."""
    import trimesh

    seg = trimesh.intersections.mesh_plane(mesh, plane_normal=[1.0, 0.0, 0.0], plane_origin=[x, 0.0, 0.0])
    return np.asarray(seg).reshape(-1, 2, 3)[:, :, 1:]


def _section_samples(mesh: trimesh.Trimesh, x: float, per_segment: int = 24) -> np.ndarray:
    """(N,2) (y,z) points densely sampled along the mesh's section polygon at plane x."""
    seg = _section_segments(mesh, x)
    if len(seg) == 0:
        return np.zeros((0, 2))
    t = np.linspace(0.0, 1.0, per_segment, endpoint=False)[None, :, None]
    pts = seg[:, :1] + t * (seg[:, 1:] - seg[:, :1])
    return pts.reshape(-1, 2)


def polar_radii(segments: np.ndarray, centre: np.ndarray, n: int = 720) -> np.ndarray:
    """(n,) distance from ``centre`` to the farthest crossing of a (star-shaped) polygon given as
    (S,2,2) (y,z) segments, along rays at angles -pi + 2 pi i / n (theta = atan2(dy, dz))."""
    theta = -np.pi + 2 * np.pi * np.arange(n) / n
    d = np.stack([np.sin(theta), np.cos(theta)], axis=1)  # (n,2) in (y,z)
    a = segments[:, 0] - centre
    e = segments[:, 1] - segments[:, 0]
    # Solve a + u e = r d for (r, u) per ray and segment.
    cross = lambda p, q: p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]  # noqa: E731
    den = cross(d[:, None, :], e[None])  # (n,S)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = cross(a[None], e[None]) / den
        u = cross(a[None], d[:, None, :]) / den
    ok = (np.abs(den) > 1e-15) & (u >= -1e-9) & (u <= 1 + 1e-9) & (r > 0)
    r = np.where(ok, r, -np.inf).max(axis=1)
    if not np.all(np.isfinite(r)):
        raise ValueError("the wrist section is not star-shaped around its centre")
    return r


def find_seam(mesh: trimesh.Trimesh, step: float = 0.0005, slope_max: float = 0.7) -> float:
    """The x where the stump's rounded cut ends: going from the cut toward the palm, the
    first plane where the mean section radius grows slower than ``slope_max`` per unit x."""
    x_cut = float(mesh.vertices[:, 0].max())
    xs = x_cut - step * np.arange(2, 80)
    radii = []
    for x in xs:
        p = _section_samples(mesh, x)
        radii.append(np.mean(np.ptp(p, axis=0)) / 2 if len(p) else 0.0)
    radii = np.asarray(radii)
    slope = np.diff(radii) / step
    for i in range(2, len(slope)):
        if slope[i] < slope_max and slope[i - 1] < slope_max:
            return float(xs[i])
    return float(x_cut - 0.008)


def measure_wrist_profile(hand_verts: np.ndarray, hand_faces: np.ndarray, x_seam: float | None = None) -> WristProfile:
    """The hand stump's section polygon at the seam (found automatically when ``x_seam`` is None).

    Args:
        hand_verts: (V,3) rest vertices in the hand frame (wrist at origin, forearm along +x).
        hand_faces: (F,3).
    """
    import trimesh

    mesh = trimesh.Trimesh(hand_verts, hand_faces, process=False)
    if x_seam is None:
        x_seam = find_seam(mesh)
    seg = _section_segments(mesh, x_seam)
    if len(seg) < 6:
        raise ValueError(f"the hand mesh has no wrist section at x={x_seam:.4f}")
    p = seg.reshape(-1, 2)
    centre = 0.5 * (p.min(0) + p.max(0))
    radii = polar_radii(seg, centre)
    # The stump's envelope just proximal of the seam, around the same centre (SHRINK clear of it).
    ahead = [_section_segments(mesh, x) for x in np.linspace(x_seam + COVER[0], x_seam + COVER[1], 7)]
    envelope = np.max([polar_radii(a, centre) for a in ahead if len(a) >= 6] or [np.zeros_like(radii)], axis=0)
    lift = np.maximum(envelope + SHRINK - (radii - SHRINK), 0.0)
    return WristProfile(x_seam=float(x_seam), centre=centre, radii=radii, lift=lift)


def smoothstep01(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


@dataclass(frozen=True)
class ForearmLoft:
    """The forearm as a loft in the hand frame, from inside the hand (x_in) to the elbow (x_end).

    Cross-section radius r(theta, x): the wrist profile (minus :data:`SHRINK`) at
    ``x_seam``, blended by a smoothstep over ``ramp`` of the seam-to-elbow length
    into the elbow ellipse (``elbow_ry``, ``elbow_rz``, centred on the axis).
    """

    profile: WristProfile
    x_end: float
    elbow_ry: float
    elbow_rz: float
    ramp: float = 0.72
    cap_k: float = 0.002

    @property
    def x_in(self) -> float:
        return self.profile.x_seam - INNER_DEPTH

    def _blend(self, x: np.ndarray) -> np.ndarray:
        u = (x - self.profile.x_seam) / (self.x_end - self.profile.x_seam)
        return smoothstep01(u / self.ramp)

    def _radius(self, theta: np.ndarray, x: np.ndarray) -> np.ndarray:
        rw = self.profile.radius(theta) - SHRINK - INNER_TAPER * np.maximum(self.profile.x_seam - x, 0.0)
        rw = rw + self.profile.lift_at(theta) * smoothstep01((x - self.profile.x_seam) / COVER[0])
        re = 1.0 / np.sqrt((np.sin(theta) / self.elbow_ry) ** 2 + (np.cos(theta) / self.elbow_rz) ** 2)
        g = self._blend(x)
        return rw + g * (re - rw)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """Approximate signed distance at hand-frame points (N,3)."""
        x = q[:, 0]
        g = self._blend(x)
        cy, cz = (1.0 - g) * self.profile.centre[0], (1.0 - g) * self.profile.centre[1]
        dy, dz = q[:, 1] - cy, q[:, 2] - cz
        rho = np.hypot(dy, dz)
        theta = np.arctan2(dy, dz)
        r = self._radius(theta, x)
        e = 1e-4
        r_t = (self._radius(theta + e, x) - self._radius(theta - e, x)) / (2 * e)
        r_x = (self._radius(theta, x + e) - self._radius(theta, x - e)) / (2 * e)
        f = (rho - r) / np.sqrt(1.0 + r_x**2 + (r_t / np.maximum(rho, 0.3 * r)) ** 2)
        k = self.cap_k
        return smax(smax(f, self.x_in - x, k), x - self.x_end, k)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        r = max(self.elbow_ry, self.elbow_rz, float(self.profile.radii.max())) + 0.01
        return np.array([self.x_in - 0.005, -r, -r]), np.array([self.x_end + 0.005, r, r])

