"""Mesh building blocks shared by the procedural object generators.

A :class:`Piece` is a closed triangle mesh with an OBJ-style UV stream (``vt`` and
per-corner ``ft``, so UV seams never split geometric vertices) and a part label
per face. Generators build pieces with :func:`loft` and
:func:`obman_gen.objects.procedural.revolve.revolve`, fuse overlapping pieces with
:func:`union` (manifold3d, which carries UVs and part labels through the boolean
as vertex properties) and may re-map UVs with :func:`box_uv`.

All coordinates are metres in the object frame (+y up unless a generator says
otherwise).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import manifold3d as m3d
import numpy as np


@dataclass
class Piece:
    """A closed, consistently wound triangle mesh with UVs and part labels.

    Attributes:
        vertices: (V,3) float64 positions, metres.
        faces: (F,3) int64 vertex indices, counter-clockwise seen from outside.
        vt: (T,2) float64 texture coordinates.
        ft: (F,3) int64 indices into ``vt`` per face corner.
        part: (F,) int64 part label per face.
    """

    vertices: np.ndarray
    faces: np.ndarray
    vt: np.ndarray
    ft: np.ndarray
    part: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64)
        self.vt = np.ascontiguousarray(self.vt, dtype=np.float64)
        self.ft = np.ascontiguousarray(self.ft, dtype=np.int64)
        if self.part is None:
            self.part = np.zeros(len(self.faces), dtype=np.int64)
        self.part = np.ascontiguousarray(np.broadcast_to(self.part, (len(self.faces),)), dtype=np.int64)

    def transformed(self, rotation: np.ndarray | None = None, translation=(0.0, 0.0, 0.0)) -> "Piece":
        """A copy with ``x -> R x + t`` applied (R must be a proper rotation)."""
        v = self.vertices if rotation is None else self.vertices @ np.asarray(rotation, dtype=np.float64).T
        return Piece(v + np.asarray(translation, dtype=np.float64), self.faces, self.vt, self.ft, self.part)

    def with_uv_rect(self, u0: float, v0: float, u1: float, v1: float) -> "Piece":
        """A copy whose UVs (assumed in [0,1]) are squeezed into the rectangle [u0,u1]x[v0,v1]."""
        vt = self.vt * [u1 - u0, v1 - v0] + [u0, v0]
        return Piece(self.vertices, self.faces, vt, self.ft, self.part)

    def signed_volume(self) -> float:
        return signed_volume(self.vertices, self.faces)

    def oriented(self) -> "Piece":
        """The same piece with faces flipped if its signed volume is negative (normals inward)."""
        if self.signed_volume() >= 0:
            return self
        return Piece(self.vertices, self.faces[:, ::-1], self.vt, self.ft[:, ::-1], self.part)


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume (m^3) of a closed mesh; positive when normals point outward."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)


def rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float64)


# --------------------------------------------------------------------------- loft


def loft(
    loops: np.ndarray,
    *,
    strip_part: int | np.ndarray = 0,
    cap_part: tuple[int, int] | None = None,
    v_coords: np.ndarray | None = None,
) -> Piece:
    """Closed solid through a sequence of closed loops, capped at both ends.

    Consecutive loops are joined by quad strips; the first and last loop are
    closed by triangle fans around their centroids, so each end loop must be
    star-shaped about its centroid (convex loops always are). Loops must not
    cross one another.

    Args:
        loops: (n,M,3) loop points, n >= 2 loops of M >= 3 points each, metres.
        strip_part: part label of each strip, int or (n-1,) ints.
        cap_part: part labels of the (start, end) caps; default: the adjacent strip's.
        v_coords: (n,) texture v per loop (default: normalised loop index).

    Returns:
        A :class:`Piece` with outward normals. UVs: u = point index / M around the
        loop (seam column duplicated), v = ``v_coords``; cap centres get u = 0.5.
    """
    loops = np.asarray(loops, dtype=np.float64)
    n, m, _ = loops.shape
    strip_part = np.broadcast_to(np.asarray(strip_part, dtype=np.int64), (n - 1,))
    if cap_part is None:
        cap_part = (int(strip_part[0]), int(strip_part[-1]))
    v_coords = np.linspace(0.0, 1.0, n) if v_coords is None else np.asarray(v_coords, dtype=np.float64)

    ring = np.arange(n * m).reshape(n, m)
    c0, c1 = n * m, n * m + 1
    verts = np.concatenate([loops.reshape(-1, 3), loops[0].mean(0)[None], loops[-1].mean(0)[None]])

    # UV grid with a duplicated seam column (index m == index 0 in geometry).
    uv_ring = np.arange(n * (m + 1)).reshape(n, m + 1)
    u = np.arange(m + 1) / m
    vt = np.concatenate([
        np.stack(np.meshgrid(u, v_coords), -1).reshape(-1, 2),
        [[0.5, v_coords[0]], [0.5, v_coords[-1]]],
    ])
    uc0, uc1 = n * (m + 1), n * (m + 1) + 1

    i, j = np.meshgrid(np.arange(n - 1), np.arange(m), indexing="ij")
    jn = (j + 1) % m
    a, b, c, d = ring[i, j], ring[i, jn], ring[i + 1, jn], ring[i + 1, j]
    ua, ub, uc, ud = uv_ring[i, j], uv_ring[i, j + 1], uv_ring[i + 1, j + 1], uv_ring[i + 1, j]
    strips = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    strips_t = np.concatenate([np.stack([ua, ub, uc], -1).reshape(-1, 3), np.stack([ua, uc, ud], -1).reshape(-1, 3)])
    sp = np.concatenate([np.repeat(strip_part, m), np.repeat(strip_part, m)])

    jj = np.arange(m)
    cap0 = np.stack([np.full(m, c0), ring[0, (jj + 1) % m], ring[0, jj]], -1)
    cap0_t = np.stack([np.full(m, uc0), uv_ring[0, jj + 1], uv_ring[0, jj]], -1)
    cap1 = np.stack([np.full(m, c1), ring[-1, jj], ring[-1, (jj + 1) % m]], -1)
    cap1_t = np.stack([np.full(m, uc1), uv_ring[-1, jj], uv_ring[-1, jj + 1]], -1)

    faces = np.concatenate([strips, cap0, cap1])
    ft = np.concatenate([strips_t, cap0_t, cap1_t])
    part = np.concatenate([sp, np.full(m, cap_part[0]), np.full(m, cap_part[1])])
    return Piece(verts, faces, vt, ft, part).oriented()


# --------------------------------------------------------------------------- 2-D loops


def rounded_rect_loop(half_w: float, half_h: float, radius: float, n_corner: int = 6, n_edge: int = 1,
                      min_radius: float = 0.0005) -> np.ndarray:
    """Counter-clockwise rounded rectangle outline centred at the origin.

    The point layout depends only on ``n_corner`` and ``n_edge``, so loops of
    different sizes correspond point-by-point (needed to loft or ring them).

    Args:
        half_w, half_h: half extents (metres); radius: corner radius, clipped to
            just under min(half_w, half_h).
        n_corner: points per quarter-circle corner (>= 2); n_edge: extra points
            per straight side (>= 0).

    Returns:
        (4 * (n_corner + n_edge), 2) points.
    """
    radius = float(np.clip(radius, min(min_radius, 0.5 * min(half_w, half_h)), 0.999 * min(half_w, half_h)))
    cx, cy = half_w - radius, half_h - radius
    out = []
    centres = [(cx, cy), (-cx, cy), (-cx, -cy), (cx, -cy)]
    for k, (x0, y0) in enumerate(centres):
        ang = np.linspace(0.0, np.pi / 2, n_corner) + k * np.pi / 2
        out.append(np.stack([x0 + radius * np.cos(ang), y0 + radius * np.sin(ang)], -1))
        # straight side from the end of this corner to the start of the next
        nxt = centres[(k + 1) % 4]
        a0 = (k + 1) * np.pi / 2
        p_end = out[-1][-1]
        p_next = np.array([nxt[0] + radius * np.cos(a0), nxt[1] + radius * np.sin(a0)])
        if n_edge:
            t = np.arange(1, n_edge + 1)[:, None] / (n_edge + 1)
            out.append(p_end + t * (p_next - p_end))
    return np.concatenate(out)


def rounded_polygon_loop(corners: np.ndarray, radius: float, n_corner: int = 4) -> np.ndarray:
    """Counter-clockwise convex polygon with rounded corners.

    Args:
        corners: (K,2) convex polygon corners, counter-clockwise, metres.
        radius: corner rounding radius (clipped so the arcs fit on the sides).
        n_corner: points per corner arc (>= 2).

    Returns:
        (K * n_corner, 2) points.
    """
    c = np.asarray(corners, dtype=np.float64)
    k = len(c)
    out = []
    for i in range(k):
        p_prev, p, p_next = c[i - 1], c[i], c[(i + 1) % k]
        d0, d1 = p - p_prev, p_next - p
        l0, l1 = np.linalg.norm(d0), np.linalg.norm(d1)
        d0, d1 = d0 / l0, d1 / l1
        turn = np.arccos(np.clip(np.dot(d0, d1), -1.0, 1.0))  # exterior angle
        cut_max = 0.45 * min(l0, l1)
        r = min(radius, cut_max / max(np.tan(turn / 2), 1e-9))
        cut = r * np.tan(turn / 2)
        n0 = np.array([-d0[1], d0[0]])  # inward normal of the incoming side (CCW polygon)
        centre = p - d0 * cut + n0 * r
        a0 = np.arctan2(-n0[1], -n0[0])
        a = np.linspace(a0, a0 + turn, n_corner)
        out.append(centre + r * np.stack([np.cos(a), np.sin(a)], -1))
    return np.concatenate(out)


def superellipse_loop(half_w: float, half_h: float, exponent: float, n: int) -> np.ndarray:
    """Counter-clockwise superellipse |x/a|^e + |y/b|^e = 1 with n points (e=2: ellipse, large e: box)."""
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    c, s = np.cos(t), np.sin(t)
    p = 2.0 / exponent
    return np.stack([half_w * np.sign(c) * np.abs(c) ** p, half_h * np.sign(s) * np.abs(s) ** p], -1)


def circle_loop(radius: float, n: int, phase: float | None = None) -> np.ndarray:
    """Counter-clockwise circle of n points. The default phase (half a step) keeps
    vertices off the axes through the centre, where the edges of symmetric
    features would meet them exactly and booleans would leave slivers."""
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False) + (np.pi / n if phase is None else phase)
    return radius * np.stack([np.cos(t), np.sin(t)], -1)


def rounded_edge_profile(height: float, radius_bottom: float, radius_top: float, n_round: int = 3,
                         chamfer: bool = False) -> list[tuple[float, float]]:
    """(z, inset) pairs for a slab of ``height`` whose bottom/top edges are rounded (or chamfered).

    ``inset`` is how far the outline is pulled in at that height: 0 on the
    straight side wall, the edge radius at the flat faces. z runs 0..height.
    """
    out: list[tuple[float, float]] = []

    def arc(r: float, bottom: bool) -> list[tuple[float, float]]:
        if r <= 1e-6:
            return [(0.0, 0.0)] if bottom else [(height, 0.0)]
        ang = np.linspace(0.0, np.pi / 2, n_round + 1)
        if chamfer:
            pts = [(r * (1 - t), r * t) for t in np.linspace(0, 1, 2)]  # (inset, dz from face)
        else:
            pts = [(r * (1 - np.sin(a)), r * (1 - np.cos(a))) for a in ang]
        # pts go from the flat face (inset=r, dz=0) to the wall (inset 0, dz=r)
        if bottom:
            return [(dz, inset) for inset, dz in pts]
        return [(height - dz, inset) for inset, dz in pts[::-1]]

    out += arc(radius_bottom, True)
    out += arc(radius_top, False)
    # drop coincident consecutive layers (e.g. zero-height straight wall)
    clean = [out[0]]
    for z, d in out[1:]:
        if abs(z - clean[-1][0]) > 1e-7 or abs(d - clean[-1][1]) > 1e-7:
            clean.append((z, d))
    return clean


# --------------------------------------------------------------------------- booleans


def _to_manifold(p: Piece) -> m3d.Manifold:
    """Manifold with properties (x, y, z, u, v, part); UV seams become merge pairs."""
    key = np.stack([p.faces.ravel(), p.ft.ravel(), np.repeat(p.part, 3)], 1)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    props = np.column_stack([p.vertices[uniq[:, 0]], p.vt[uniq[:, 1]], uniq[:, 2].astype(np.float64)])
    # uniq is sorted by vertex id, so the first row of each vertex is its canonical prop-vertex
    _, first, vinv = np.unique(uniq[:, 0], return_index=True, return_inverse=True)
    canon = first[vinv.reshape(-1)]
    dup = np.nonzero(canon != np.arange(len(uniq)))[0]
    mesh = m3d.Mesh64(
        vert_properties=np.ascontiguousarray(props),
        tri_verts=np.ascontiguousarray(inv.reshape(-1, 3).astype(np.uint64)),
        merge_from_vert=np.ascontiguousarray(dup.astype(np.uint64)),
        merge_to_vert=np.ascontiguousarray(canon[dup].astype(np.uint64)),
    )
    man = m3d.Manifold(mesh)
    if man.status() != m3d.Error.NoError:
        raise ValueError(f"piece is not a closed oriented 2-manifold: {man.status()}")
    return man


def _from_manifold(man: m3d.Manifold) -> Piece:
    mesh = man.to_mesh64()
    props = np.asarray(mesh.vert_properties, dtype=np.float64)
    tri = np.asarray(mesh.tri_verts, dtype=np.int64)
    rep = np.arange(len(props))
    mf = np.asarray(mesh.merge_from_vert, dtype=np.int64)
    if len(mf):
        rep[mf] = np.asarray(mesh.merge_to_vert, dtype=np.int64)
    used_rep, vid = np.unique(rep[tri.ravel()], return_inverse=True)
    faces = vid.reshape(-1, 3)
    used_t, tid = np.unique(tri.ravel(), return_inverse=True)
    part_corner = np.rint(props[tri, 5]).astype(np.int64)
    # a face keeps its input's label on all corners; majority vote guards interpolated seams
    part = np.where(part_corner[:, 1] == part_corner[:, 2], part_corner[:, 1], part_corner[:, 0])
    return Piece(props[used_rep, :3], faces, props[used_t, 3:5], tid.reshape(-1, 3), part)


#: booleans leave sliver triangles where input edges nearly meet: edges shorter than
#: ``SHORT_EDGE_TOL`` (m) are collapsed (surfaces move by less than it), then faces
#: flatter than ``SLIVER_HEIGHT`` (m, height over the longest edge; 1 um outlives
#: the 0.1 um rounding of a 7-decimal OBJ) get their long edge flipped. (manifold3d's own ``simplify`` would also merge the coplanar
#: screen/bezel faces of a slab and lose their part labels, so it is not used.)
SHORT_EDGE_TOL = 1e-5
SLIVER_HEIGHT = 1e-6


def union(pieces: list[Piece]) -> Piece:
    """Boolean union of overlapping closed pieces (manifold3d), keeping UVs and part labels."""
    if len(pieces) == 1:
        return pieces[0]
    man = m3d.Manifold.batch_boolean([_to_manifold(p) for p in pieces], m3d.OpType.Add)
    if man.status() != m3d.Error.NoError or man.is_empty():
        raise ValueError(f"union failed: {man.status()}")
    return clean_boolean_output(_from_manifold(man))


def clean_boolean_output(p: Piece) -> Piece:
    """Remove boolean slivers: collapse sub-``SHORT_EDGE_TOL`` edges, then flip flat caps."""
    return flip_slivers(collapse_short_edges(p, SHORT_EDGE_TOL), SLIVER_HEIGHT)


def collapse_short_edges(p: Piece, tol: float, max_rounds: int = 8) -> Piece:
    """Merge the endpoints of edges shorter than ``tol`` (metres), dropping the faces that vanish.

    Booleans leave needle triangles with a sub-micron edge where input edges
    nearly meet. Vertices move by less than ``tol``; UVs and part labels of the
    surviving faces are kept; collapses that would break manifoldness are skipped
    (the caller re-validates the result).
    """
    for _ in range(max_rounds):
        v, f = p.vertices, p.faces
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        e = np.unique(np.sort(e, axis=1), axis=0)
        short = e[np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1) < tol]
        if not len(short):
            return p
        nbr: dict[int, set[int]] = {}
        ends = np.unique(short)
        near = np.isin(e[:, 0], ends) | np.isin(e[:, 1], ends)  # 1-rings of the short edges' ends
        for a, b in e[near]:
            nbr.setdefault(int(a), set()).add(int(b))
            nbr.setdefault(int(b), set()).add(int(a))
        remap = np.arange(len(v))
        used = np.zeros(len(v), dtype=bool)
        for a, b in short:
            a, b = int(a), int(b)
            # link condition (exactly the two opposite vertices shared) keeps it manifold;
            # freezing the 1-rings keeps this round's collapses independent
            if used[a] or used[b] or len(nbr[a] & nbr[b]) != 2:
                continue
            remap[b] = a
            used[list(nbr[a] | nbr[b])] = True  # neighbours not in `nbr` are never keys
            used[a] = used[b] = True
        if np.all(remap == np.arange(len(v))):
            return p
        f2 = remap[f]
        keep = (f2[:, 0] != f2[:, 1]) & (f2[:, 1] != f2[:, 2]) & (f2[:, 0] != f2[:, 2])
        live, f3 = np.unique(f2[keep], return_inverse=True)
        p = Piece(v[live], f3.reshape(-1, 3), p.vt, p.ft[keep], p.part[keep])
    return p


def _heights(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Per-face height over the longest edge (m): ~0 for needles and caps alike."""
    tri = v[f]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    longest = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
    return area2 / np.maximum(longest, 1e-300)


