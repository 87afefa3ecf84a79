"""Triangle meshes of implicit surfaces: marching cubes, decimation, adaptive remeshing, and the
helpers the embedded hand's and body's builders share.

Surfaces are the zero set of a field negative inside (metres). A mesh is vertices ``(V,3)`` float
(metres) and faces ``(F,3)`` int, counter-clockwise seen from outside. The pipeline:
:func:`iso_surface` (marching cubes on a sampled grid, the largest component, outward), then
:func:`decimate_closed` (quadric, to a face budget), then :func:`remesh` with every vertex
projected onto the zero set (:func:`project_onto`), then :func:`closed_genus0` to check the result.

Remeshing is Botsch & Kobbelt (2004) style: split long edges, collapse short ones, flip edges
toward valence 6, relax tangentially, project back onto the surface; "long" and "short" are
relative to a sizing field ``h(x)`` (target edge length, m), so the fingers can be finer than the
palm. Operations in one sweep act on disjoint neighbourhoods, so the adjacency computed at the
start of a sweep stays valid. The mesh stays a closed, consistently oriented 2-manifold throughout.

trimesh, scikit-image and fast_simplification are imported where used: they are the builders'
(``obman-gen hand --rebuild``), not the base install's.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Protocol

import numpy as np

if TYPE_CHECKING:
    import trimesh

Points = np.ndarray  # (N,3)


def edge_faces(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (E,2) (sorted pairs) and, per edge, its two faces (E,2)."""
    he = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    face_of = np.tile(np.arange(len(f)), 3)
    key = np.sort(he, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, face_of = key[order], face_of[order]
    # A closed manifold has every edge exactly twice.
    edges = key[0::2]
    if not np.array_equal(edges, key[1::2]):
        raise ValueError("mesh is not a closed 2-manifold")
    return edges, np.stack([face_of[0::2], face_of[1::2]], axis=1)


def _boundary_loops(f: np.ndarray) -> list[np.ndarray]:
    """The boundary loops of a consistently wound mesh, each (k,) vertex ids in the order of the
    faces' own half-edges (a face running a -> b along the boundary puts b after a)."""
    he = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = int(f.max()) + 1 if len(f) else 0
    key, rkey = he[:, 0] * n + he[:, 1], he[:, 1] * n + he[:, 0]
    if len(np.unique(key)) != len(key):
        raise ValueError("mesh is not consistently wound or not manifold: a directed edge is in two faces")
    boundary = he[~np.isin(key, rkey)]
    if len(np.unique(boundary[:, 0])) != len(boundary):
        raise ValueError("mesh boundary is pinched: a vertex starts two boundary edges")
    nxt = dict(zip(boundary[:, 0].tolist(), boundary[:, 1].tolist()))
    loops, seen = [], set()
    for start in sorted(nxt):  # deterministic: loops in order of their smallest vertex
        if start in seen:
            continue
        loop, v = [start], nxt[start]
        while v != start:
            if v not in nxt or v in seen or len(loop) > len(nxt):
                raise ValueError("mesh boundary does not close into loops")
            loop.append(v)
            v = nxt[v]
        seen.update(loop)
        loops.append(np.array(loop, np.int64))
    return loops


def seal_boundary(verts: Points, faces: np.ndarray) -> np.ndarray:
    """Faces (F + Σ(k − 2), 3) int64: ``faces`` followed by a fan of k − 2 triangles over each
    boundary loop of k vertices, with no new vertex, wound as the mesh is (so outward for an
    outward mesh). MANO's open wrist (1538 faces, one 16-vertex ring) becomes 1552 closed faces
    on the same 778 vertices, as gSDF's ``closed_fmano.npy``; a closed mesh comes back unchanged.

    ``verts`` (V,3) m only choose each fan's apex: the loop vertex whose fan's least-aligned
    triangle normal is best aligned with the loop's own (Newell) normal, so that a planar loop
    star-shaped from some vertex gets no folded triangle.
    """
    v, f = np.asarray(verts, np.float64), np.asarray(faces, np.int64)
    new = []
    for loop in _boundary_loops(f):
        k = len(loop)
        if k < 3:
            raise ValueError(f"boundary loop of {k} vertices cannot be sealed")
        p = v[loop]
        # The fan runs against the loop (apex, l[i+1], l[i]): its normals point along -newell.
        newell = np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)
        apexes = np.unique(np.linspace(0, k - 1, min(k, 64)).round().astype(np.int64))
        rolled = loop[(apexes[:, None] + np.arange(k)) % k]  # (A,k): each candidate apex first
        q = v[rolled]
        n = np.cross(q[:, 2:] - q[:, :1], q[:, 1:-1] - q[:, :1])  # (A,k-2,3)
        best = rolled[int(np.argmax((n @ -newell).min(axis=1)))]
        new.append(np.stack([np.full(k - 2, best[0]), best[2:], best[1:-1]], axis=1))
    return np.concatenate([f] + new) if new else f.copy()


