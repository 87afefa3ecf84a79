"""Exact point-to-triangle-mesh queries: closest points, unsigned and signed distances, inside tests.

Arrays in, arrays out: points ``(P,3)``, vertices ``(V,3)`` (all float, metres, one frame) and
faces ``(F,3)`` (int vertex indices, counter-clockwise seen from outside); every function takes
them in that order, points first. Distances are exact Euclidean distances to the closest point of
the triangle surface (not to the vertices).

Sign convention (the one of the whole project): **negative inside**, positive outside. The sign of
:func:`signed_distance` comes from the closest feature's angle-weighted pseudonormal, which is exact
for a closed, consistently wound mesh; on an open one (MANO, open at the wrist) it is the side of
the nearest surface. :func:`inside` and :func:`inside_trimesh` are the ray-parity alternative, for
closed meshes of either winding; the grasp planner's penetration depth uses them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from obman_gen.spatial import ball_pairs

if TYPE_CHECKING:
    import trimesh

_PAIR_CHUNK = 1 << 20  # point–triangle pairs per vectorised block (memory bound: ~100 MB)

# Closest-feature regions of a triangle (a, b, c), as closest_point_weights returns them.
FACE, EDGE_BC, EDGE_AC, EDGE_AB, VERT_C, VERT_B, VERT_A = range(7)

#: Fixed, mutually non-parallel ray directions for the parity vote (unit length, deliberately not
#: aligned with axes or with each other's simple combinations, so that axis-aligned meshes and
#: voxel grids do not put rays through edges).
RAY_DIRECTIONS = np.array([
    [0.4395064455, 0.617598629942, 0.652231566745],
    [-0.7269531718, 0.1853930211, -0.6610472153],
    [0.2291805426, -0.8712352939, 0.4341232154],
    [-0.5511651420, -0.5039017560, 0.6650040750],
    [0.8307561750, -0.2349152400, -0.5046823150],
])
RAY_DIRECTIONS = RAY_DIRECTIONS / np.linalg.norm(RAY_DIRECTIONS, axis=1, keepdims=True)


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", x, y)


def closest_point_weights(p: np.ndarray, a: np.ndarray, b: np.ndarray,
                          c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weights (v, w), each (N,), of the closest point ``a + v (b − a) + w (c − a)`` of triangle
    (a_i, b_i, c_i) to point p_i (all (N,3)), and the (N,) region (FACE, EDGE_*, VERT_*) it lies in;
    Ericson, Real-Time Collision Detection 5.1.5: the Voronoi region of the point decides."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        s = va + vb + vc
        s = np.where(s != 0, s, 1.0)
        v, w = vb / s, vc / s  # inside the face
        e_bc, e_ac, e_ab = (d4 - d3) + (d5 - d6), d2 - d6, d1 - d3
        t_bc = (d4 - d3) / np.where(e_bc != 0, e_bc, 1.0)
        t_ac = d2 / np.where(e_ac != 0, e_ac, 1.0)
        t_ab = d1 / np.where(e_ab != 0, e_ab, 1.0)
    region = np.full(len(v), FACE, np.int8)
    # Later regions win: edges over the face, vertices over the edges (Ericson's tests, reversed).
    zero, one = np.zeros_like(v), np.ones_like(v)
    for code, on, vv, ww in ((EDGE_BC, (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), 1 - t_bc, t_bc),
                             (EDGE_AC, (vb <= 0) & (d2 >= 0) & (d6 <= 0), zero, t_ac),
                             (EDGE_AB, (vc <= 0) & (d1 >= 0) & (d3 <= 0), t_ab, zero),
                             (VERT_C, (d6 >= 0) & (d5 <= d6), zero, one),
                             (VERT_B, (d3 >= 0) & (d4 <= d3), one, zero),
                             (VERT_A, (d1 <= 0) & (d2 <= 0), zero, zero)):
        v, w = np.where(on, vv, v), np.where(on, ww, w)
        region[on] = code
    return v, w, region


def point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(N,) exact distance (m) of point p_i to triangle (a_i, b_i, c_i), all (N,3): the brute-force
    reference of :func:`closest_points`."""
    v, w, _ = closest_point_weights(p, a, b, c)
    return np.linalg.norm(p - a - (b - a) * v[:, None] - (c - a) * w[:, None], axis=1)