def flip_slivers(p: Piece, min_height: float, max_rounds: int = 6) -> Piece:
    """Flip the longest edge of cap-shaped slivers (a vertex almost on the opposite edge).

    Booleans leave such triangles where an intersection curve bends by a hair;
    their edges are long, so collapsing short edges misses them. A flip is kept
    only if it makes both triangles taller and keeps their orientation. Faces
    keep the part label and corner UVs of the larger neighbour.
    """
    v = p.vertices
    f, ft, part = p.faces.copy(), p.ft.copy(), p.part.copy()
    for _ in range(max_rounds):
        h = _heights(v, f)
        bad = np.nonzero(h < min_height)[0]
        if not len(bad):
            break
        nv = np.int64(len(v))
        keys = (f * nv + np.roll(f, -1, axis=1)).ravel()  # directed edge (f[i,k] -> f[i,k+1]) at 3*i + k
        order = np.argsort(keys, kind="stable")
        sorted_keys = keys[order]
        added: set[tuple[int, int]] = set()  # edges made by this round's flips

        def find(a: int, b: int) -> int:
            """Flat index 3*i + k of the directed edge a -> b, or -1."""
            q = np.searchsorted(sorted_keys, a * nv + b)
            return int(order[q]) if q < len(keys) and sorted_keys[q] == a * nv + b else -1

        touched: set[int] = set()
        changed = False
        for i in bad[np.argsort(h[bad], kind="stable")]:
            if i in touched:
                continue
            tri = v[f[i]]
            k = int(np.argmax(np.linalg.norm(tri[[1, 2, 0]] - tri, axis=1)))  # edge k: corner k -> k+1
            a, b, c = int(f[i, k]), int(f[i, (k + 1) % 3]), int(f[i, (k + 2) % 3])
            flat = find(b, a)
            j, kj = flat // 3, flat % 3
            if flat < 0 or j in touched:
                continue
            d = int(f[j, (kj + 2) % 3])
            if c == d or find(c, d) >= 0 or find(d, c) >= 0 or (min(c, d), max(c, d)) in added:
                continue
            n_old = np.cross(v[f[j, 1]] - v[f[j, 0]], v[f[j, 2]] - v[f[j, 0]])
            new = np.array([[c, a, d], [d, b, c]])
            nn = np.cross(v[new[:, 1]] - v[new[:, 0]], v[new[:, 2]] - v[new[:, 0]])
            hn = _heights(v, new)
            if hn.min() <= h[i] or (nn @ n_old).min() <= 0:
                continue
            ti = {int(f[i, q]): int(ft[i, q]) for q in range(3)}
            tj = {int(f[j, q]): int(ft[j, q]) for q in range(3)}
            f[i], f[j] = new
            ft[i] = [ti[c], tj[a], tj[d]]
            ft[j] = [tj[d], tj[b], ti[c]]
            part[i] = part[j]
            touched.update((int(i), int(j)))
            added.add((min(c, d), max(c, d)))
            changed = True
        if not changed:
            break
    return Piece(v, f, p.vt, ft, part)