def _vertex_faces(f: np.ndarray, n_v: int) -> list[list[int]]:
    out: list[list[int]] = [[] for _ in range(n_v)]
    for i, tri in enumerate(f):
        for v in tri:
            out[v].append(i)
    return out


def _normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-20)


def _opposite(tri: np.ndarray, a: int, b: int) -> int:
    return int(tri[(tri != a) & (tri != b)][0])


def _oriented(tri: np.ndarray, a: int, b: int) -> bool:
    """True if the face runs a -> b."""
    i = int(np.flatnonzero(tri == a)[0])
    return int(tri[(i + 1) % 3]) == b


def split_long_edges(v: Points, f: np.ndarray, h: Callable[[Points], np.ndarray]) -> tuple[Points, np.ndarray]:
    """Split every edge longer than 4/3 of the target length at its midpoint (repeated sweeps)."""
    for _ in range(8):
        edges, ef = edge_faces(f)
        length = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
        target = h(0.5 * (v[edges[:, 0]] + v[edges[:, 1]]))
        long = np.flatnonzero(length > 4.0 / 3.0 * target)
        if not len(long):
            break
        long = long[np.argsort(-length[long])]
        used = np.zeros(len(f), bool)
        chosen = []
        for e in long:
            if not (used[ef[e, 0]] or used[ef[e, 1]]):
                used[ef[e]] = True
                chosen.append(e)
        v, f = split_edges(v, f, edges, ef, chosen)
    return v, f


def split_to_count(v: Points, f: np.ndarray, n_vertices: int, h: Callable[[Points], np.ndarray]) -> tuple[Points, np.ndarray]:
    """Split the edges longest relative to ``h`` until the mesh has exactly ``n_vertices``.

    Each split adds one vertex (and two faces) to a closed mesh, so any count above
    the current one is reached exactly; splits in one sweep touch disjoint faces.
    """
    if n_vertices < len(v):
        raise ValueError(f"mesh already has {len(v)} vertices, more than {n_vertices}")
    while len(v) < n_vertices:
        edges, ef = edge_faces(f)
        ratio = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1) / h(0.5 * (v[edges[:, 0]] + v[edges[:, 1]]))
        order = np.argsort(-ratio, kind="stable")
        used = np.zeros(len(f), bool)
        chosen = []
        for e in order:
            if len(chosen) == n_vertices - len(v):
                break
            if not (used[ef[e, 0]] or used[ef[e, 1]]):
                used[ef[e]] = True
                chosen.append(e)
        v, f = split_edges(v, f, edges, ef, chosen)
    return v, f


