"""Fast signed distance and closest-point queries against one object, batched.

The object surface is sampled densely (with face normals) into a KD-tree; the
signed distance of a query point is its offset along the nearest sample's normal
(point-to-plane), which is exact on flat patches and within r²/2R of the truth on
curved ones (r = sample spacing, R = curvature radius). Far from the surface the
Euclidean distance to the sample is used instead, so the value stays a distance.
Sign convention: positive outside, negative inside (metres).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from obman_gen.seeding import derive_rng


@dataclass
class ObjectField:
    """Distance field of a watertight object mesh (object frame, metres)."""

    mesh: trimesh.Trimesh
    samples: np.ndarray  # (S,3) surface points
    normals: np.ndarray  # (S,3) outward unit normals
    tree: cKDTree
    spacing: float  # mean sample spacing (m)
    center_mass: np.ndarray  # (3,)
    max_radius: float  # max distance from the centre of mass to a vertex (GraspIt's torque scale)
    collision_points: np.ndarray  # (C,3) sparse surface points for hand-hull penetration tests

    @classmethod
    def build(cls, mesh: trimesh.Trimesh, seed: int = 0, spacing: float = 0.0012,
              max_samples: int = 120_000, n_collision: int = 1500) -> "ObjectField":
        rng = derive_rng(seed, "object_field", int(len(mesh.faces)))
        n = int(np.clip(mesh.area / spacing**2, 2000, max_samples))
        # Even sampling (area-weighted) plus every vertex, so sharp corners are represented.
        pts, fidx = trimesh.sample.sample_surface_even(mesh, n, seed=int(rng.integers(2**31)))
        if len(pts) < n // 2:  # sample_surface_even can under-fill; top up uniformly
            extra, efidx = trimesh.sample.sample_surface(mesh, n - len(pts), seed=int(rng.integers(2**31)))
            pts, fidx = np.concatenate([pts, extra]), np.concatenate([fidx, efidx])
        normals = mesh.face_normals[fidx]
        pts = np.concatenate([pts, mesh.vertices])
        normals = np.concatenate([normals, mesh.vertex_normals])
        cm = np.asarray(mesh.center_mass if mesh.is_volume else mesh.centroid, dtype=np.float64)
        sel = rng.choice(len(pts), size=min(n_collision, len(pts)), replace=False)
        return cls(
            mesh=mesh, samples=pts, normals=normals, tree=cKDTree(pts),
            spacing=float(np.sqrt(mesh.area / len(pts))), center_mass=cm,
            max_radius=float(np.linalg.norm(mesh.vertices - cm, axis=1).max()),
            collision_points=pts[sel],
        )

    def query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Signed distance, closest surface point and outward normal for points (...,3).

        Returns:
            sd (...,) metres, positive outside; closest (...,3); normal (...,3).
        """
        shape = points.shape[:-1]
        p = points.reshape(-1, 3)
        dist, idx = self.tree.query(p, workers=1)
        q, n = self.samples[idx], self.normals[idx]
        offset = np.einsum("ij,ij->i", p - q, n)
        # Near the surface the plane offset is the accurate distance; farther out keep
        # the Euclidean distance but the sign of the offset.
        near = dist < 4.0 * self.spacing
        sd = np.where(near, offset, np.sign(offset) * dist)
        return sd.reshape(shape), q.reshape(shape + (3,)), n.reshape(shape + (3,))

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        return self.query(points)[0]