# --------------------------------------------------------------------------- UVs


#: For each box chart (axis, sign): (right axis, right sign, up axis, up sign), as seen
#: looking at that face from outside, so no chart is mirrored.
_BOX_VIEWS = {
    (2, +1): (0, +1, 1, +1), (2, -1): (0, -1, 1, +1),
    (0, +1): (2, -1, 1, +1), (0, -1): (2, +1, 1, +1),
    (1, +1): (0, +1, 2, -1), (1, -1): (0, +1, 2, +1),
}


def box_uv(vertices: np.ndarray, faces: np.ndarray, margin: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Box-projection UVs: each face goes to the chart of its dominant normal direction.

    Layout in [0,1]^2 at one texel density for all charts (metres -> uv by one
    scale): bottom row +z, -z, +x, -x (front, back, right, left), top row +y, -y
    (top, bottom), each chart the size of the bounding box seen from that side.

    Args:
        vertices: (V,3) metres; faces: (F,3).

    Returns:
        vt (T,2) in [0,1] and ft (F,3); a vertex gets one vt per chart it touches.
    """
    tri = vertices[faces]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    axis = np.argmax(np.abs(nrm), axis=1)
    sign = np.where(nrm[np.arange(len(faces)), axis] >= 0, 1, -1)
    lo, hi = vertices.min(0), vertices.max(0)
    ext = np.maximum(hi - lo, 1e-9)
    order = [(2, +1), (2, -1), (0, +1), (0, -1), (1, +1), (1, -1)]
    sizes = {c: (ext[_BOX_VIEWS[c][0]], ext[_BOX_VIEWS[c][2]]) for c in order}
    # shelf packing: two rows
    offsets, x, row_y, row_h = {}, 0.0, 0.0, 0.0
    rows = [order[:4], order[4:]]
    width = 0.0
    for row in rows:
        x = margin
        row_h = max(sizes[c][1] for c in row)
        for c in row:
            offsets[c] = (x, row_y + margin)
            x += sizes[c][0] + margin
        width = max(width, x)
        row_y += row_h + margin
    scale = 1.0 / max(width, row_y + margin)

    chart = np.array([order.index((int(a), int(s))) for a, s in zip(axis, sign)], dtype=np.int64)
    key = faces * 6 + chart[:, None]
    uniq, inv = np.unique(key.ravel(), return_inverse=True)
    vid, cid = uniq // 6, uniq % 6
    vt = np.zeros((len(uniq), 2))
    for k, c in enumerate(order):
        sel = cid == k
        if not sel.any():
            continue
        ra, rs, ua, us = _BOX_VIEWS[c]
        p = vertices[vid[sel]]
        ru = (p[:, ra] - lo[ra]) if rs > 0 else (hi[ra] - p[:, ra])
        uu = (p[:, ua] - lo[ua]) if us > 0 else (hi[ua] - p[:, ua])
        vt[sel, 0] = (offsets[c][0] + ru) * scale
        vt[sel, 1] = (offsets[c][1] + uu) * scale
    return np.clip(vt, 0.0, 1.0), inv.reshape(-1, 3)


# --------------------------------------------------------------------------- results


@dataclass
class Built:
    """What a category builder returns before centring/validation.

    Attributes:
        piece: the closed mesh (metres, object frame, not yet centred).
        params: sampled parameters (plain floats/ints/strs).
        material_hint: e.g. ``'glass'``, ``'plastic'``, ``'metal'``, ``'ceramic'``.
        part_names: name of each part label, indexed by label.
        uv: ``'keep'`` (the piece's own UVs) or ``'box'`` (replace by :func:`box_uv`).
    """

    piece: Piece
    params: dict
    material_hint: str
    part_names: list[str]
    uv: str = "keep"


def uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    """One float from U(lo, hi) as a plain Python float (JSON-friendly params)."""
    return float(rng.uniform(lo, hi))


def choice(rng: np.random.Generator, options: list[str], p: list[float] | None = None) -> str:
    """One option (a plain str), optionally weighted."""
    if p is not None:
        p = np.asarray(p, dtype=np.float64) / np.sum(p)
    return str(options[int(rng.choice(len(options), p=p))])