@dataclass(frozen=True)
class Closest:
    """Per query point: ``distance`` (P,) m, the closest ``face`` (P,) int64, the closest feature's
    ``region`` of that face (P,) int8 (FACE, EDGE_*, VERT_*) and the closest ``point`` (P,3) m."""

    distance: np.ndarray
    face: np.ndarray
    region: np.ndarray
    point: np.ndarray


class TriangleSearch:
    """The exact closest-point search against one triangle mesh, its per-mesh data built once.

    Pruning is conservative. The triangles around each point's nearest vertex are measured first:
    their closest distance bounds the answer from above. A triangle whose bounding ball (about its
    centroid) lies farther than that bound is skipped; every other one is measured exactly. The
    ball queries go by classes of triangle radius, so one large triangle (a cap's fan) does not
    widen every point's query.
    """

    def __init__(self, verts: np.ndarray, faces: np.ndarray):
        """``verts`` (V,3) float m, ``faces`` (F,3) int."""
        self.verts = np.asarray(verts, np.float64)
        self.faces = np.asarray(faces, np.int64)
        self.tri = self.verts[self.faces]  # (F,3,3)
        self.cen = self.tri.mean(axis=1)
        self.rad = np.linalg.norm(self.tri - self.cen[:, None], axis=2).max(axis=1)
        if not len(self.faces):
            return
        # Only referenced vertices: an isolated one has no ring to bound its points' distance.
        self.used = np.unique(self.faces)
        self.vtree = cKDTree(self.verts[self.used])
        # the one-ring of every vertex, CSR: ring_faces[ring_start[v]:ring_start[v + 1]]
        corner_vert = self.faces.reshape(-1)
        order = np.argsort(corner_vert, kind="stable")
        self.ring_faces = order // 3
        self.ring_start = np.searchsorted(corner_vert[order], np.arange(len(self.verts) + 1))
        # radius classes split at the 50th, 90th and 99th percentiles: the largest triangles on their own
        edges = np.unique(np.quantile(self.rad, [0.0, 0.5, 0.9, 0.99, 1.0]))
        cls = np.clip(np.searchsorted(edges, self.rad, side="left"), 1, len(edges) - 1)
        self.classes = []
        for k in np.unique(cls):
            members = np.flatnonzero(cls == k)
            self.classes.append((members, cKDTree(self.cen[members]), float(self.rad[members].max())))

    def _pairs_exact(self, points: np.ndarray, pi: np.ndarray, ti: np.ndarray,
                     best: tuple[np.ndarray, ...]) -> None:
        """Measure point–triangle pairs (pi, ti) exactly, in blocks, and keep each point's closest in
        ``best`` = (dist, triangle, region, closest point), updated in place. ``pi`` is non-decreasing."""
        dist, tri_of, region, closest = best
        tri = self.tri
        for s in range(0, len(pi), _PAIR_CHUNK):
            p_, t_ = pi[s:s + _PAIR_CHUNK], ti[s:s + _PAIR_CHUNK]
            a, b, c = tri[t_, 0], tri[t_, 1], tri[t_, 2]
            v, w, reg = closest_point_weights(points[p_], a, b, c)
            q = a + (b - a) * v[:, None] + (c - a) * w[:, None]
            d = np.linalg.norm(points[p_] - q, axis=1)
            starts = np.flatnonzero(np.r_[True, p_[1:] != p_[:-1]])  # p_ runs are contiguous
            seg_min = np.minimum.reduceat(d, starts)
            owner = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, len(p_)]))
            hit = np.flatnonzero(d == seg_min[owner])
            first = hit[np.r_[True, owner[hit][1:] != owner[hit][:-1]]]  # the first minimum of each run
            k = p_[first]
            better = d[first] < dist[k]  # a point's pairs may straddle blocks or calls
            k, first = k[better], first[better]
            dist[k], tri_of[k], region[k], closest[k] = d[first], t_[first], reg[first], q[first]

    def _ring_pass(self, points: np.ndarray) -> tuple[np.ndarray, ...]:
        """(dist, triangle, region, closest point) over each point's nearest vertex's one-ring."""
        n = len(points)
        best = (np.full(n, np.inf), np.zeros(n, np.int64), np.zeros(n, np.int8), np.zeros((n, 3)))
        if n == 0 or len(self.faces) == 0:
            return best
        nearest = self.used[self.vtree.query(points)[1]]
        lo, counts = self.ring_start[nearest], self.ring_start[nearest + 1] - self.ring_start[nearest]
        pi = np.repeat(np.arange(n), counts)
        within = np.arange(len(pi)) - np.repeat(np.cumsum(counts) - counts, counts)  # 0, 1, ... per point
        ti = self.ring_faces[np.repeat(lo, counts) + within]
        self._pairs_exact(points, pi, ti, best)
        return best

    def upper_bounds(self, points: np.ndarray) -> np.ndarray:
        """(P,) m: each point's distance to its nearest vertex's one-ring, at least its distance to the
        mesh (cheap: what :meth:`closest` starts from)."""
        return self._ring_pass(np.asarray(points, np.float64))[0]

    def closest(self, points: np.ndarray) -> Closest:
        """The exact closest point of the mesh to each of ``points`` (P,3), m."""
        points = np.asarray(points, np.float64)
        best = self._ring_pass(points)
        if len(points) and len(self.faces):
            upper = best[0]
            for members, tree, rmax in self.classes:
                pi, local = ball_pairs(tree, points, upper + rmax + 1e-9)
                ti = members[local]
                keep = np.linalg.norm(points[pi] - self.cen[ti], axis=1) <= upper[pi] + self.rad[ti] + 1e-9
                self._pairs_exact(points, pi[keep], ti[keep], best)
        return Closest(*best)