def split_edges(v: Points, f: np.ndarray, edges: np.ndarray, ef: np.ndarray, chosen,
                at: np.ndarray | None = None) -> tuple[Points, np.ndarray]:
    """Split each chosen edge (their faces disjoint) into four faces, at its midpoint or at
    ``at[k]`` (the fraction of the way from ``edges[e, 0]`` to ``edges[e, 1]``)."""
    new_v, new_f = [v], []
    keep = np.ones(len(f), bool)
    n_v = len(v)
    for k, e in enumerate(chosen):
        t = 0.5 if at is None else float(at[k])
        p = (1.0 - t) * v[edges[e, 0]] + t * v[edges[e, 1]]
        f1, f2 = ef[e]
        a, b = edges[e]
        if not _oriented(f[f1], a, b):
            f1, f2 = f2, f1
        c, d = _opposite(f[f1], a, b), _opposite(f[f2], a, b)
        m = n_v
        n_v += 1
        new_v.append(p[None])
        keep[f1] = keep[f2] = False
        new_f += [(a, m, c), (m, b, c), (b, m, d), (m, a, d)]
    return np.concatenate(new_v), np.concatenate([f[keep], np.array(new_f, dtype=f.dtype).reshape(-1, 3)])


def collapse_short_edges(v: Points, f: np.ndarray, h: Callable[[Points], np.ndarray]) -> tuple[Points, np.ndarray]:
    """Collapse edges shorter than 4/5 of the target length into their midpoints (one sweep).

    A collapse is skipped if it breaks the link condition (would pinch the
    surface), leaves a vertex of valence < 4, creates an edge longer than 4/3
    of the target, or flips/tilts a surrounding face by more than ~60 degrees.
    """
    edges, ef = edge_faces(f)
    length = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    target = h(0.5 * (v[edges[:, 0]] + v[edges[:, 1]]))
    short = np.flatnonzero(length < 0.8 * target)
    if not len(short):
        return v, f
    short = short[np.argsort(length[short])]
    vf = _vertex_faces(f, len(v))
    nbr = [set(f[fs].ravel()) - {i} for i, fs in enumerate(vf)]
    fn = _normals(v, f)
    h_v = h(v)
    locked = np.zeros(len(v), bool)
    alive = np.ones(len(f), bool)
    v = v.copy()
    f = f.copy()
    remap = np.arange(len(v))
    for e in short:
        a, b = (int(x) for x in edges[e])
        if locked[a] or locked[b]:
            continue
        f1, f2 = ef[e]
        c, d = _opposite(f[f1], a, b), _opposite(f[f2], a, b)
        if nbr[a] & nbr[b] != {c, d}:
            continue  # link condition
        if len(nbr[c]) <= 4 or len(nbr[d]) <= 4:
            continue
        if len(nbr[a] | nbr[b]) - 2 < 4:
            continue
        m = 0.5 * (v[a] + v[b])
        ring = (nbr[a] | nbr[b]) - {a, b}
        ring_ids = np.fromiter(ring, dtype=np.int64)
        if np.any(np.linalg.norm(v[ring_ids] - m, axis=1) > 4.0 / 3.0 * np.minimum(h_v[ring_ids], target[e])):
            continue
        touched = [i for i in set(vf[a]) | set(vf[b]) if i not in (f1, f2)]
        tri = f[touched].copy()
        tri[(tri == a) | (tri == b)] = a
        pos = np.where((tri == a)[..., None], m, v[tri])
        n_new = np.cross(pos[:, 1] - pos[:, 0], pos[:, 2] - pos[:, 0])
        norm = np.linalg.norm(n_new, axis=1)
        if np.any(norm < 1e-14) or np.any(np.sum(n_new * fn[touched], axis=1) < 0.5 * norm):
            continue
        v[a] = m
        f[touched] = tri
        alive[f1] = alive[f2] = False
        remap[b] = a
        locked[list(ring | {a, b})] = True
    f = f[alive]
    used = np.zeros(len(v), bool)
    used[f.ravel()] = True
    new_id = np.cumsum(used) - 1
    return v[used], new_id[f]


