"""Mesh validation and repair: turn an arbitrary triangle mesh into a closed solid.

The grasp planner needs watertight, consistently wound, single-body meshes
(inside tests by ray parity, volumes, centres of mass). ShapeNetCore.v2 meshes
are often open, multi-part or broken, so every object goes through
:func:`repair_mesh`:

1. reject what cannot be fixed (unreadable, empty, NaN/inf, zero extent,
   too few faces) with a reason;
2. clean: merge duplicate vertices, drop degenerate and duplicate faces;
3. fill small holes (boundary loops of a few edges) with centroid fans;
4. closed but several bodies → boolean union (manifold3d); every body is kept
   (a multi-part object is one object), only zero-volume debris is dropped;
5. still open → robust voxel remesh (surface voxels at ~1/100 of the extent,
   flood-fill the outside, marching cubes, Taubin smoothing, quadric
   decimation to a face budget), ``repair='voxel_remesh'``;
6. final checks: watertight, winding consistent, positive volume, at least one body.

Repair never changes the object silently: the result's extents are compared with the
cleaned input's and its volume with the closed input's (after the union, whose only
change is the overlaps); a change above :data:`MAX_VOLUME_CHANGE` or
:data:`MAX_EXTENT_CHANGE` is a warning in ``report.warnings`` (recorded in the
manifest and counted in the build summary), or a rejection when ``strict``.

UVs survive steps 2–3 (tracked per face corner); a union or remesh drops them.
All steps are deterministic. Units are whatever the input uses (metres or
ShapeNet's unit-diagonal frame); thresholds are relative to the extent.
"""
from __future__ import annotations

import os
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import trimesh
import scipy.sparse as sp
from scipy import ndimage
from scipy.sparse import csgraph

#: Bumped when repair results change, so cached repaired meshes are rebuilt.
REPAIR_VERSION = 3  # 2: every body kept, volume/extent changes reported; 3: face budget
#: Relative volume change of a repair above which it is reported (or rejected when strict).
MAX_VOLUME_CHANGE = 0.01
#: Relative change of any bounding-box extent above which it is reported (or rejected).
MAX_EXTENT_CHANGE = 0.02
#: A closed triangle mesh needs at least 4 faces (a tetrahedron).
MIN_FACES = 4
#: Default face budget of a voxel-remeshed object.
FACE_BUDGET = 5000
#: Voxels along the largest extent for the remesh (pitch = extent / this).
VOXEL_DIVISIONS = 100
#: Meshes with more faces are simplified (quadric) to this many before anything else: a grasp
#: and a 256 px render need far fewer, and a 10M-face scan would cost minutes and gigabytes.
MAX_INPUT_FACES = 200_000


