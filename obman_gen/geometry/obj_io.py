"""Wavefront OBJ reading and writing with separate UV indices (so a watertight mesh keeps its seams).

trimesh splits vertices at UV seams, which opens a watertight surface; this module keeps OBJ's
separate position and UV streams: vertices ``(V,3)`` float64 (the file's units; the project writes
metres), faces ``(F,3)`` int64 (0-based, counter-clockwise seen from outside), and optionally UVs
``vt`` ``(T,2)`` in [0,1] with per-corner UV indices ``ft`` ``(F,3)``.
"""
from __future__ import annotations

import io
import os
from typing import Iterable

import numpy as np

from obman_gen.atomic import write_text
from obman_gen.errors import UserError


class ObjFileError(UserError, ValueError):
    """An OBJ file that cannot be read as a triangle mesh; the message names the file."""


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
        vertices: (V,3) float positions (metres), written with 7 decimals.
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


def read_obj(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Parse a Wavefront OBJ keeping its separate position and UV indices; polygons are fan-triangulated.

    Returns:
        vertices (V,3) float64 as written (no merging, no centring), faces (F,3) int64, vt (T,2)
        float64 or None, ft (F,3) int64 or None (None unless every face has UV indices).

    Raises:
        ObjFileError: a malformed number or line, a non-finite vertex, or a face index outside
            the vertex (or UV) list, naming the file.
    """
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        return parse_obj(fh, str(path))


def parse_obj(lines: Iterable[str] | str, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None,
                                                               np.ndarray | None]:
    """:func:`read_obj` of an OBJ's text (a string or its lines); ``name`` names it in errors."""
    if isinstance(lines, str):
        lines = lines.splitlines()
    path = name
    try:
        vertices, faces, uv, ft = _parse(lines)
    except (ValueError, IndexError) as exc:
        raise ObjFileError(f"{path}: not a readable OBJ mesh ({exc})") from None
    bad = (not np.all(np.isfinite(vertices)) and "a vertex is not finite") \
        or (faces.size and (faces.min() < 0 or faces.max() >= len(vertices)) and "a face index is outside the vertices") \
        or (ft is not None and (ft.min() < 0 or ft.max() >= len(uv)) and "a UV index is outside the UVs")
    if bad:
        raise ObjFileError(f"{path}: not a readable OBJ mesh ({bad})")
    return vertices, faces, uv, ft


def _index(i: int, n: int) -> int:
    """0-based index of OBJ's 1-based ``i``; a negative one counts back from the ``n`` read so far
    (0, never valid, becomes -1: out of range)."""
    return i - 1 if i > 0 else n + i if i < 0 else -1


def _parse(lines: Iterable[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    v, vt, f, ft = [], [], [], []
    all_uv = True
    for line in lines:
        if line.startswith("v "):
            v.append(line.split()[1:4])
        elif line.startswith("vt "):
            vt.append((line.split()[1:3] + ["0"])[:2])  # OBJ's v is optional (default 0)
        elif line.startswith("f "):
            corners = [c.split("/") for c in line.split()[1:]]
            pos = [_index(int(c[0]), len(v)) for c in corners]
            uvs = [_index(int(c[1]), len(vt)) if len(c) > 1 and c[1] else None for c in corners]
            has_uv = all(u is not None for u in uvs)
            all_uv &= has_uv
            for k in range(1, len(pos) - 1):  # fan triangulation
                f.append((pos[0], pos[k], pos[k + 1]))
                ft.append((uvs[0], uvs[k], uvs[k + 1]) if has_uv else (0, 0, 0))
    vertices = np.asarray(v, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(f, dtype=np.int64).reshape(-1, 3)
    if not (all_uv and vt and len(faces)):
        return vertices, faces, None, None
    uv, ft_arr = np.asarray(vt, dtype=np.float64).reshape(-1, 2), np.asarray(ft, dtype=np.int64).reshape(-1, 3)
    return vertices, faces, uv, ft_arr