def closest_points(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> Closest:
    """The exact closest point of the mesh (verts (V,3), faces (F,3)) to each point (P,3), m."""
    return TriangleSearch(verts, faces).closest(points)


def unsigned_distance(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(P,) exact distance (m, ≥ 0) of each point (P,3) to the triangle mesh (verts (V,3), faces (F,3))."""
    return closest_points(points, verts, faces).distance


def max_unsigned_distance(points: np.ndarray, verts: np.ndarray, faces: np.ndarray, batch: int = 16) -> float:
    """``unsigned_distance(points, verts, faces).max()`` (m; 0.0 for no points) without measuring
    every point exactly: points go in decreasing order of their upper bound
    (:meth:`TriangleSearch.upper_bounds`); once the next bound is no larger than the largest exact
    distance so far, no remaining point can exceed it."""
    points = np.asarray(points, np.float64)
    if len(points) == 0:
        return 0.0
    search = TriangleSearch(verts, faces)
    ub = search.upper_bounds(points)
    order = np.argsort(-ub, kind="stable")
    best = 0.0
    for s in range(0, len(order), batch):
        idx = order[s:s + batch]
        if ub[idx[0]] <= best:
            break
        best = max(best, float(search.closest(points[idx]).distance.max()))
    return best


def _sq(x: np.ndarray) -> np.ndarray:
    """Squared norms of the rows (last axis, of length 3)."""
    return x[..., 0] * x[..., 0] + x[..., 1] * x[..., 1] + x[..., 2] * x[..., 2]


def _first_min(values: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Index of the first minimum of each contiguous run of ``values`` (the runs start at ``starts``)."""
    counts = np.diff(np.r_[starts, len(values)])
    hit = np.flatnonzero(values == np.repeat(np.minimum.reduceat(values, starts), counts))
    run = np.repeat(np.arange(len(starts)), counts)[hit]
    return hit[np.r_[True, run[1:] != run[:-1]]]


class TriangleBVH:
    """Exact closest points on one triangle mesh: :class:`~obman_gen.geometry.distance.TriangleSearch`'s
    contract (:meth:`closest` gives the same distances; where faces tie, it may name another of
    them), built for tens of thousands of query points spread through a volume, most of them
    centimetres from the surface.

    The triangles are sorted into a balanced binary tree of axis-aligned boxes (median splits of
    the centroids along the widest axis; leaves of at most ``leaf`` triangles). A query, for all
    points at once:

    1. bounds each point's distance from above by the triangle of its nearest centroid (KD-tree),
       measured exactly;
    2. descends the tree level by level, keeping the boxes nearer than that bound;
    3. in the leaves, bounds each triangle from below by its box in its own frame (normal, longest
       edge, their cross product), which is tight for the long thin triangles of revolved objects
       where a bounding ball is not; steps 2-3 run in float32 against a bound widened by float32's
       rounding;
    4. gives the survivors their exact distance as plane distance plus the in-plane distance to the
       triangle (cheap, no closest-feature bookkeeping), keeps those below the best so far, and
       measures them with :func:`~obman_gen.geometry.distance.closest_point_weights` in order,
       to get the closest point and its feature for the sign.

    A candidate is dropped once its distance is not below the best by a relative 1e-12, so the
    distance is exact to that and to rounding; ties go to the first found. Points go through in
    chunks, so that the temporaries stay small.
    """

    CHUNK = 4096  # points per pass: bounds the temporaries to a few MB
    ROUNDS = 3  # ordered rounds before the remaining candidates are measured together

    def __init__(self, verts: np.ndarray, faces: np.ndarray, leaf: int = 8):
        """``verts`` (V,3) float, ``faces`` (F,3) int, F >= 1; ``leaf`` >= 2 triangles per leaf."""
        self.verts = np.asarray(verts, np.float64)
        self.faces = np.asarray(faces, np.int64)
        if self.faces.ndim != 2 or self.faces.shape[1] != 3 or not len(self.faces):
            raise ValueError(f"faces must be (F,3) with F >= 1, got {self.faces.shape}")
        self.tri = tri = self.verts[self.faces]  # (F,3,3)
        n_faces = len(tri)
        cen = tri.mean(axis=1)
        self.centroids = cKDTree(cen)
        # The triangle's own frame: unit normal, unit longest edge, their cross product (zero
        # rows for a degenerate triangle, whose bound then only gets looser, never wrong).
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        normal = np.cross(b - a, c - a)
        length = np.linalg.norm(normal, axis=1, keepdims=True)
        normal = np.where(length > 0, normal / np.where(length > 0, length, 1.0), 0.0)
        edges = np.stack([b - a, c - b, a - c], axis=1)
        e1 = edges[np.arange(n_faces), np.argmax(np.linalg.norm(edges, axis=2), axis=1)]
        e1 = e1 / np.maximum(np.linalg.norm(e1, axis=1, keepdims=True), 1e-300)
        frame = np.stack([normal, e1, np.cross(normal, e1)], axis=1)  # (F,3,3) rows
        local = np.einsum("fkd,fjd->fkj", tri, frame)  # corners in the frame
        flo, fhi = local.min(axis=1), local.max(axis=1)
        # float64, per triangle: the frame, the plane's offset along the normal and the corners'
        # in-plane coordinates, for step 4. A sliver's frame is not quite orthonormal nor its corners
        # quite in its plane: it gets distance 0 there, so that only closest_point_weights judges it.
        self.frame, self.plane = frame, local[:, 0, 0]
        self.corners2d = np.ascontiguousarray(local[:, :, 1:])  # (F,3,2)
        size = np.linalg.norm(edges, axis=2).max(axis=1)
        self.rough = ((np.abs(local[:, :, 0] - local[:, :1, 0]).max(axis=1) > 1e-12 * size)
                      | (np.abs(_dot(normal, e1)) > 1e-12) | (length[:, 0] == 0))

        self.depth = depth = max(0, int(np.ceil(np.log2(n_faces / max(leaf, 2)))))
        order = np.arange(n_faces)
        starts, ends = np.array([0]), np.array([n_faces])
        lo, hi = tri.min(axis=1), tri.max(axis=1)
        self.boxes = []  # per level: (2**level, 2, 3) [centre, half extent], float32
        for level in range(depth + 1):
            blo, bhi = np.minimum.reduceat(lo[order], starts), np.maximum.reduceat(hi[order], starts)
            self.boxes.append(np.stack([(blo + bhi) / 2, (bhi - blo) / 2], axis=1).astype(np.float32))
            if level == depth:
                break
            run = np.repeat(np.arange(len(starts)), ends - starts)
            cc = cen[order]
            axis = np.argmax(np.maximum.reduceat(cc, starts) - np.minimum.reduceat(cc, starts), axis=1)
            order = order[np.lexsort((cc[np.arange(n_faces), axis[run]], run))]
            mid = starts + (ends - starts + 1) // 2
            starts, ends = np.stack([starts, mid], 1).reshape(-1), np.stack([mid, ends], 1).reshape(-1)
        assert (ends > starts).all()
        width = int((ends - starts).max())
        slot = starts[:, None] + np.arange(width)
        self.leaf_tri = order[np.minimum(slot, (ends - 1)[:, None])]  # (L,W)
        # Per leaf slot, contiguous by leaf, float32: the frame's rows, (L,3W,3) to project with one
        # matmul, and the box in that frame; a padding slot's box is empty (+inf, -inf).
        pad = (slot >= ends[:, None])[:, :, None]
        self.leaf_frame = np.ascontiguousarray(frame[self.leaf_tri].reshape(len(slot), -1, 3), np.float32)
        self.leaf_lo = np.where(pad, np.inf, flo[self.leaf_tri]).astype(np.float32)
        self.leaf_hi = np.where(pad, -np.inf, fhi[self.leaf_tri]).astype(np.float32)
        self.extent = float(np.abs(self.verts).max())

    def _measure(self, p: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact (distance, region, closest point) of points p (N,3) to triangles t (N,)."""
        tri = np.take(self.tri, t, axis=0)
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        v, w, region = closest_point_weights(p, a, b, c)
        q = a + (b - a) * v[:, None] + (c - a) * w[:, None]
        return np.sqrt(_sq(p - q)), region, q

    def _plane_distance_sq(self, p: np.ndarray, t: np.ndarray) -> np.ndarray:
        """(N,) squared distance of points p (N,3) to triangles t (N,), as the squared distance to the
        plane plus that of the in-plane projection to the triangle (2D: zero inside, else the nearest
        edge). Equal to the exact distance up to rounding; cheaper than the region bookkeeping of
        :func:`closest_point_weights`, which only the winners need."""
        local = np.matmul(np.take(self.frame, t, axis=0), p[:, :, None])[:, :, 0]
        h = local[:, 0] - np.take(self.plane, t)
        x, y = local[:, 1], local[:, 2]
        c = np.take(self.corners2d, t, axis=0)
        (ax, ay), (bx, by), (cx, cy) = c[:, 0].T, c[:, 1].T, c[:, 2].T
        orient = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        inside = np.ones(len(t), bool)
        edge = np.full(len(t), np.inf)
        for ux, uy, vx, vy in ((ax, ay, bx, by), (bx, by, cx, cy), (cx, cy, ax, ay)):
            ex, ey, wx, wy = vx - ux, vy - uy, x - ux, y - uy
            inside &= (ex * wy - ey * wx) * orient >= 0
            ee = ex * ex + ey * ey
            s = np.clip((wx * ex + wy * ey) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
            dx, dy = wx - s * ex, wy - s * ey
            edge = np.minimum(edge, dx * dx + dy * dy)
        return np.where(np.take(self.rough, t), 0.0, h * h + np.where(inside, 0.0, edge))

    def _chunk(self, p: np.ndarray) -> tuple[np.ndarray, ...]:
        n = len(p)
        face = self.centroids.query(p)[1].astype(np.int64)  # step 1
        dist, region, point = self._measure(p, face)
        # Boxes are tested in float32 (half the memory traffic), against the bound widened by the
        # float32 rounding of coordinates of this size.
        slack = 1e-5 * max(self.extent, float(np.abs(p).max()))
        loose = ((dist + slack) ** 2).astype(np.float32)
        p32 = p.astype(np.float32)
        # Step 2: the top levels densely, then each kept box's two children.
        top = min(3, self.depth)
        pi = np.repeat(np.arange(n), 2 ** top)
        node = np.tile(np.arange(2 ** top), n)
        box, q = np.take(self.boxes[top], node, axis=0), np.take(p32, pi, axis=0)
        keep = _sq(np.maximum(np.abs(q - box[:, 0]) - box[:, 1], 0)) < loose[pi]
        pi, node = pi[keep], node[keep]
        for level in range(top + 1, self.depth + 1):
            child = (2 * node)[:, None] + np.array([0, 1])
            box = np.take(self.boxes[level], child, axis=0)  # (M,2,2,3)
            q = np.take(p32, pi, axis=0)[:, None]
            i, j = np.nonzero(_sq(np.maximum(np.abs(q - box[:, :, 0]) - box[:, :, 1], 0)) < loose[pi][:, None])
            pi, node = pi[i], child[i, j]
        # Leaves (step 3): each triangle's box in its own frame.
        q = np.take(p32, pi, axis=0)
        local = np.matmul(np.take(self.leaf_frame, node, axis=0), q[:, :, None]).reshape(len(node), -1, 3)
        gap = (np.maximum(np.take(self.leaf_lo, node, axis=0) - local, 0)
               + np.maximum(local - np.take(self.leaf_hi, node, axis=0), 0))
        lower = _sq(gap)
        i, j = np.nonzero(lower < loose[pi][:, None])  # a padding slot's empty box never passes
        pi, ti = pi[i], self.leaf_tri[node[i], j]  # point-major
        # Step 4: the survivors' distances, then the exact measure of those that can still win.
        lower = self._plane_distance_sq(np.take(p, pi, axis=0), ti)
        keep = lower < np.take(dist, pi) ** 2 * (1 - 1e-12)
        pi, ti, lower = pi[keep], ti[keep], lower[keep]
        for r in range(self.ROUNDS + 1):
            if not len(pi):
                break
            starts = np.flatnonzero(np.r_[True, pi[1:] != pi[:-1]])
            sel = _first_min(lower, starts) if r < self.ROUNDS else np.arange(len(pi))
            k, t = pi[sel], ti[sel]
            d, reg, q = self._measure(np.take(p, k, axis=0), t)
            if r == self.ROUNDS:  # several per point: each point's first minimum
                best = _first_min(d, np.flatnonzero(np.r_[True, k[1:] != k[:-1]]))
                k, t, d, reg, q = k[best], t[best], d[best], reg[best], q[best]
            better = d < dist[k]
            k = k[better]
            dist[k], face[k], region[k], point[k] = d[better], t[better], reg[better], q[better]
            rest = np.ones(len(pi), bool)
            rest[sel] = False
            rest &= lower < np.take(dist, pi) ** 2 * (1 - 1e-12)
            pi, ti, lower = pi[rest], ti[rest], lower[rest]
        return dist, face, region, point

    def closest(self, points: np.ndarray) -> Closest:
        """The exact closest point of the mesh to each of ``points`` (P,3), in the mesh's units."""
        p = np.asarray(points, np.float64).reshape(-1, 3)
        parts = [self._chunk(p[s:s + self.CHUNK]) for s in range(0, len(p), self.CHUNK)]
        if not parts:
            return Closest(np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int8), np.zeros((0, 3)))
        return Closest(*(np.concatenate(x) for x in zip(*parts)))


def canonical_faces(closest: Closest, faces: np.ndarray) -> np.ndarray:
    """(P,) the lowest-numbered face among those sharing each point's closest feature.

    Where the closest point is an edge or a vertex, every face on it is equally near (a whole wedge
    of space outside a convex edge is), and which one a search reports depends on its order and
    on rounding. Per-face values looked up at the closest face (labels) need one answer: the
    closest face of a face-interior point, else the smallest index among the faces on that edge
    (``EDGE_*``) or around that vertex (``VERT_*``)."""
    faces = np.asarray(faces, np.int64)
    out = np.asarray(closest.face, np.int64).copy()
    corners = faces[out]  # (P,3) vertices of each reported face
    n_verts = int(faces.max()) + 1
    # the lowest face around each vertex, and on each edge (keyed by its sorted vertex pair)
    lowest_at_vertex = np.full(n_verts, len(faces), np.int64)
    np.minimum.at(lowest_at_vertex, faces.reshape(-1), np.repeat(np.arange(len(faces)), 3))
    edge_keys = np.sort(np.concatenate([faces[:, [1, 2]], faces[:, [2, 0]], faces[:, [0, 1]]]), axis=1)
    edge_ids = edge_keys[:, 0] * n_verts + edge_keys[:, 1]
    order = np.lexsort((np.tile(np.arange(len(faces)), 3), edge_ids))
    uniq, first = np.unique(edge_ids[order], return_index=True)
    lowest_on_edge = np.tile(np.arange(len(faces)), 3)[order][first]
    for code, (i, j) in ((EDGE_BC, (1, 2)), (EDGE_AC, (0, 2)), (EDGE_AB, (0, 1))):
        on = closest.region == code
        key = np.sort(corners[on][:, [i, j]], axis=1)
        out[on] = lowest_on_edge[np.searchsorted(uniq, key[:, 0] * n_verts + key[:, 1])]
    for code, k in ((VERT_A, 0), (VERT_B, 1), (VERT_C, 2)):
        on = closest.region == code
        out[on] = lowest_at_vertex[corners[on, k]]
    return out


def pseudonormals(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angle-weighted pseudonormals (Bærentzen & Aanæs 2005): unit face normals (F,3), the normals of
    each face's edges bc, ca, ab (F,3,3; the sum of the faces sharing the edge) and vertex normals (V,3)
    (incident face normals weighted by the corner angles). Not normalised: only signs are taken."""
    tri = verts[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    vn = np.zeros_like(verts)
    for k in range(3):
        e1, e2 = tri[:, (k + 1) % 3] - tri[:, k], tri[:, (k + 2) % 3] - tri[:, k]
        cosang = _dot(e1, e2) / np.maximum(np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1), 1e-300)
        np.add.at(vn, faces[:, k], fn * np.arccos(np.clip(cosang, -1, 1))[:, None])
    edges = np.sort(np.stack([faces[:, [1, 2]], faces[:, [2, 0]], faces[:, [0, 1]]], axis=1), axis=2)  # bc, ca, ab
    _, inv = np.unique(edges.reshape(-1, 2), axis=0, return_inverse=True)
    en = np.zeros((inv.max() + 1, 3))
    np.add.at(en, inv.reshape(-1), np.repeat(fn, 3, axis=0))
    return fn, en[inv.reshape(-1)].reshape(-1, 3, 3), vn


def signed_closest(points: np.ndarray, verts: np.ndarray, faces: np.ndarray,
                   search: "TriangleSearch | None" = None) -> tuple[np.ndarray, Closest]:
    """The signed distance (P,) m of each point (P,3) to the mesh (verts (V,3), faces (F,3)),
    **negative inside**, and its :class:`Closest` (face, region, point), from one query.

    The sign is that of (point − closest point) · the closest feature's angle-weighted pseudonormal,
    which is exact for closed, consistently wound (outward) meshes; on an open one (MANO's wrist)
    it is the side of the nearest surface. ``search``: a search already built on this mesh, reused
    across calls; anything with :meth:`TriangleSearch.closest`'s contract (exact closest points)
    will do. None builds a :class:`TriangleSearch`.
    """
    points, verts, faces = np.asarray(points, np.float64), np.asarray(verts, np.float64), np.asarray(faces, np.int64)
    c = (search if search is not None else TriangleSearch(verts, faces)).closest(points)
    t, reg = c.face, c.region
    fn, en, vn = pseudonormals(verts, faces)
    normal = fn[t].copy()
    for code, edge in ((EDGE_BC, 0), (EDGE_AC, 1), (EDGE_AB, 2)):
        on = reg == code
        normal[on] = en[t[on], edge]
    for code, corner in ((VERT_A, 0), (VERT_B, 1), (VERT_C, 2)):
        on = reg == code
        normal[on] = vn[faces[t[on], corner]]
    return np.where(_dot(points - c.point, normal) < 0, -c.distance, c.distance), c


def signed_distance(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(P,) exact distance (m) of each point (P,3) to the mesh surface (verts (V,3), faces (F,3)),
    **negative inside**, positive outside: :func:`signed_closest`'s distance."""
    return signed_closest(points, verts, faces)[0]


def winding_number(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(P,) generalised winding number of the mesh at each point: 1 inside, 0 outside a closed
    mesh whose faces wind counter-clockwise seen from outside (Van Oosterom–Strackee solid angles).
    O(P·F): a check of :func:`signed_distance`'s sign, not used by it."""
    points = np.asarray(points, np.float64)
    tri = np.asarray(verts, np.float64)[np.asarray(faces, np.int64)]
    T = [[tri[None, :, k, i] for i in range(3)] for k in range(3)]  # corner k, axis i: (1,F)
    out = np.empty(len(points))
    step = max(1, _PAIR_CHUNK // max(len(tri), 1))
    for s in range(0, len(points), step):
        p = points[s:s + step]
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = ([T[k][i] - p[:, i:i + 1] for i in range(3)] for k in range(3))
        la, lb, lc = np.sqrt(ax * ax + ay * ay + az * az), np.sqrt(bx * bx + by * by + bz * bz), \
            np.sqrt(cx * cx + cy * cy + cz * cz)
        det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
        den = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc + (ax * cx + ay * cy + az * cz) * lb
               + (bx * cx + by * cy + bz * cz) * la)
        out[s:s + step] = np.arctan2(det, den).sum(axis=1) / (2 * np.pi)
    return out


def inside_trimesh(points: np.ndarray, mesh: "trimesh.Trimesh", n_rays: int = 3) -> np.ndarray:
    """(P,) bool: which points (P,3) lie inside the closed mesh, by ray parity along ``n_rays`` (odd,
    at most 5) of :data:`RAY_DIRECTIONS`, majority vote.

    Each ray counts its crossings of the surface with the mesh's own (cached) ray intersector:
    Embree through ``embreex`` when installed, else trimesh's pure-numpy one. A single ray can be
    fooled when it grazes an edge or a vertex; the vote across non-parallel directions makes that
    negligible and, unlike ``trimesh.Trimesh.contains`` (which falls back to a random direction),
    the answer is deterministic. Points outside the mesh's bounding box are outside without a ray
    test. Valid for a closed mesh of either winding; points on the surface are undefined.
    """
    if n_rays < 1 or n_rays > len(RAY_DIRECTIONS) or n_rays % 2 == 0:
        raise ValueError(f"n_rays must be odd and in [1, {len(RAY_DIRECTIONS)}], got {n_rays}")
    out = np.zeros(len(points), dtype=bool)
    if len(points) == 0:
        return out
    lo, hi = mesh.bounds
    idx = np.flatnonzero(np.all((points >= lo) & (points <= hi), axis=1))
    if len(idx) == 0:
        return out
    q = points[idx]
    m = len(q)
    origins = np.tile(q, (n_rays, 1))
    dirs = np.repeat(RAY_DIRECTIONS[:n_rays], m, axis=0)
    _tri, ray = mesh.ray.intersects_id(origins, dirs, multiple_hits=True, max_hits=1000)
    hits = np.bincount(np.asarray(ray, dtype=np.int64), minlength=n_rays * m).reshape(n_rays, m)
    votes = (hits % 2 == 1).sum(axis=0)
    out[idx] = votes * 2 > n_rays
    return out


def inside(points: np.ndarray, verts: np.ndarray, faces: np.ndarray, n_rays: int = 3) -> np.ndarray:
    """(P,) bool: :func:`inside_trimesh` for a mesh given as arrays (verts (V,3), faces (F,3)),
    kept exactly as given (no merging or reordering). Needs trimesh (the grasps extra)."""
    import trimesh  # the planner's: the base install has no trimesh

    mesh = trimesh.Trimesh(vertices=verts, faces=faces, process=False, validate=False)
    return inside_trimesh(np.asarray(points, np.float64), mesh, n_rays)
