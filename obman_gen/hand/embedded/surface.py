"""The hand's skin as an implicit surface, and its triangle mesh.

The skin is the zero set of a signed distance field built on the rest skeleton:

* the palm: per long finger a metacarpal "ray" (bone, dorsal, makes the
  knuckles) and a palmar pad, thenar and hypothenar eminences, webs between the
  finger bases, and a short elliptic forearm stump cut flat at the wrist side;
  all smooth-unioned (polynomial smooth-min) into one body;
* each finger: tapered capsules with elliptical cross-sections per phalanx,
  slight knuckle bulges, a rounded tip with a flattened nail side;
* each finger is smooth-unioned with the palm only, never with its neighbours,
  so the fingers stay separate along the phalanges.

The mesh is extracted with marching cubes on a ~1 mm grid (the field is
evaluated exactly only in a narrow band around the surface), decimated by
quadric error to a little above MANO's resolution, then remeshed adaptively
(:mod:`obman_gen.geometry.meshing`) to ~1.5K well-shaped faces, finer on the
fingers than on the palm, with every vertex projected onto the zero set.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import trimesh
from scipy.ndimage import map_coordinates

from obman_gen.geometry.meshing import (closed_genus0, decimate_closed, flip_edges, iso_surface, project_onto, relax,
                                        remesh, split_to_count, unit_rows)

from . import sdf
from .skeleton import FINGER_JOINTS, Skeleton

#: Blend sizes (m).
K_PALM = 0.011     # between palm primitives
K_FINGER = 0.0065  # finger into palm
K_THUMB = 0.011    # thumb into palm (the thenar web)
K_JOINT = 0.0025   # phalanges and knuckle bulges of one finger
FAR = 0.05         # value used outside a primitive's bounding box (> every blend size)
MARGIN = 0.014


@dataclass
class Primitive:
    """One SDF primitive: ``fn(points) -> (N,)`` with an axis-aligned bounding box."""

    fn: Callable[[np.ndarray], np.ndarray]
    lo: np.ndarray
    hi: np.ndarray
    part: int  # joint index whose bone the primitive belongs to (0: palm)

    def __call__(self, p: np.ndarray) -> np.ndarray:
        inside = np.all((p >= self.lo - MARGIN) & (p <= self.hi + MARGIN), axis=1)
        out = np.full(len(p), FAR)
        if inside.any():
            out[inside] = self.fn(p[inside])
        return out


def _cone(a, b, ra, rb, up=None, squash=1.0, part=0) -> Primitive:
    a, b = np.asarray(a, float), np.asarray(b, float)
    r = max(ra, rb)
    if up is None or squash == 1.0:
        fn = lambda p: sdf.round_cone(p, a, b, ra, rb)  # noqa: E731
    else:
        up = np.asarray(up, float)
        fn = lambda p: sdf.squashed_round_cone(p, a, b, ra, rb, up, squash)  # noqa: E731
    return Primitive(fn, np.minimum(a, b) - r, np.maximum(a, b) + r, part)


class HandSDF:
    """The skin's signed distance field for a skeleton. Call it on (N,3) points -> (N,)."""

    def __init__(self, skel: Skeleton):
        self.skel = skel
        self.palm = self._palm_primitives()
        self.fingers = {name: self._finger_primitives(name) for name in FINGER_JOINTS}
        self.cut_x = 0.022  # the forearm stump is cut flat here (proximal side, +x)
        self._nail_planes = {name: self._nail_plane(name) for name in FINGER_JOINTS}
        self._finger_boxes = {
            name: (np.min([q.lo for q in prims], axis=0) - MARGIN, np.max([q.hi for q in prims], axis=0) + MARGIN)
            for name, prims in self.fingers.items()
        }

    # -- construction -------------------------------------------------------------------------
    def _palm_primitives(self) -> list[Primitive]:
        s = self.skel
        prims = []
        for name in ("index", "middle", "ring", "pinky"):
            j1 = FINGER_JOINTS[name][0]
            m, u = s.J[j1], s.direction[j1]
            rf = s.r_start[j1]
            base = np.array([-0.012, 0.004, 0.52 * m[2] + 0.001])
            # Metacarpal: the head is a little wider than the finger, which reads as a knuckle.
            prims.append(_cone(base, m + [0.0, 0.0015, 0.0], 0.0105, rf + 0.0011))
            # Palmar pad under the metacarpal, reaching past the MCP to the finger crease.
            prims.append(_cone([-0.004, -0.0055, 0.60 * m[2]], m + 0.004 * u + [0.0, -0.0045, 0.0], 0.0108, 0.0085))
        # Webs: short bridges between neighbouring finger bases, on the palmar half.
        order = ("index", "middle", "ring", "pinky")
        for a, b in zip(order[:-1], order[1:]):
            ja, jb = FINGER_JOINTS[a][0], FINGER_JOINTS[b][0]
            pa = s.J[ja] + 0.012 * s.direction[ja] + [0, -0.0035, 0]
            pb = s.J[jb] + 0.012 * s.direction[jb] + [0, -0.0035, 0]
            prims.append(_cone(pa, pb, 0.0052, 0.0052))
        t1, t2, t3 = FINGER_JOINTS["thumb"]
        i1 = FINGER_JOINTS["index"][0]
        # Thenar eminence, along the thumb metacarpal on its palmar/ulnar side.
        tip_side = s.J[t2] - 0.30 * (s.J[t2] - s.J[t1]) + [0.0, -0.0025, -0.0045]
        prims.append(_cone([-0.006, -0.0095, 0.0130], tip_side, 0.0140, 0.0108, part=t1))
        # First web space: a thin sheet from the thumb's proximal phalanx to the index metacarpal.
        web_a = s.J[t2] + 0.25 * (s.J[t3] - s.J[t2])
        web_b = s.J[i1] + [0.022, -0.002, -0.002]
        up = np.cross(web_b - web_a, s.direction[t2])
        up /= np.linalg.norm(up)
        prims.append(_cone(web_a, web_b, 0.0075, 0.0095, up, 0.55))
        # Hypothenar eminence along the ulnar edge.
        p1 = FINGER_JOINTS["pinky"][0]
        prims.append(_cone([-0.010, -0.0060, -0.0215], [s.J[p1][0] + 0.020, -0.0065, s.J[p1][2] + 0.002],
                           0.0125, 0.0102))
        # Forearm stump, tapering into the palm; the flat cut is applied to the union (see __call__).
        prims.append(_cone([0.060, 0.0005, 0.0010], [-0.018, 0.0, 0.0], 0.0270, 0.0215, [0.0, 1.0, 0.0], 0.64))
        return prims

    def _finger_primitives(self, name: str) -> list[Primitive]:
        s = self.skel
        prims = []
        for k, j in enumerate(FINGER_JOINTS[name]):
            a, b = s.J[j], s.bone_end[j]
            u = s.direction[j]
            ra, rb = s.r_start[j], s.r_end[j]
            if k == 2:
                b = b - rb * u  # the tip cap's centre, so the skin ends at bone_end
            prims.append(_cone(a, b, ra, rb, s.dorsal[j], s.squash[j], part=j))
            if k > 0:
                # Knuckle bulge over the joint, offset dorsally.
                c = a + 0.18 * ra * s.squash[j] * s.dorsal[j]
                r = 1.04 * ra
                prims.append(_cone(c - 0.002 * u, c + 0.002 * u, r, r, s.dorsal[j], s.squash[j], part=j - 1))
        return prims

    def _nail_plane(self, name: str) -> Callable[[np.ndarray], np.ndarray]:
        """Signed distance above the flattened nail side of a distal phalanx (0 on the nail)."""
        s = self.skel
        j = FINGER_JOINTS[name][2]
        n, u = s.dorsal[j], s.direction[j]
        sq = s.squash[j]
        p0 = s.J[j] + 0.93 * sq * s.r_start[j] * n
        p1 = s.bone_end[j] - s.r_end[j] * u + 0.80 * sq * s.r_end[j] * n
        along = p1 - p0
        normal = n - (n @ along) / (along @ along) * along
        normal /= np.linalg.norm(normal)
        return lambda p: (p - p0) @ normal

    # -- evaluation ---------------------------------------------------------------------------
    @staticmethod
    def _accumulate(d: np.ndarray, p: np.ndarray, prim: Primitive, k: float) -> None:
        """d = smin(d, prim(p), k) in place, evaluating only inside the primitive's box."""
        idx = np.flatnonzero(np.all((p >= prim.lo - MARGIN) & (p <= prim.hi + MARGIN), axis=1))
        if len(idx):
            d[idx] = sdf.smin(d[idx], prim.fn(p[idx]), k)

    def palm_sdf(self, p: np.ndarray) -> np.ndarray:
        d = np.full(len(p), FAR)
        for prim in self.palm:
            self._accumulate(d, p, prim, K_PALM)
        return d

    def finger_sdf(self, name: str, p: np.ndarray) -> np.ndarray:
        d = np.full(len(p), FAR)
        for prim in self.fingers[name]:
            self._accumulate(d, p, prim, K_JOINT)
        # Flatten the nail side of the distal phalanx only (fading in beyond the DIP).
        j = FINGER_JOINTS[name][2]
        s = self.skel
        w = np.clip(((p - s.J[j]) @ s.direction[j]) / (0.35 * s.length[j]), 0.0, 1.0)
        idx = np.flatnonzero(w > 0)
        if len(idx):
            flat = sdf.smax(d[idx], self._nail_planes[name](p[idx]), 0.0025)
            d[idx] = (1 - w[idx]) * d[idx] + w[idx] * flat
        return d

    def __call__(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64)
        palm = self.palm_sdf(p)
        d = palm.copy()
        for name, (lo, hi) in self._finger_boxes.items():
            idx = np.flatnonzero(np.all((p >= lo) & (p <= hi), axis=1))
            if len(idx):
                k = K_THUMB if name == "thumb" else K_FINGER
                d[idx] = np.minimum(d[idx], sdf.smin(palm[idx], self.finger_sdf(name, p[idx]), k))
        return sdf.smax(d, p[:, 0] - self.cut_x, 0.003)

    def value_and_gradient(self, p: np.ndarray, eps: float = 2e-5) -> tuple[np.ndarray, np.ndarray]:
        """(N,) values and (N,3) central-difference gradients, in one batched evaluation."""
        n = len(p)
        offs = np.concatenate([np.zeros((1, 3)), eps * np.eye(3), -eps * np.eye(3)])
        vals = self((p[None] + offs[:, None]).reshape(-1, 3)).reshape(7, n)
        return vals[0], ((vals[1:4] - vals[4:7]) / (2 * eps)).T

    def gradient(self, p: np.ndarray, eps: float = 2e-5) -> np.ndarray:
        """(N,3) central-difference gradient."""
        return self.value_and_gradient(p, eps)[1]

    def part_distances(self, p: np.ndarray) -> np.ndarray:
        """(N,16) distance of each point to the primitives of each bone (palm: column 0)."""
        out = np.full((len(p), 16), FAR)
        for prims in [self.palm, *self.fingers.values()]:
            for prim in prims:
                out[:, prim.part] = np.minimum(out[:, prim.part], prim(p))
        return out

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        prims = self.palm + [q for v in self.fingers.values() for q in v]
        lo = np.min([q.lo for q in prims], axis=0) - 0.004
        hi = np.max([q.hi for q in prims], axis=0) + 0.004
        hi[0] = min(hi[0], self.cut_x + 0.004)
        return lo, hi


