"""Fast signed distance and closest-point queries against one object, batched.

Two layers: a coarse signed-distance grid (trilinear lookup, O(1) per point) answers
points away from the surface; points within a few grid cells of it are refined
against dense surface samples (with face normals) in a KD-tree, taking the offset
along the nearest sample's normal (point-to-plane). That is exact on flat patches
and within r²/2R of the truth on curved ones (r = sample spacing, R = curvature
radius). Sign convention: the project's, negative inside, positive outside (metres), as
:func:`obman_gen.geometry.distance.signed_distance` (the exact distance this approximates).

The sign of a point beyond the near band comes from a ray-parity inside test on the
mesh, not from the nearest sample's normal: beside a thin part (a plate, a blade) the
nearest sample often lies on a face whose plane the point is behind although it is far
outside. Samples whose normal is undefined (zero-area faces, vertices whose face normals
cancel, as hole filling leaves them) are dropped, so every normal the field returns is
a unit vector.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.ndimage import map_coordinates
from scipy.spatial import cKDTree

from obman_gen.geometry.distance import inside_trimesh
from obman_gen.seeding import derive_rng

try:  # with the module, not at first use: threadpoolctl limits only the OpenMP runtimes already loaded
    from pykdtree.kdtree import KDTree
except ImportError:  # reading contact zones (the train extra) needs no field
    KDTree = None


@dataclass
class ObjectField:
    """Distance field of a watertight object mesh (object frame, metres)."""

    mesh: trimesh.Trimesh
    samples: np.ndarray  # (S,3) surface points
    normals: np.ndarray  # (S,3) outward unit normals
    tree: "KDTree"  # pykdtree's, of ``samples`` (nearest-sample queries: see :meth:`nearest`)
    spacing: float  # mean sample spacing (m)
    center_mass: np.ndarray  # (3,)
    max_radius: float  # max distance from the centre of mass to a vertex (GraspIt's torque scale)
    collision_points: np.ndarray  # (C,3) sparse surface points for hand-hull penetration tests
    grid: np.ndarray  # (X,Y,Z) signed distances at grid nodes
    grid_origin: np.ndarray  # (3,)
    grid_step: float
    collision_tree: cKDTree | None = None  # KD-tree of collision_points (ball queries in part-hull tests)

    @classmethod
    def build(cls, mesh: trimesh.Trimesh, seed: int = 0, spacing: float = 0.0012, max_samples: int = 120_000,
              n_collision: int = 1500, grid_step: float = 0.003, grid_margin: float = 0.03) -> "ObjectField":
        rng = derive_rng(seed, "object_field", int(len(mesh.faces)))
        n = int(np.clip(mesh.area / spacing**2, 2000, max_samples))
        pts, fidx = trimesh.sample.sample_surface_even(mesh, n, seed=int(rng.integers(2**31)))
        if len(pts) < n // 2:  # sample_surface_even can under-fill; top up uniformly
            extra, efidx = trimesh.sample.sample_surface(mesh, n - len(pts), seed=int(rng.integers(2**31)))
            pts, fidx = np.concatenate([pts, extra]), np.concatenate([fidx, efidx])
        normals = mesh.face_normals[fidx]
        # Every vertex too, so sharp corners are represented (those with a defined normal).
        vn, v_ok = _vertex_normals(mesh)
        pts = np.concatenate([pts, mesh.vertices[v_ok]])
        normals = np.concatenate([normals, vn[v_ok]])
        ok = np.linalg.norm(normals, axis=1) > 0.5  # zero-area faces have zero normals
        pts, normals = pts[ok], normals[ok]
        cm = np.asarray(mesh.center_mass if mesh.is_volume else mesh.centroid, dtype=np.float64)
        sel = rng.choice(len(pts), size=min(n_collision, len(pts)), replace=False)
        fld = cls(
            mesh=mesh, samples=pts, normals=normals, tree=_nearest_tree(pts),
            spacing=float(np.sqrt(mesh.area / len(pts))), center_mass=cm,
            max_radius=float(np.linalg.norm(mesh.vertices - cm, axis=1).max()),
            collision_points=pts[sel], grid=np.zeros((1, 1, 1)), grid_origin=np.zeros(3), grid_step=grid_step,
            collision_tree=cKDTree(pts[sel]),
        )
        lo = mesh.bounds[0] - grid_margin
        dims = np.ceil((mesh.bounds[1] + grid_margin - lo) / grid_step).astype(int) + 1
        axes = [lo[i] + grid_step * np.arange(dims[i]) for i in range(3)]
        nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        fld.grid = fld._grid_values(nodes, band=4.0 * grid_step, rng=rng).reshape(tuple(dims))
        fld.grid_origin = lo
        return fld

    def _grid_values(self, nodes: np.ndarray, band: float, rng: np.random.Generator,
                     n_coarse: int = 2000) -> np.ndarray:
        """(N,) signed distances (m) at grid nodes (N,3): exact within ``band`` of the surface,
        farther an upper bound (the distance to a coarse subset of the samples) with the
        ray-parity sign.

        Why: a nearest-sample query far from a surface point cloud (the middle of a ball, where
        every sample is nearly equidistant) visits most of the KD-tree; bounding the fine query
        makes the grid ~5x cheaper. Far values are only ever read as "far" (the near test and
        every contact/collision threshold sit well inside ``band``) and for their sign.
        """
        dist, idx = self.nearest(nodes, upper_bound=band)
        near = np.isfinite(dist)
        out = np.empty(len(nodes))
        p = nodes[near]
        offset = np.einsum("ij,ij->i", p - self.samples[idx[near]], self.normals[idx[near]])
        out[near] = self._signed(p, dist[near], offset)
        far = ~near
        if far.any():
            sub = self.samples[rng.choice(len(self.samples), size=min(n_coarse, len(self.samples)), replace=False)]
            d_far, _ = _nearest_tree(sub).query(nodes[far], k=1)
            d_far = np.maximum(d_far, band)
            out[far] = np.where(self.contains(nodes[far]), -d_far, d_far)
        return out

    def _signed(self, p: np.ndarray, dist: np.ndarray, offset: np.ndarray) -> np.ndarray:
        """(N,) signed distance from the nearest-sample distance and plane offset (m).

        Near the surface the plane offset is the accurate distance; farther out the
        Euclidean distance, signed by the inside test (the offset's sign is unreliable
        there): the grid's sign once the grid exists (its nodes were signed by ray parity;
        points beyond it are outside), ray parity itself while the grid is being built.
        """
        sd = offset.copy()
        far = dist >= 4.0 * self.spacing
        if far.any():
            if self.grid.size > 1:
                val, outside = self._grid_lookup(p[far])
                inside = ~outside & (val < 0)
            else:
                inside = self.contains(p[far])
            sd[far] = np.where(inside, -dist[far], dist[far])
        return sd

    def nearest(self, points: np.ndarray, upper_bound: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Distance (N,) to the nearest surface sample (m) and its index (N,) for points (N,3);
        with ``upper_bound`` (m), inf and an index past the end where none is that close."""
        return self.tree.query(np.asarray(points, dtype=np.float64), k=1, distance_upper_bound=upper_bound)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: points (N,3) inside the closed mesh (deterministic 3-ray parity vote)."""
        return inside_trimesh(np.asarray(points, dtype=np.float64).reshape(-1, 3), self.mesh)

    def _exact(self, p: np.ndarray) -> np.ndarray:
        dist, idx = self.nearest(p)
        offset = np.einsum("ij,ij->i", p - self.samples[idx], self.normals[idx])
        return self._signed(p, dist, offset)

    def _grid_lookup(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trilinear grid value and an 'outside the grid box' mask for points (N,3)."""
        g = (p - self.grid_origin) / self.grid_step
        dims = np.array(self.grid.shape)
        outside = np.any((g < 0) | (g > dims - 1), axis=1)
        g = np.clip(g, 0, dims - 1 - 1e-9)
        # Trilinear interpolation in C (order=1, no spline prefilter): the hottest call of the search.
        val = map_coordinates(self.grid, g.T, order=1, mode="nearest", prefilter=False)
        return val, outside

    def signed_distance(self, points: np.ndarray, below: float | None = None) -> np.ndarray:
        """(...,) signed distance (m, negative inside) for points (...,3).

        Within three grid steps of the surface the value is the exact (sample) one, elsewhere
        the grid's. ``below``: the caller only compares the result with this threshold (m), so
        points whose grid value is two grid steps above it keep that value: the grid is within
        ~4.3 mm (the worst measured over 16 procedural objects) of the exact value, so the
        comparison comes out the same, and a collision test refines about half as many points.
        """
        shape = points.shape[:-1]
        p = points.reshape(-1, 3)
        sd, outside = self._grid_lookup(p)
        sd = np.where(outside, np.maximum(sd, self.grid_step), sd)  # beyond the margin: outside
        top = 3.0 * self.grid_step if below is None else min(3.0 * self.grid_step, below + 2.0 * self.grid_step)
        near = ~outside & (sd > -3.0 * self.grid_step) & (sd < top)
        if near.any():
            sd[near] = self._exact(p[near])
        return sd.reshape(shape)

    def query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Signed distance, closest surface sample and its outward normal for points (...,3).

        Exact KD-tree path for every point: use for small sets (virtual contacts).
        """
        shape = points.shape[:-1]
        p = points.reshape(-1, 3)
        dist, idx = self.nearest(p)
        q, n = self.samples[idx], self.normals[idx]
        offset = np.einsum("ij,ij->i", p - q, n)
        sd = self._signed(p, dist, offset)
        return sd.reshape(shape), q.reshape(shape + (3,)), n.reshape(shape + (3,))


def _nearest_tree(points: np.ndarray) -> "KDTree":
    """A KD-tree for nearest-sample queries: pykdtree's, the same neighbours and distances as
    scipy's cKDTree (measured: every index and distance equal) in two thirds of the time on
    the planner's far points. Its OpenMP threads follow ``threadpoolctl`` limits (the planner
    holds them to one: grasp_planner.run)."""
    if KDTree is None:
        from obman_gen.extras import require

        require("grasps")  # names the pip install to run
    return KDTree(np.ascontiguousarray(points, dtype=np.float64), leafsize=32)  # bigger leaves: far queries faster


def _vertex_normals(mesh: trimesh.Trimesh, min_agreement: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted vertex normals and where they are defined.

    Returns (V,3) unit normals and (V,) bool: False where the adjacent face normals
    cancel (the weighted sum is shorter than ``min_agreement`` of the adjacent area:
    a fin, a collapsed fan) or the vertex has no face of non-zero area.
    """
    fn = np.asarray(mesh.face_normals, dtype=np.float64)
    area = np.asarray(mesh.area_faces, dtype=np.float64)
    acc = np.zeros((len(mesh.vertices), 3))
    tot = np.zeros(len(mesh.vertices))
    for k in range(3):
        np.add.at(acc, mesh.faces[:, k], fn * area[:, None])
        np.add.at(tot, mesh.faces[:, k], area)
    norm = np.linalg.norm(acc, axis=1)
    ok = (tot > 0) & (norm > min_agreement * tot)
    out = np.zeros_like(acc)
    out[ok] = acc[ok] / norm[ok, None]
    return out, ok
