"""Objects from a user's mesh folder (``[[objects.sources]]``): discover, load, orient, scale, repair.

Every mesh file trimesh reads (OBJ, PLY, STL, GLB/glTF, OFF; textures where the format
carries one) is one object, id ``mesh/<source name>/<path relative to the folder, no
suffix>``. The object keeps its real size unless the source says ``units = "category"``.
Coordinates as written: ``metres = scale * R @ source``, with ``R`` the rotation taking
the source's ``up_axis`` to +y (the project's up; gravity is -y) and ``scale`` the unit
factor times the per-object override (no translation), both recorded in the manifest.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from obman_gen.objects.categories import CATEGORIES
from obman_gen.objects.shapenet import ObjectRejected, texture_image, shapenet_scale
from obman_gen.objects.sources import MESH_SUFFIXES, UNITS, MeshSource, SourceError
from obman_gen.objects.validate import FACE_BUDGET, VOXEL_DIVISIONS, MeshLoadError, ValidationReport, load_mesh, repair_mesh

#: YCB's per-object mesh files, best first
YCB_CANDIDATES = ("google_16k/textured.obj", "google_64k/textured.obj", "google_512k/textured.obj",
                  "tsdf/textured.obj", "poisson/textured.ply", "textured.obj")


@dataclass(frozen=True)
class MeshFileObject:
    """One mesh file of a source and the category it was filed under."""

    source: MeshSource
    path: Path
    rel: str  # posix path relative to the source folder, without suffix (YCB: the object folder)
    category: str

    @property
    def id(self) -> str:
        return f"mesh/{self.source.name}/{self.rel}"

    def lookup(self, table: dict):
        """The entry of ``table`` for this mesh: by relative path (with or without suffix), else stem."""
        rel_full = self.path.relative_to(self.source.path).as_posix()
        for key in (rel_full, self.rel, Path(self.rel).name):
            if key in table:
                return table[key]
        return None


def up_rotation(up_axis: str) -> np.ndarray:
    """(3,3) proper rotation taking the unit vector ``up_axis`` ('+z', '-x', ...) to +y."""
    table = {
        "+y": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
        "-y": [[-1, 0, 0], [0, -1, 0], [0, 0, 1]],  # 180 deg about z
        "+z": [[1, 0, 0], [0, 0, 1], [0, -1, 0]],  # -90 deg about x
        "-z": [[1, 0, 0], [0, 0, -1], [0, 1, 0]],  # +90 deg about x
        "+x": [[0, -1, 0], [1, 0, 0], [0, 0, 1]],  # +90 deg about z
        "-x": [[0, 1, 0], [-1, 0, 0], [0, 0, 1]],  # -90 deg about z
    }
    return np.asarray(table[up_axis], dtype=np.float64)


def _category(src: MeshSource, rel: str, path: Path, ycb: bool) -> str:
    obj = MeshFileObject(src, path, rel, "")
    mapped = obj.lookup(src.categories)
    if mapped:
        return mapped
    if ycb:
        return re.sub(r"^\d+[-_]", "", rel) or src.category  # 025_mug -> mug
    parts = rel.split("/")
    return parts[0] if len(parts) > 1 else src.category


def discover_meshes(src: MeshSource) -> list[MeshFileObject]:
    """Every object of a source, sorted by id. Raises :class:`SourceError` naming the folder."""
    root = src.path
    if not root.is_dir():
        raise SourceError(f"objects.sources: mesh folder {root} does not exist or is not a folder; fix 'path'")
    found: list[MeshFileObject] = []
    if src.layout == "ycb":
        for folder in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
            path = next((folder / c for c in YCB_CANDIDATES if (folder / c).is_file()), None)
            if path is not None:
                found.append(MeshFileObject(src, path, folder.name, _category(src, folder.name, path, True)))
    else:
        for path in sorted(root.rglob("*")):
            rel_parts = path.relative_to(root).parts
            if not path.is_file() or path.suffix.lower() not in MESH_SUFFIXES or any(p.startswith(".") for p in rel_parts):
                continue
            rel = path.relative_to(root).with_suffix("").as_posix()
            found.append(MeshFileObject(src, path, rel, _category(src, rel, path, False)))
    ids = [o.id for o in found]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise SourceError(f"objects.sources: {root} holds several meshes with the same name {dup[:3]} "
                          f"(e.g. a.obj and a.ply); keep one of each")
    if not found:
        want = "<object>/google_16k/textured.obj (YCB)" if src.layout == "ycb" else ", ".join(MESH_SUFFIXES)
        raise SourceError(f"objects.sources: no meshes in {root} (looked for {want}); fix 'path' or 'layout'")
    return found


@dataclass
class PreparedMesh:
    """A repaired object in metres, +y up, ready to write."""

    obj: MeshFileObject
    mesh: trimesh.Trimesh  # metadata 'vt'/'ft' when UVs were kept
    report: ValidationReport
    scale: float  # metres per source unit (units x override [x category rescale])
    rotation: np.ndarray  # (3,3) source -> object frame
    texture: object | None  # PIL image for the kept UVs


def prepare_mesh_object(obj: MeshFileObject, base_seed: int, face_budget: int = FACE_BUDGET,
                        voxel_divisions: int = VOXEL_DIVISIONS) -> PreparedMesh:
    """Load, orient, scale and repair one mesh file. Raises :class:`ObjectRejected` with the reason."""
    src = obj.source
    try:
        mesh = load_mesh(obj.path)
    except MeshLoadError as exc:
        raise ObjectRejected(exc.reason) from exc
    if src.units == "category" and obj.category not in CATEGORIES:
        raise ObjectRejected(f"units = 'category' needs one of ObMan's categories {sorted(CATEGORIES)}, "
                             f"{obj.path} is filed under {obj.category!r}; give the mesh's units (m, cm, mm) instead")
    texture = texture_image(mesh)
    override = obj.lookup(src.scale) or 1.0
    scale = UNITS.get(src.units, 1.0) * float(override)
    rot = up_rotation(src.up_axis)
    T = np.eye(4)
    T[:3, :3] = scale * rot
    mesh.apply_transform(T)
    repaired, report = repair_mesh(mesh, face_budget=face_budget, voxel_divisions=voxel_divisions, strict=src.strict)
    if not report.ok:
        raise ObjectRejected(f"{obj.path}: {report.reason or 'failed validation'}")
    if src.units == "category":  # as ObMan: the largest extent drawn from the category's range
        s = shapenet_scale(repaired.extents, obj.category, base_seed, obj.id)
        repaired.apply_scale(s)
        scale *= s
    return PreparedMesh(obj, repaired, report, scale, rot, texture if report.uv_kept else None)