def _grid_sdf(field: HandSDF, spacing: float, coarse: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """SDF samples on a regular grid (values, origin).

    Evaluated exactly only in a narrow band around the surface: a grid ``coarse``
    times coarser is evaluated first and trilinearly upsampled; fine samples
    whose upsampled value is within ~1.5 coarse cells of zero are recomputed.
    Far from the surface only the sign matters to marching cubes.
    """
    lo, hi = field.bounds()
    n = np.ceil((hi - lo) / spacing).astype(int) + 1
    n = ((n + coarse - 2) // coarse) * coarse + 1  # fine grid nodes align with coarse ones
    nc = (n - 1) // coarse + 1
    axes_c = [lo[i] + coarse * spacing * np.arange(nc[i]) for i in range(3)]
    Xc = np.stack(np.meshgrid(*axes_c, indexing="ij"), axis=-1).reshape(-1, 3)
    vc = field(Xc).reshape(nc)
    idx = np.stack(np.meshgrid(*[np.arange(k) / coarse for k in n], indexing="ij"), axis=0).reshape(3, -1)
    vals = map_coordinates(vc, idx, order=1)
    band = np.flatnonzero(np.abs(vals) < 1.5 * np.sqrt(3.0) * coarse * spacing)
    pts = lo + spacing * idx[:, band].T * coarse
    chunk = 400_000
    for s in range(0, len(band), chunk):
        vals[band[s : s + chunk]] = field(pts[s : s + chunk])
    return vals.reshape(n), lo


def density_scale(field: HandSDF, p: np.ndarray, finger_scale: float = 1.8) -> np.ndarray:
    """(N,) >= 1: how much finer than the palm the mesh should be at each point.

    Fingers get ``finger_scale`` times shorter edges than the palm (MANO is also
    denser on the fingers); the transition is smooth across the finger bases.
    """
    d = field.part_distances(p)
    d_palm = np.minimum(d[:, 0], d[:, FINGER_JOINTS["thumb"][0]])
    d_finger = np.delete(d, [0, FINGER_JOINTS["thumb"][0]], axis=1).min(axis=1)
    fingerness = 1.0 / (1.0 + np.exp(np.clip((d_finger - d_palm) / 0.005, -50, 50)))
    return 1.0 + (finger_scale - 1.0) * fingerness


def extract_mesh(field: HandSDF, spacing: float = 0.001, target_faces: int = 1540,
                 finger_scale: float = 1.6, remesh_iters: int = 12,
                 n_vertices: int | None = None) -> trimesh.Trimesh:
    """Closed, outward-oriented skin mesh of ``field`` with about ``target_faces`` faces.

    Args:
        spacing: marching-cubes grid step (m); ~1 mm resolves the gaps between fingers.
        target_faces: face count aimed at; the remeshed result lands within a few percent.
        finger_scale: how much shorter the edges on the fingers are than on the palm.
        n_vertices: if given, the relatively longest edges are then split until the mesh has
            exactly this many vertices (MANO's 778, so tools that hard-code it accept the hand);
            ``target_faces`` must leave the remeshed hand a little below it.
    """
    mesh = decimate_closed(iso_surface(*_grid_sdf(field, spacing), spacing), int(1.3 * target_faces))
    # Edge length so that equilateral triangles of the sizing field tile the area with
    # target_faces (0.975: calibrated, the remesher settles ~5% coarser than that).
    dens = density_scale(field, mesh.triangles_center, finger_scale)
    h0 = 0.975 * np.sqrt(np.sum(mesh.area_faces * dens**2) / (target_faces * np.sqrt(3.0) / 4.0))
    h = lambda p: h0 / density_scale(field, p, finger_scale)  # noqa: E731
    normal = lambda p: unit_rows(field.gradient(p))  # noqa: E731
    project = lambda p: project_onto(field, p)  # noqa: E731
    v, f = remesh(mesh.vertices, mesh.faces, h, project, normal, iters=remesh_iters)
    if n_vertices is not None:
        if len(v) > n_vertices:
            raise RuntimeError(f"remeshed hand has {len(v)} vertices, more than {n_vertices}: lower target_faces")
        v, f = split_to_count(v, f, n_vertices, h)
        for _ in range(3):  # even out the split neighbourhoods; topology (the count) is unchanged
            f = flip_edges(v, f)
            v = project(relax(v, f, normal))
    out = closed_genus0(v, f)
    if out is None or (n_vertices is not None and len(out.vertices) != n_vertices):
        raise RuntimeError("remeshing broke the hand mesh's manifoldness")
    if out.volume < 0:
        out.invert()
    return out
