"""Optional stages and the pip extra that installs each one's packages.

The base install reads, checks and reports on datasets with numpy alone (Python 3.10 and newer);
torch, the generators (assets, grasps, render), the reference model, Ray, SMPL+H and the viewer
come with extras. :func:`require` turns a missing package, too old a torch or a Python the
extra's wheels do not exist for into one line naming what to run.
"""
from __future__ import annotations

import importlib.metadata
import importlib.util
import re
import sys

from obman_gen.errors import UserError

#: extra -> the import names it provides (checked, not imported: checking is fast).
EXTRAS: dict[str, tuple[str, ...]] = {
    "torch": ("torch",),
    "grasps": ("trimesh", "pybullet", "manifold3d", "skimage", "fast_simplification", "rtree", "networkx",
               "matplotlib", "threadpoolctl", "pykdtree"),
    "render": ("bpy", "trimesh", "lmdb"),
    "train": ("torch", "trimesh", "matplotlib"),
    "ray": ("ray",),
    "smplh": ("smplx",),
    "report": (),  # the report needs only the base install now; the extra stays for old install lines
    "view": ("rerun",),
    "webdataset": ("webdataset",),
}

#: extra -> (the newest CPython minor it has wheels for, why). ``make setup`` uses 3.11 for all of them.
NEWEST_PYTHON: dict[str, tuple[tuple[int, int], str]] = {
    "grasps": ((3, 11), "pybullet 3.2.7 has wheels only up to CPython 3.11"),
    "render": ((3, 11), "bpy 5.0.1, the renderer's Blender, has wheels only for CPython 3.11, "
                        "and its grasps need pybullet, which has none after 3.11"),
}
#: extra -> the oldest CPython minor it runs on.
OLDEST_PYTHON: dict[str, tuple[int, int]] = {"render": (3, 11)}

#: package -> the oldest version the code supports (a range's floor, as pyproject.toml states it).
MIN_VERSIONS: dict[str, tuple[int, ...]] = {"torch": (2, 1)}


class MissingExtraError(UserError, ImportError):
    """An optional stage's packages are not installed (or cannot be, on this Python)."""


def _found(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a finder that refuses the name (or a broken install)
        return False


def _version(dist: str) -> tuple[int, ...] | None:
    """The leading numbers of an installed distribution's version ('2.13.0+cpu' -> (2, 13, 0))."""
    try:
        text = importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None
    m = re.match(r"\d+(\.\d+)*", text)
    return tuple(int(x) for x in m.group(0).split(".")) if m else None


def missing(extra: str) -> list[str]:
    """The import names of ``extra`` that cannot be found."""
    return [m for m in EXTRAS[extra] if not _found(m)]


def python_problem(extra: str, version: tuple[int, int] | None = None) -> str | None:
    """Why ``extra`` cannot be installed on CPython ``version`` (default: this one), or None."""
    v = tuple(version or sys.version_info[:2])
    newest, why = NEWEST_PYTHON.get(extra, ((99, 0), ""))
    oldest = OLDEST_PYTHON.get(extra, (0, 0))
    if oldest <= v <= newest:
        return None
    want = f"{newest[0]}.{newest[1]}"
    return (f"needs Python {want} ({why}); this is Python {v[0]}.{v[1]}: make a Python {want} environment "
            f"(python{want} -m venv .venv && .venv/bin/pip install 'obman-gen[{extra}]'), or run `make setup`")


def require(extra: str, what: str | None = None) -> None:
    """Raise :class:`MissingExtraError` unless every package of ``extra`` is importable (and new enough)."""
    what = what or extra
    gone = missing(extra)
    if gone:
        problem = python_problem(extra)
        if problem:
            raise MissingExtraError(f"{what} {problem}")
        raise MissingExtraError(f"{what} needs {', '.join(gone)} (not installed); run: pip install 'obman-gen[{extra}]'")
    for dist in EXTRAS[extra]:
        floor, have = MIN_VERSIONS.get(dist), None
        if floor and (have := _version(dist)) is not None and have < floor:
            need = ".".join(map(str, floor))
            raise MissingExtraError(f"{what} needs {dist} >= {need} (this environment has "
                                    f"{'.'.join(map(str, have))}); run: pip install '{dist}>={need}'")
