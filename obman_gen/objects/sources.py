"""User mesh sources: a folder of meshes at its real size, declared in ``[[objects.sources]]``.

One table per folder::

    [[objects.sources]]
    path = "data/my_meshes"       # every OBJ/PLY/STL/GLB/glTF/OFF below it is one object
    name = "mine"                 # id prefix: objects are mesh/<name>/<relative path>; default: folder name
    layout = "folder"             # "folder" | "ycb" (<object>/google_16k/textured.obj, tsdf/, poisson/)
    units = "m"                   # m | cm | mm: the file's unit (kept at real size); "category": rescale
                                  # to the category's size range as ObMan did (ObMan categories only)
    up_axis = "+y"                # the mesh's up (+x, -x, +y, -y, +z, -z); objects are turned to +y up
    category = ""                 # category of files not in a sub-folder (default "object")
    categories = ""               # optional mapping file (TOML or JSON): {"<relative path or stem>" = "category"}
    scale = {}                    # per-object factor on top of units: {"<relative path or stem>" = 0.5}
    strict = false                # true: a repair that changes volume > 1% or extent > 2% rejects the mesh

Categories are free-form strings: a sub-folder name (``mugs/a.ply`` → ``mugs``), the mapping
file's entry, or ``category``. This module only parses and checks the tables (no mesh I/O).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from obman_gen import toml

#: suffixes read through trimesh
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")
#: metres per unit
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
UP_AXES = ("+x", "-x", "+y", "-y", "+z", "-z")
LAYOUTS = ("folder", "ycb")
_KEYS = ("path", "name", "layout", "units", "up_axis", "category", "categories", "scale", "strict")


class SourceError(ValueError):
    """An ``[[objects.sources]]`` entry is invalid; the message names the entry, the key and the fix."""


@dataclass(frozen=True)
class MeshSource:
    """One parsed ``[[objects.sources]]`` table (see the module docstring)."""

    path: Path
    name: str
    layout: str = "folder"
    units: str = "m"
    up_axis: str = "+y"
    category: str = "object"
    #: relative path (posix, with or without suffix) or stem -> category
    categories: dict[str, str] = field(default_factory=dict)
    #: relative path or stem -> scale factor
    scale: dict[str, float] = field(default_factory=dict)
    strict: bool = False


def _read_mapping(path: Path, where: str) -> dict[str, str]:
    if not path.is_file():
        raise SourceError(f"{where}: categories file {path} not found; give a TOML or JSON file mapping "
                          f"relative mesh paths or stems to categories, or leave 'categories' empty")
    try:
        data = json.loads(path.read_text()) if path.suffix == ".json" else toml.loads(path.read_text())
    except (json.JSONDecodeError, toml.TOMLDecodeError) as exc:
        raise SourceError(f"{where}: categories file {path} is not valid {path.suffix[1:].upper()} ({exc})") from exc
    if not isinstance(data, dict) or not all(isinstance(v, str) and v for v in data.values()):
        raise SourceError(f"{where}: categories file {path} must map each mesh to a non-empty category string")
    return {str(k): v for k, v in data.items()}


def parse_source(table: Any, index: int, base_dir: Path | None = None) -> MeshSource:
    """Check one ``[[objects.sources]]`` table and resolve its paths (relative to ``base_dir`` or the cwd)."""
    where = f"objects.sources[{index}]"
    if not isinstance(table, dict):
        raise SourceError(f"{where}: expected a table like {{path = 'meshes', units = 'cm'}}, got {table!r}")
    unknown = sorted(set(table) - set(_KEYS))
    if unknown:
        raise SourceError(f"{where}: unknown keys {unknown}; known: {list(_KEYS)}")
    if not table.get("path"):
        raise SourceError(f"{where}: 'path' (the mesh folder) is required")
    base = base_dir or Path.cwd()
    root = Path(str(table["path"])).expanduser()
    root = root if root.is_absolute() else base / root
    units = str(table.get("units", "m"))
    if units not in (*UNITS, "category"):
        raise SourceError(f"{where}: units must be one of m, cm, mm, category; got {units!r}")
    up = str(table.get("up_axis", "+y"))
    up = up if up[:1] in "+-" else "+" + up
    if up not in UP_AXES:
        raise SourceError(f"{where}: up_axis must be one of {', '.join(UP_AXES)}; got {table.get('up_axis')!r}")
    layout = str(table.get("layout", "folder"))
    if layout not in LAYOUTS:
        raise SourceError(f"{where}: layout must be 'folder' or 'ycb'; got {layout!r}")
    scale = table.get("scale", {}) or {}
    if not isinstance(scale, dict) or not all(isinstance(v, (int, float)) and v > 0 for v in scale.values()):
        raise SourceError(f"{where}: scale must map mesh names to positive factors, e.g. {{mug = 0.9}}; got {scale!r}")
    mapping = {}
    if table.get("categories"):
        mp = Path(str(table["categories"])).expanduser()
        mapping = _read_mapping(mp if mp.is_absolute() else base / mp, where)
    name = str(table.get("name") or root.name)
    if not name or "/" in name:
        raise SourceError(f"{where}: name {name!r} must be a non-empty id part without '/'")
    return MeshSource(path=root, name=name, layout=layout, units=units, up_axis=up,
                      category=str(table.get("category") or "object"), categories=mapping,
                      scale={str(k): float(v) for k, v in scale.items()}, strict=bool(table.get("strict", False)))
