"""A tiny ShapeNetCore.v2 tree fabricated in the real layout (<synset>/<model_id>/models/
model_normalized.obj + .mtl + ../images/), every mesh normalised to a unit bounding-box diagonal as
ShapeNet's are; shared by the ShapeNet tests."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from PIL import Image

from obman_gen.objects.categories import CATEGORIES

BOTTLE, CAN, BOWL = CATEGORIES["bottle"].synset, CATEGORIES["can"].synset, CATEGORIES["bowl"].synset


def normalise(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Centre and scale to a unit bounding-box diagonal (ShapeNet's model_normalized)."""
    mesh = mesh.copy()
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    mesh.apply_scale(1.0 / np.linalg.norm(mesh.extents))
    return mesh


def write_shapenet_obj(model_dir: Path, mesh: trimesh.Trimesh, corner_uv: np.ndarray | None = None) -> Path:
    """Write model_dir/models/model_normalized.obj (+ .mtl, ../images/texture0.png when UVs given)."""
    models = model_dir / "models"
    models.mkdir(parents=True)
    lines = ["# fabricated ShapeNetCore.v2 model", "mtllib model_normalized.mtl"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in mesh.vertices]
    mtl = "newmtl material_0\nKd 0.8 0.8 0.8\n"
    if corner_uv is not None:
        uv = corner_uv.reshape(-1, 2)
        lines += [f"vt {u:.6f} {v:.6f}" for u, v in uv]
        lines.append("usemtl material_0")
        lines += [f"f {a + 1}/{3 * i + 1} {b + 1}/{3 * i + 2} {c + 1}/{3 * i + 3}" for i, (a, b, c) in enumerate(mesh.faces)]
        (model_dir / "images").mkdir()
        Image.fromarray(np.arange(8 * 8 * 3, dtype=np.uint8).reshape(8, 8, 3)).save(model_dir / "images" / "texture0.png")
        mtl += "map_Kd ../images/texture0.png\n"
    else:
        lines.append("usemtl material_0")
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    (models / "model_normalized.obj").write_text("\n".join(lines) + "\n")
    (models / "model_normalized.mtl").write_text(mtl)
    return models / "model_normalized.obj"


def cylinder_uv(mesh: trimesh.Trimesh) -> np.ndarray:
    """(F,3,2) cylindrical UVs per face corner (a textured model with seams)."""
    p = mesh.vertices[mesh.faces]
    u = (np.arctan2(p[..., 2], p[..., 0]) / (2 * np.pi)) % 1.0
    v = (p[..., 1] - p[..., 1].min()) / np.ptp(p[..., 1])
    return np.stack([u, v], axis=-1)


def open_tube() -> trimesh.Trimesh:
    """A cylinder without caps: two large holes (needs the voxel remesh)."""
    c = trimesh.creation.cylinder(radius=0.3, height=1.0, sections=24)
    c.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # axis +y
    keep = np.abs(c.face_normals[:, 1]) < 0.5
    return trimesh.Trimesh(c.vertices, c.faces[keep], process=False)


def sphere_with_hole() -> trimesh.Trimesh:
    """An icosphere missing one vertex's fan of faces: a small hole (filled, no remesh)."""
    s = trimesh.creation.icosphere(subdivisions=4)
    keep = ~np.any(s.faces == 7, axis=1)
    return trimesh.Trimesh(s.vertices, s.faces[keep], process=False)


def make_shapenet_tree(root: Path) -> dict[str, str]:
    """Fabricate a small ShapeNetCore.v2 tree; returns {object id: what it is}.

    bottle: a textured closed cylinder, a closed box (as a triangle soup with
    duplicated vertices), a sphere with a small hole; can: an open tube; bowl:
    garbage text, a NaN vertex, an empty file, a model folder without its OBJ.
    """
    kinds = {}

    def add(synset: str, model_id: str, kind: str, mesh: trimesh.Trimesh | None = None, uv: bool = False) -> None:
        d = root / synset / model_id
        if mesh is not None:
            mesh = normalise(mesh)
            write_shapenet_obj(d, mesh, cylinder_uv(mesh) if uv else None)
        kinds[f"shapenet/{synset}/{model_id}"] = kind
        d.mkdir(parents=True, exist_ok=True)

    cyl = trimesh.creation.cylinder(radius=0.25, height=1.0, sections=20)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    add(BOTTLE, "1a0bottle", "textured_cylinder", cyl, uv=True)
    box = trimesh.creation.box(extents=[0.3, 1.0, 0.2])
    soup = trimesh.Trimesh(box.vertices[box.faces].reshape(-1, 3), np.arange(36).reshape(-1, 3), process=False)
    add(BOTTLE, "2b0bottle", "box_soup", soup)
    add(BOTTLE, "3c0bottle", "small_hole", sphere_with_hole())
    add(CAN, "4d0can", "open_tube", open_tube())
    for mid, kind in (("5e0bowl", "garbage"), ("6f0bowl", "nan"), ("7a0bowl", "empty"), ("8b0bowl", "no_obj")):
        d = root / BOWL / mid / "models"
        d.mkdir(parents=True)
        kinds[f"shapenet/{BOWL}/{mid}"] = kind
        if kind == "garbage":
            (d / "model_normalized.obj").write_bytes(b"\x00\x01this is not an obj\nfoo bar\n\xff\xfe")
        elif kind == "nan":
            (d / "model_normalized.obj").write_text(
                "v nan 0 0\nv 0.5 0 0\nv 0 0.5 0\nv 0 0 0.5\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n")
        elif kind == "empty":
            (d / "model_normalized.obj").write_text("")
    return kinds