class MeshLoadError(RuntimeError):
    """A mesh file that cannot be read as a triangle mesh; ``reason`` says why."""

    def __init__(self, path: str | os.PathLike, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{path}: {reason}")


@dataclass
class ValidationReport:
    """What validation found and what repair did.

    ``ok`` means the mesh is a usable solid: well formed, watertight,
    consistently wound, positive volume (one or several bodies). ``reason`` is set when the
    mesh is rejected (a defect repair cannot fix, or a failed repair).
    """

    ok: bool = False
    reason: str | None = None
    n_vertices: int = 0
    n_faces: int = 0
    watertight: bool = False
    winding_consistent: bool = False
    volume: float = 0.0
    n_bodies: int = 0
    extents: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: 'none' | 'cleaned' | 'filled_holes' | 'union' | 'voxel_remesh'
    repair: str = "none"
    #: Human-readable notes of every change, in order.
    steps: list[str] = field(default_factory=list)
    dropped_components: int = 0
    uv_kept: bool = False
    #: repairs that changed the object beyond MAX_VOLUME_CHANGE / MAX_EXTENT_CHANGE
    warnings: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


# ----------------------------------------------------------------------------- loading


class _ModelFolderResolver(trimesh.resolvers.FilePathResolver):
    """Resolves assets beside the mesh and one folder up.

    ShapeNetCore.v2's ``models/model_normalized.mtl`` names its textures
    ``../images/…``, which trimesh ≥ 4.x refuses by default (the textures would
    be silently dropped); allow the model folder, nothing further.
    """

    def __init__(self, source: str):
        super().__init__(source, allow_anywhere=True)
        self._root = Path(self.parent).resolve().parent

    def absolute(self, name: str) -> Path:
        path = super().absolute(name)
        if not path.is_relative_to(self._root):
            raise ValueError(f"asset {name!r} lies outside the model folder {self._root}")
        return path


def load_mesh(path: str | os.PathLike) -> trimesh.Trimesh:
    """Read any mesh file trimesh understands as one triangle mesh.

    Scenes are concatenated (``force='mesh'``; textured parts are packed into
    one atlas by trimesh). Loaded with ``process=False`` so that NaN vertices
    are seen by :func:`validate_mesh` instead of being silently dropped;
    :func:`repair_mesh` does the processing. Raises :class:`MeshLoadError`.
    """
    path = Path(path)
    if not path.is_file():
        raise MeshLoadError(path, "file not found")
    if path.stat().st_size == 0:
        raise MeshLoadError(path, "empty file (0 bytes)")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # missing textures etc. are not fatal
            mesh = trimesh.load(str(path), force="mesh", process=False, resolver=_ModelFolderResolver(str(path)))
    except Exception as exc:  # trimesh raises many types on bad input
        raise MeshLoadError(path, f"unreadable file ({type(exc).__name__}: {exc})") from exc
    if not isinstance(mesh, trimesh.Trimesh):
        raise MeshLoadError(path, f"not a triangle mesh (loaded a {type(mesh).__name__})")
    return mesh


# ----------------------------------------------------------------------------- validation


def _fatal_reason(vertices: np.ndarray, faces: np.ndarray, min_faces: int) -> str | None:
    """The defect that makes a mesh unrepairable, or None."""
    if len(vertices) == 0:
        return "empty mesh (no vertices)"
    if len(faces) == 0:
        return "empty mesh (no faces)"
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        return f"NaN/inf vertex coordinates ({int(bad.sum())} of {len(vertices)} vertices)"
    if faces.min() < 0 or faces.max() >= len(vertices):
        return "face indices out of range"
    used = vertices[np.unique(faces)]
    extent = float(np.ptp(used, axis=0).max())
    if extent <= 1e-9:
        return "zero extent (all vertices at one point)"
    if len(faces) < min_faces:
        return f"too few faces ({len(faces)} < {min_faces})"
    # Flat meshes (all vertices in one plane, any orientation) have no volume.
    sv = np.linalg.svd(used - used.mean(axis=0), compute_uv=False)
    if sv[-1] <= 1e-6 * sv[0]:
        return "zero extent along one direction (all vertices in a plane)"
    return None


def _bodies(mesh: trimesh.Trimesh) -> np.ndarray:
    """(F,) int label of the face-connected body each face belongs to."""
    return trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(mesh.faces))


def validate_mesh(mesh: trimesh.Trimesh, min_faces: int = MIN_FACES) -> ValidationReport:
    """Check a mesh without changing it (see :class:`ValidationReport`)."""
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
    rep = ValidationReport(n_vertices=len(vertices), n_faces=len(faces))
    rep.reason = _fatal_reason(vertices, faces, min_faces)
    if rep.reason is not None:
        return rep
    rep.extents = tuple(float(x) for x in mesh.extents)
    rep.watertight = bool(mesh.is_watertight)
    rep.winding_consistent = bool(mesh.is_winding_consistent)
    rep.n_bodies = int(_bodies(mesh).max() + 1)
    if rep.watertight and rep.winding_consistent:
        rep.volume = float(mesh.volume)
    rep.ok = rep.watertight and rep.winding_consistent and rep.volume > 0 and rep.n_bodies >= 1
    return rep


# ----------------------------------------------------------------------------- cleaning (UV-preserving)


