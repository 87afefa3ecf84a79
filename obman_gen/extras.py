"""Optional stages and the pip extra that installs each one's packages.

The base install is the loader and ``verify``; the generators (assets, grasps, render), the
reference model, Ray, SMPL+H, the report and the viewer come with extras. :func:`require`
turns a missing package into one line that names the ``pip install`` to run.
"""
from __future__ import annotations

import importlib.util

from obman_gen.errors import UserError

#: extra -> the import names it provides (checked, not imported: checking is fast).
EXTRAS: dict[str, tuple[str, ...]] = {
    "grasps": ("trimesh", "pybullet", "manifold3d", "skimage", "fast_simplification", "rtree", "networkx",
               "matplotlib", "threadpoolctl", "pykdtree"),
    "render": ("bpy", "trimesh", "lmdb"),
    "train": ("trimesh", "matplotlib"),
    "ray": ("ray",),
    "smplh": ("smplx",),
    "report": ("matplotlib",),
    "view": ("rerun",),
}


class MissingExtraError(UserError, ImportError):
    """An optional stage's packages are not installed."""


def _found(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a finder that refuses the name (or a broken install)
        return False


def missing(extra: str) -> list[str]:
    """The import names of ``extra`` that cannot be found."""
    return [m for m in EXTRAS[extra] if not _found(m)]


def require(extra: str, what: str | None = None) -> None:
    """Raise :class:`MissingExtraError` unless every package of ``extra`` is importable."""
    gone = missing(extra)
    if gone:
        raise MissingExtraError(
            f"{what or extra} needs {', '.join(gone)} (not installed); run: pip install 'obman-gen[{extra}]'")
