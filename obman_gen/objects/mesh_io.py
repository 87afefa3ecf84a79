"""Wavefront OBJ writing with separate UV indices (so a watertight mesh keeps its seams)."""
from __future__ import annotations

import io
import os

import numpy as np

from obman_gen.atomic import write_text


def obj_text(
    vertices: np.ndarray,
    faces: np.ndarray,
    vt: np.ndarray | None = None,
    ft: np.ndarray | None = None,
    mtl_name: str | None = None,
    material: str | None = None,
) -> str:
    """OBJ text for a triangle mesh.

    Args:
        vertices: (V,3) float positions (metres).
        faces: (F,3) int vertex indices, counter-clockwise seen from outside.
        vt: (T,2) texture coordinates in [0,1], or None.
        ft: (F,3) int indices into ``vt`` per face corner (OBJ's separate UV stream).
        mtl_name: file name for an ``mtllib`` line; material: ``usemtl`` name.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    buf = io.StringIO()
    buf.write("# written by obman-gen\n")
    if mtl_name:
        buf.write(f"mtllib {mtl_name}\n")
    np.savetxt(buf, vertices, fmt="v %.7f %.7f %.7f")
    has_uv = vt is not None and ft is not None
    if has_uv:
        np.savetxt(buf, np.asarray(vt, dtype=np.float64), fmt="vt %.6f %.6f")
    if material:
        buf.write(f"usemtl {material}\n")
    if has_uv:
        idx = np.stack([faces + 1, np.asarray(ft, dtype=np.int64) + 1], axis=-1).reshape(-1, 6)
        np.savetxt(buf, idx, fmt="f %d/%d %d/%d %d/%d")
    else:
        np.savetxt(buf, faces + 1, fmt="f %d %d %d")
    return buf.getvalue()


def write_obj(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, vt: np.ndarray | None = None,
              ft: np.ndarray | None = None, mtl_name: str | None = None, material: str | None = None) -> None:
    """Write an OBJ atomically (see :func:`obj_text` for the arguments)."""
    write_text(path, obj_text(vertices, faces, vt, ft, mtl_name, material))