class _CornerUV:
    """Per-face-corner UVs (F,3,2) kept in step with face edits, or None."""

    def __init__(self, mesh: trimesh.Trimesh):
        uv = getattr(mesh.visual, "uv", None)
        self.uv = None
        if uv is not None and len(uv) == len(mesh.vertices) and np.isfinite(uv).all():
            self.uv = np.asarray(uv, dtype=np.float64)[mesh.faces]

    def mask(self, keep: np.ndarray) -> None:
        if self.uv is not None:
            self.uv = self.uv[keep]

    def permute(self, old_faces: np.ndarray, new_faces: np.ndarray) -> None:
        """Follow a corner reordering (face flips) between two same-length face arrays."""
        if self.uv is None:
            return
        perm = np.argmax(new_faces[:, :, None] == old_faces[:, None, :], axis=2)  # (F,3)
        self.uv = np.take_along_axis(self.uv, perm[:, :, None], axis=1)

    def extend(self, faces: np.ndarray, new_faces: np.ndarray, n_vertices: int) -> None:
        """UVs for appended faces: each corner takes a UV its vertex already has."""
        if self.uv is None or len(new_faces) == 0:
            return
        vert_uv = np.zeros((n_vertices, 2))
        vert_uv[faces.ravel()] = self.uv.reshape(-1, 2)
        self.uv = np.concatenate([self.uv, vert_uv[new_faces]], axis=0)

    def vt_ft(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(T,2) unique texture coordinates and (F,3) indices into them (OBJ's vt/ft)."""
        if self.uv is None:
            return None
        vt, inverse = np.unique(self.uv.reshape(-1, 2), axis=0, return_inverse=True)
        return vt, inverse.reshape(-1, 3).astype(np.int64)


def _clean(mesh: trimesh.Trimesh, uv: _CornerUV, steps: list[str]) -> trimesh.Trimesh:
    """Merge duplicate vertices, drop degenerate/duplicate faces and unused vertices."""
    n_v = len(mesh.vertices)
    # Positions only: UV seams must not split a watertight surface (UVs live in `uv`).
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    # Merge within 1e-6 of the extent: exporters (ShapeNet's writes 6 decimals) leave
    # near-coincident copies that would otherwise show up as cracks.
    extent = float(np.ptp(mesh.vertices[np.unique(mesh.faces)], axis=0).max())
    digits = max(0, int(np.floor(-np.log10(extent * 1e-6))))
    closed = _is_closed(mesh)
    before = mesh.copy()
    mesh.merge_vertices(merge_tex=True, merge_norm=True, digits_vertex=digits)
    if closed and not _is_closed(mesh):
        # merging near-coincident vertices pinched a closed surface (two bodies touching at
        # a point, a thin gap): keep it as given rather than remesh it
        mesh = before
        steps.append("kept near-coincident vertices apart (merging them opened the closed surface)")
    elif len(mesh.vertices) < n_v:
        steps.append(f"merged or removed {n_v - len(mesh.vertices)} duplicate/unused vertices")
    keep = mesh.nondegenerate_faces()
    if not keep.all():
        steps.append(f"removed {int((~keep).sum())} degenerate faces")
        mesh.update_faces(keep)
        uv.mask(keep)
    keep = np.asarray(mesh.unique_faces(), dtype=bool)  # (F,) first copy of each face
    if not keep.all():
        steps.append(f"removed {int((~keep).sum())} duplicate faces")
        mesh.update_faces(keep)
        uv.mask(keep)
    mesh.remove_unreferenced_vertices()
    return mesh


def _fill_small_holes(mesh: trimesh.Trimesh, uv: _CornerUV, max_loop_edges: int, max_loop_size: float) -> int:
    """Close simple boundary loops of ≤ ``max_loop_edges`` edges and diameter ≤ ``max_loop_size``.

    Loops of 3–4 edges are closed whatever their size. Each loop gets a
    centroid vertex fanned to its edges; the new faces take the reverse
    direction of each boundary half-edge, so winding stays consistent.
    Returns the number of holes filled. Modifies ``mesh`` in place.
    """
    faces = mesh.faces
    edges = mesh.edges  # (3F,2) directed half-edges as they appear in faces
    groups = trimesh.grouping.group_rows(np.sort(edges, axis=1), require_count=1)
    if len(groups) == 0:
        return 0
    boundary = edges[groups]  # directed boundary half-edges (a→b inside a face)
    # Loops = connected components of the boundary graph; only simple cycles
    # (every vertex of degree 2) are safe to fan.
    verts, inv = np.unique(boundary, return_inverse=True)
    inv = inv.reshape(-1, 2)
    n = len(verts)
    degree = np.bincount(inv.ravel(), minlength=n)
    adj = sp.coo_matrix((np.ones(len(inv)), (inv[:, 0], inv[:, 1])), shape=(n, n))
    n_comp, labels = csgraph.connected_components(adj, directed=False)
    edge_comp = labels[inv[:, 0]]
    new_vertices, new_faces = [], []
    next_index = len(mesh.vertices)
    for comp in range(n_comp):
        sel = edge_comp == comp
        loop = boundary[sel]
        loop_verts = verts[labels == comp]
        if len(loop) > max_loop_edges or (degree[labels == comp] != 2).any() or len(loop) < 3:
            continue
        pts = mesh.vertices[loop_verts]
        # triangles and quads are always closed (as trimesh.repair.fill_holes does);
        # larger loops only when small, so a bowl's rim is never capped
        if len(loop) > 4 and np.ptp(pts, axis=0).max() > max_loop_size:
            continue
        centre = next_index
        next_index += 1
        new_vertices.append(pts.mean(axis=0))
        new_faces.append(np.column_stack([loop[:, 1], loop[:, 0], np.full(len(loop), centre)]))
    if not new_faces:
        return 0
    added = np.concatenate(new_faces).astype(np.int64)
    # UVs of new corners; centroid vertices borrow a loop vertex's UV (small holes, small error).
    old_faces = np.asarray(faces)
    n_old_v = len(mesh.vertices)
    vertices = np.vstack([mesh.vertices, np.asarray(new_vertices)])
    if uv.uv is not None:
        centre_src = {}
        for f in added:
            centre_src.setdefault(int(f[2]), int(f[0]))
        uv_faces = added.copy()
        uv_faces[:, 2] = [centre_src[int(c)] for c in added[:, 2]]
        uv.extend(old_faces, uv_faces, n_old_v)
    mesh.vertices = vertices
    mesh.faces = np.vstack([old_faces, added])
    return len(new_faces)


def _fix_normals(mesh: trimesh.Trimesh, uv: _CornerUV) -> int:
    """Consistent winding, outward normals; corner UVs follow face flips. Returns faces flipped."""
    before = mesh.faces.copy()
    trimesh.repair.fix_normals(mesh, multibody=True)
    flipped = int((before != mesh.faces).any(axis=1).sum())
    if flipped:
        uv.permute(before, mesh.faces)
    return flipped


def _drop_debris(mesh: trimesh.Trimesh, uv: _CornerUV, min_fraction: float = 1e-6) -> tuple[trimesh.Trimesh, int]:
    """Drop bodies with (near-)zero volume (flat slivers, open scraps); every solid body stays.

    A body is debris when its |volume| is below ``min_fraction`` of the total (open bodies
    count by area x 1e-6 of the extent, i.e. as nothing). Returns (mesh, bodies dropped).
    """
    labels = _bodies(mesh)
    n = int(labels.max() + 1)
    if n == 1:
        return mesh, 0
    size = np.zeros(n)
    with np.errstate(invalid="ignore", divide="ignore"):  # zero-volume slivers
        for b in range(n):
            sub = trimesh.Trimesh(mesh.vertices, mesh.faces[labels == b], process=False)
            size[b] = abs(sub.volume) if sub.is_watertight else 0.0
    solid = size > min_fraction * max(size.sum(), 1e-300)
    if solid.all() or not solid.any():
        return mesh, 0
    keep = solid[labels]
    mesh.update_faces(keep)
    uv.mask(keep)
    mesh.remove_unreferenced_vertices()
    return mesh, int((~solid).sum())


def _cap_faces(mesh: trimesh.Trimesh, max_faces: int, steps: list[str]) -> tuple[trimesh.Trimesh, list[str]]:
    """``mesh`` simplified by quadric decimation to at most ``max_faces`` faces (unchanged below),
    and what the simplification changed beyond the thresholds."""
    n = len(mesh.faces)
    if n <= max_faces:
        return mesh, []
    import fast_simplification

    ref = np.asarray(mesh.extents, dtype=np.float64)
    v, f = fast_simplification.simplify(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces),
                                        target_reduction=1.0 - max_faces / n)
    out = trimesh.Trimesh(v, f, process=False)
    steps.append(f"simplified {n} -> {len(out.faces)} faces (over the {max_faces}-face budget; UVs dropped)")
    return out, _changes(ref, None, out)


def _changes(ref_extents: np.ndarray, ref_volume: float | None, out: trimesh.Trimesh) -> list[str]:
    """What a repair changed beyond the thresholds: extents (3,) and volume vs the reference."""
    notes = []
    ext = np.asarray(out.extents, dtype=np.float64)
    floor = 1e-3 * float(ref_extents.max())  # a flat axis is compared at the object's scale
    rel = np.abs(ext - ref_extents) / np.maximum(ref_extents, floor)
    if rel.max() > MAX_EXTENT_CHANGE:
        k = int(np.argmax(rel))
        notes.append(f"extent along {'xyz'[k]} changed by {100 * rel[k]:.1f}% "
                     f"({ref_extents[k]:.4g} -> {ext[k]:.4g}; limit {100 * MAX_EXTENT_CHANGE:.0f}%)")
    if ref_volume is not None and ref_volume > 0 and _is_closed(out):
        dv = abs(abs(float(out.volume)) - ref_volume) / ref_volume
        if dv > MAX_VOLUME_CHANGE:
            notes.append(f"volume changed by {100 * dv:.1f}% ({ref_volume:.4g} -> {abs(float(out.volume)):.4g}; "
                         f"limit {100 * MAX_VOLUME_CHANGE:.0f}%)")
    return notes


# ----------------------------------------------------------------------------- robust remesh


def _is_closed(mesh: trimesh.Trimesh) -> bool:
    return bool(mesh.is_watertight and mesh.is_winding_consistent)


def _decimate(mesh: trimesh.Trimesh, face_budget: int, max_rounds: int = 12) -> trimesh.Trimesh:
    """Quadric decimation toward ≤ ``face_budget`` faces, keeping the mesh a closed solid.

    One aggressive pass pinches thin walls (an open shell remeshed one voxel
    thick) into non-manifold edges, so this takes gentle passes (aggression 2,
    a third of the faces each) and keeps the last closed result. The budget is
    best effort: if every further pass breaks the surface, the mesh may stay
    above it.
    """
    current = mesh
    for _ in range(max_rounds):
        if len(current.faces) <= face_budget:
            break
        target = max(face_budget, len(current.faces) // 3)
        try:
            low = current.simplify_quadric_decimation(face_count=target, aggression=2)
        except Exception:  # fast-simplification missing or failing: keep what we have
            break
        low.update_faces(low.nondegenerate_faces())
        low.remove_unreferenced_vertices()
        if not _is_closed(low) or len(low.faces) >= 0.98 * len(current.faces):
            break
        current = low
    return current


def _surface_voxels(triangles: np.ndarray, origin: np.ndarray, pitch: float, shape: tuple[int, int, int]) -> np.ndarray:
    """(X,Y,Z) bool grid of voxels touched by the surface.

    Each triangle (T,3,3) is sampled on a barycentric lattice finer than half a
    voxel, so neighbouring samples fall in 26-adjacent voxels and the marked
    set has no gaps. Deterministic (no random sampling) and much faster than
    subdividing the mesh.
    """
    grid = np.zeros(shape, dtype=bool)
    edges = np.linalg.norm(triangles - np.roll(triangles, 1, axis=1), axis=2).max(axis=1)
    n_sub = np.maximum(1, np.ceil(edges / (0.5 * pitch))).astype(np.int64)
    for n in np.unique(n_sub):
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = i + j <= n
        w = np.stack([i[keep], j[keep], n - i[keep] - j[keep]], axis=1) / n  # (P,3) barycentric
        tris = triangles[n_sub == n]
        chunk = max(1, 2_000_000 // len(w))  # bound memory for many large triangles
        for k in range(0, len(tris), chunk):
            pts = np.einsum("pk,tkd->tpd", w, tris[k : k + chunk]).reshape(-1, 3)
            idx = np.floor((pts - origin) / pitch).astype(np.int64)
            idx = np.clip(idx, 0, np.array(shape) - 1)
            grid[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    return grid


def voxel_remesh(mesh: trimesh.Trimesh, divisions: int = VOXEL_DIVISIONS, face_budget: int = FACE_BUDGET) -> trimesh.Trimesh:
    """A watertight solid approximating ``mesh``, whatever its holes or self-intersections.

    Surface voxels at pitch = max extent / ``divisions`` are closed (dilate with
    the 26-neighbourhood, erode with the 6-neighbourhood, so thin slanted
    sheets become face-connected), the outside is flood-filled, and marching
    cubes extracts the boundary of what is not outside. Open shells (a bowl
    modelled as one sheet) become solids about one voxel thick. Then Taubin
    smoothing (volume-preserving, removes the voxel staircase) and decimation
    to ``face_budget`` faces. Returns a new mesh in the input's units.
    """
    from skimage import measure  # heavy import, only needed here

    pad = 3
    pitch = float(mesh.extents.max()) / divisions
    origin = mesh.bounds[0] - pad * pitch
    shape = tuple(int(x) for x in np.ceil(mesh.extents / pitch).astype(np.int64) + 2 * pad + 1)
    surface = _surface_voxels(np.asarray(mesh.triangles), origin, pitch, shape)
    cube = ndimage.generate_binary_structure(3, 3)
    cross = ndimage.generate_binary_structure(3, 1)
    solid = ndimage.binary_dilation(surface, structure=cube)
    solid = ndimage.binary_fill_holes(solid, structure=cross)
    solid = ndimage.binary_erosion(solid, structure=cross) | surface
    verts, faces, _, _ = measure.marching_cubes(solid.astype(np.float32), level=0.5)
    verts = origin + (verts + 0.5) * pitch  # index i is the voxel centre origin + (i + 0.5) pitch
    out = trimesh.Trimesh(verts, faces, process=True)
    out.update_faces(out.nondegenerate_faces())
    out.remove_unreferenced_vertices()
    trimesh.repair.fix_normals(out, multibody=True)
    trimesh.smoothing.filter_taubin(out, lamb=0.5, nu=-0.53, iterations=10)
    return _decimate(out, face_budget)


def _union_bodies(mesh: trimesh.Trimesh) -> trimesh.Trimesh | None:
    """Boolean union of the closed bodies of ``mesh`` (manifold3d), or None on failure."""
    try:
        bodies = mesh.split(only_watertight=False)
        out = trimesh.boolean.union(bodies, engine="manifold")
    except Exception:
        return None
    if not isinstance(out, trimesh.Trimesh) or out.is_empty or not out.is_watertight:
        return None
    return out


# ----------------------------------------------------------------------------- repair


def repair_mesh(
    mesh: trimesh.Trimesh,
    face_budget: int = FACE_BUDGET,
    voxel_divisions: int = VOXEL_DIVISIONS,
    max_hole_edges: int = 32,
    max_hole_fraction: float = 0.15,
    min_faces: int = MIN_FACES,
    strict: bool = False,
    max_input_faces: int = MAX_INPUT_FACES,
) -> tuple[trimesh.Trimesh, ValidationReport]:
    """Repair a mesh into a single watertight solid (see the module docstring).

    Args:
        mesh: input mesh (not modified), any units.
        face_budget: max faces of a voxel-remeshed result (meshes that need no
            remesh keep their resolution).
        voxel_divisions: voxels along the largest extent for the remesh.
        max_hole_edges, max_hole_fraction: holes up to this many boundary edges and
            this fraction of the largest extent are filled by fans; larger
            openings trigger the remesh.
        strict: a repair that changes the volume by more than MAX_VOLUME_CHANGE or an
            extent by more than MAX_EXTENT_CHANGE rejects the mesh (else: a warning).
        max_input_faces: a mesh with more faces is first simplified to this many (its UVs are
            then dropped; an extent change beyond MAX_EXTENT_CHANGE is reported like a repair's).
    Returns:
        (repaired mesh, report). When ``report.ok`` is False the mesh is the
        input and ``report.reason`` says why it was rejected. When
        ``report.uv_kept``, ``mesh.metadata['vt']`` (T,2) and ``['ft']`` (F,3)
        hold the UVs (OBJ-style separate indices).
    """
    steps: list[str] = []
    mesh, cap_notes = _cap_faces(mesh, max_input_faces, steps)
    rep = validate_mesh(mesh, min_faces=min_faces)
    if rep.reason is not None:
        return mesh, rep
    uv = _CornerUV(mesh)
    out = _clean(mesh, uv, steps)
    ref_extents = np.asarray(out.extents, dtype=np.float64)
    ref_volume = None  # volume of the object as given, known once its surface is closed
    repair = "cleaned" if steps else "none"
    if not out.is_watertight:
        filled = _fill_small_holes(out, uv, max_hole_edges, max_hole_fraction * float(out.extents.max()))
        if filled:
            steps.append(f"filled {filled} small holes")
            repair = "filled_holes"
    dropped = 0
    if out.is_watertight:
        flipped = _fix_normals(out, uv)
        if flipped:
            steps.append(f"flipped {flipped} faces (winding/normals)")
            repair = "cleaned" if repair == "none" else repair
        if _bodies(out).max() > 0:
            union = _union_bodies(out)
            if union is not None:
                steps.append(f"boolean union of {int(_bodies(out).max() + 1)} bodies")
                out, uv.uv, repair = union, None, "union"
        if _is_closed(out):
            ref_volume = abs(float(out.volume))
    if not (out.is_watertight and out.is_winding_consistent):
        steps.append(f"voxel remesh at 1/{voxel_divisions} of the extent (surface was not closed)")
        out, uv.uv, repair = voxel_remesh(out, voxel_divisions, face_budget), None, "voxel_remesh"
    out, dropped = _drop_debris(out, uv)
    if dropped:
        steps.append(f"dropped {dropped} zero-volume bodies")
    if out.is_watertight and out.volume < 0:  # inside-out
        before = out.faces.copy()
        out.invert()
        uv.permute(before, out.faces)
        steps.append("inverted faces (negative volume)")
    final = validate_mesh(out, min_faces=min_faces)
    final.repair, final.steps, final.dropped_components = repair, steps, dropped
    if final.ok:
        final.warnings = cap_notes + _changes(ref_extents, ref_volume, out)
        if final.warnings and strict:
            final.ok = False
            final.reason = (f"repair would change the object ({'; '.join(final.warnings)}) after: "
                            f"{'; '.join(steps)}; fix the mesh or set strict = false to accept it with a warning")
    vt_ft = uv.vt_ft()
    final.uv_kept = vt_ft is not None and final.ok
    out.metadata = {}
    if final.uv_kept:
        out.metadata["vt"], out.metadata["ft"] = vt_ft
    if not final.ok and final.reason is None:
        final.reason = (
            f"repair failed (watertight={final.watertight}, winding_consistent={final.winding_consistent}, "
            f"volume={final.volume:.3g}, bodies={final.n_bodies}) after: {'; '.join(steps) or 'no changes'}"
        )
    return out, final