def flip_edges(v: Points, f: np.ndarray) -> np.ndarray:
    """Flip edges that bring the four vertices involved closer to valence 6 (one sweep)."""
    edges, ef = edge_faces(f)
    val = np.bincount(edges.ravel(), minlength=len(v))
    fn = _normals(v, f)
    existing = set(map(tuple, edges.tolist()))
    used = np.zeros(len(f), bool)
    f = f.copy()
    for e in range(len(edges)):
        f1, f2 = ef[e]
        if used[f1] or used[f2]:
            continue
        a, b = (int(x) for x in edges[e])
        if not _oriented(f[f1], a, b):
            f1, f2 = f2, f1
        c, d = _opposite(f[f1], a, b), _opposite(f[f2], a, b)
        if (min(c, d), max(c, d)) in existing or val[a] <= 4 or val[b] <= 4:
            continue
        before = sum(abs(val[x] - 6) for x in (a, b, c, d))
        after = abs(val[a] - 7) + abs(val[b] - 7) + abs(val[c] - 5) + abs(val[d] - 5)
        if after >= before:
            continue
        if fn[f1] @ fn[f2] < 0.7:
            continue  # only flip across nearly flat edges: keeps the shape and avoids folds
        t1, t2 = np.array([c, d, b]), np.array([d, c, a])  # a->b->c and b->a->d become c->d->b, d->c->a
        n1 = np.cross(v[t1[1]] - v[t1[0]], v[t1[2]] - v[t1[0]])
        n2 = np.cross(v[t2[1]] - v[t2[0]], v[t2[2]] - v[t2[0]])
        ref = fn[f1] + fn[f2]
        if n1 @ ref <= 0.5 * np.linalg.norm(n1) * np.linalg.norm(ref) or \
           n2 @ ref <= 0.5 * np.linalg.norm(n2) * np.linalg.norm(ref):
            continue
        f[f1], f[f2] = t1, t2
        used[f1] = used[f2] = True
        existing.discard((a, b))
        existing.add((min(c, d), max(c, d)))
        val[a] -= 1
        val[b] -= 1
        val[c] += 1
        val[d] += 1
    return f


def relax(v: Points, f: np.ndarray, normal: Callable[[Points], np.ndarray], step: float = 0.5) -> Points:
    """Move each vertex toward the area-weighted centroid of its one-ring, within its tangent plane."""
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    cen = tri.mean(axis=1)
    acc = np.zeros_like(v)
    wsum = np.zeros(len(v))
    for k in range(3):
        np.add.at(acc, f[:, k], area[:, None] * cen)
        np.add.at(wsum, f[:, k], area)
    target = acc / wsum[:, None]
    n = normal(v)
    delta = target - v
    delta -= np.sum(delta * n, axis=1, keepdims=True) * n
    new = v + step * delta
    # Undo moves that would flip a face.
    n_old = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    t2 = new[f]
    n_new = np.cross(t2[:, 1] - t2[:, 0], t2[:, 2] - t2[:, 0])
    bad = np.sum(n_old * n_new, axis=1) <= 0.3 * np.linalg.norm(n_old, axis=1) * np.linalg.norm(n_new, axis=1)
    new[np.unique(f[bad])] = v[np.unique(f[bad])]
    return new


def remesh(v: Points, f: np.ndarray, h: Callable[[Points], np.ndarray], project: Callable[[Points], Points],
           normal: Callable[[Points], np.ndarray], iters: int = 8, relax_steps: int = 2,
           flip_every: int = 1) -> tuple[Points, np.ndarray]:
    """Remesh (v, f) toward edge lengths ``h(x)`` with vertices on the surface ``project`` maps onto.

    Each sweep splits long edges, collapses short ones, flips edges (on every ``flip_every``-th
    sweep and the last: at a body's face count the flips' per-edge Python loop dominates) and
    relaxes ``relax_steps`` times, projecting back after each step.

    Args:
        h: target edge length at points (N,3) -> (N,) metres.
        project: points (N,3) -> nearby points on the surface.
        normal: points (N,3) -> unit outward normals (N,3).
    """
    v = project(v)
    for it in range(iters):
        v, f = split_long_edges(v, f, h)
        v = project(v)
        v, f = collapse_short_edges(v, f, h)
        if it % flip_every == 0 or it == iters - 1:
            f = flip_edges(v, f)
        for _ in range(relax_steps):
            v = project(relax(v, f, normal))
    return v, f


class ImplicitSurface(Protocol):
    """A field negative inside, positive outside (m), whose zero set is the surface."""

    def value_and_gradient(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N,) values and (N,3) gradients at points (N,3)."""


def unit_rows(x: np.ndarray) -> np.ndarray:
    """(N,3) rows scaled to unit length (zero rows stay zero)."""
    return x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-20)


def project_onto(field: ImplicitSurface, v: Points, iters: int = 3) -> Points:
    """(N,3) points moved onto the field's zero set by ``iters`` Newton steps along the gradient."""
    for _ in range(iters):
        d, g = field.value_and_gradient(v)
        v = v - (d / np.maximum(np.sum(g * g, axis=1), 1e-12))[:, None] * g
    return v


def iso_surface(values: np.ndarray, origin: np.ndarray, spacing: float) -> "trimesh.Trimesh":
    """The zero level set of a field sampled on a grid (node (i,j,k) at ``origin + spacing * (i,j,k)``,
    m; values negative inside), by marching cubes: its largest connected component, oriented outward."""
    import trimesh
    from skimage.measure import marching_cubes

    verts, faces, _, _ = marching_cubes(values, level=0.0, spacing=(spacing,) * 3)
    mesh = trimesh.Trimesh(verts + origin, faces, process=True)
    mesh = max(mesh.split(only_watertight=False), key=lambda m: len(m.faces))
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def closed_genus0(v: Points, f: np.ndarray) -> "trimesh.Trimesh | None":
    """The mesh (merged, unreferenced vertices dropped) if it is a closed, consistently wound,
    single-component 2-manifold of genus 0; else None."""
    import trimesh

    mesh = trimesh.Trimesh(v, f, process=True)
    mesh.remove_unreferenced_vertices()
    ok = (mesh.is_watertight and mesh.is_winding_consistent and mesh.euler_number == 2
          and len(mesh.split(only_watertight=False)) == 1)
    return mesh if ok else None


def decimate_closed(mesh: "trimesh.Trimesh", target_faces: int) -> "trimesh.Trimesh":
    """Quadric decimation of a closed genus-0 mesh to about ``target_faces``.

    Quadric collapses now and then leave a folded pair of faces; the next nearby
    target count is tried until the result is a clean closed manifold.
    """
    import fast_simplification

    for attempt in range(40):
        target = target_faces + (attempt + 1) // 2 * (2 if attempt % 2 else -2)
        v, f = fast_simplification.simplify(mesh.vertices, mesh.faces, target_count=target)
        clean = closed_genus0(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64))
        if clean is not None:
            return clean
    raise RuntimeError("quadric decimation kept producing a non-manifold mesh")


def project_polyline(v: Points, pts: np.ndarray, arc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (V,) m of points ``v`` (V,3) to the polyline through ``pts`` (K,3), and the arc length
    (V,) of the closest point, interpolated from the nodes' ``arc`` (K,) (the first closest segment wins)."""
    best_d = np.full(len(v), np.inf)
    best_s = np.zeros(len(v))
    for k in range(len(pts) - 1):
        a, b = pts[k], pts[k + 1]
        ab = b - a
        t = np.clip((v - a) @ ab / (ab @ ab), 0.0, 1.0)
        d = np.linalg.norm(v - (a + t[:, None] * ab), axis=1)
        better = d < best_d
        best_d = np.where(better, d, best_d)
        best_s = np.where(better, arc[k] + t * (arc[k + 1] - arc[k]), best_s)
    return best_d, best_s
