"""ShapeNetCore.v2: find the models of ObMan's categories, load, repair and scale them.

Layout (as distributed, one folder per synset once unzipped)::

    <root>/<synset>/<model_id>/models/model_normalized.obj   (+ model_normalized.mtl, ../images/)

ShapeNet's ``model_normalized.obj`` is centred and scaled to a unit bounding-box
diagonal, +y up (as the procedural objects). Each object gets a real-world
size: its largest extent is drawn uniformly from the category's
``size_range_m`` with ``derive_rng(base_seed, 'object_scale', object_id)``, so
a given object always gets the same scale. The scale is a pure factor on
``model_normalized.obj`` (no translation): metres = scale × normalised.
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import trimesh

from obman_gen.errors import UserError
from obman_gen.objects.categories import CATEGORIES, DEFAULT_CATEGORIES, Category
from obman_gen.objects.validate import FACE_BUDGET, VOXEL_DIVISIONS, MeshLoadError, ValidationReport, load_mesh, repair_mesh
from obman_gen.seeding import derive_rng

SHAPENET_LAYOUT = "<root>/<synset>/<model_id>/models/model_normalized.obj"
MODEL_RELPATH = Path("models") / "model_normalized.obj"


class ShapeNetLayoutError(UserError, FileNotFoundError):
    """The ShapeNet root is missing or holds none of the requested synsets."""


class ObjectRejected(RuntimeError):
    """An object that cannot be used; ``reason`` is recorded in rejected_objects.jsonl."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


@dataclass(frozen=True)
class ShapeNetModel:
    """One ShapeNet model: where it is and what it is."""

    category: str
    synset: str
    model_id: str
    #: ``<root>/<synset>/<model_id>/models/model_normalized.obj`` (may be missing: recorded as a reject)
    obj_path: Path

    @property
    def id(self) -> str:
        return f"shapenet/{self.synset}/{self.model_id}"


def resolve_categories(categories: Iterable[str] = DEFAULT_CATEGORIES, include_mug: bool = False) -> tuple[str, ...]:
    """Validated category names, in the given order, plus ``mug`` when asked."""
    names = list(dict.fromkeys(categories))
    if include_mug and "mug" not in names:
        names.append("mug")
    unknown = [c for c in names if c not in CATEGORIES]
    if unknown:
        raise ValueError(f"unknown object categories {unknown}; known: {sorted(CATEGORIES)}")
    return tuple(names)


def _layout_hint(root: Path, categories: Sequence[str]) -> str:
    wanted = ", ".join(f"{CATEGORIES[c].synset} ({c})" for c in categories)
    hint = f"expected ShapeNetCore.v2's layout {SHAPENET_LAYOUT} with synset folders among: {wanted}"
    if root.is_dir():
        nested = [p for p in sorted(root.iterdir()) if p.is_dir() and any((p / CATEGORIES[c].synset).is_dir() for c in categories)]
        if nested:
            hint += f". The synsets are one level down: pass --shapenet-root {nested[0]}"
        zips = [CATEGORIES[c].synset for c in categories if (root / f"{CATEGORIES[c].synset}.zip").is_file()]
        if zips:
            hint += f". Found zipped synsets ({', '.join(zips)}): unzip them in {root}"
    return hint


def discover_shapenet(
    root: str | os.PathLike,
    categories: Iterable[str] = DEFAULT_CATEGORIES,
    include_mug: bool = False,
    max_per_category: int | None = None,
) -> list[ShapeNetModel]:
    """All models of ``categories`` under a ShapeNetCore.v2 root, sorted by (category order, model id).

    A missing synset folder gives a warning naming it; a root that does not
    exist or holds none of the synsets raises :class:`ShapeNetLayoutError`.
    Model folders without ``models/model_normalized.obj`` are still returned
    (their load fails and is recorded as a reject with the reason).
    ``max_per_category`` keeps the first N model ids (sorted) per category.
    """
    root = Path(root).expanduser()
    cats = resolve_categories(categories, include_mug)
    if not root.is_dir():
        raise ShapeNetLayoutError(f"ShapeNet root {root} does not exist or is not a folder; {_layout_hint(root, cats)}")
    present = [c for c in cats if (root / CATEGORIES[c].synset).is_dir()]
    if not present:
        raise ShapeNetLayoutError(f"ShapeNet root {root} holds none of the requested synsets; {_layout_hint(root, cats)}")
    models: list[ShapeNetModel] = []
    for name in cats:
        cat: Category = CATEGORIES[name]
        folder = root / cat.synset
        if not folder.is_dir():
            warnings.warn(f"ShapeNet synset folder {folder} ({name}) is missing: no ShapeNet {name} objects", stacklevel=2)
            continue
        ids = sorted(p.name for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))
        if max_per_category is not None:
            ids = ids[: max(0, int(max_per_category))]
        models.extend(ShapeNetModel(name, cat.synset, mid, folder / mid / MODEL_RELPATH) for mid in ids)
    return models


def shapenet_scale(extents: np.ndarray, category: str, base_seed: int, object_id: str) -> float:
    """Factor that gives a normalised mesh its real-world size (metres per ShapeNet unit).

    Args:
        extents: (3,) bounding-box extents of the (repaired) normalised mesh.
        category: category name; its ``size_range_m`` bounds the largest extent.
    Returns:
        scale such that ``scale * max(extents)`` ~ U(size_range_m), drawn from
        ``derive_rng(base_seed, 'object_scale', object_id)``.
    """
    lo, hi = CATEGORIES[category].size_range_m
    target = float(derive_rng(base_seed, "object_scale", object_id).uniform(lo, hi))
    return target / float(np.max(extents))


def texture_image(mesh: trimesh.Trimesh):
    """The PIL image of a textured mesh's (packed) material, or None."""
    material = getattr(mesh.visual, "material", None)
    if material is None:
        return None
    image = getattr(material, "image", None)
    if image is None:
        image = getattr(material, "baseColorTexture", None)
    return image


@dataclass
class PreparedObject:
    """A repaired ShapeNet object in metres, ready to write."""

    model: ShapeNetModel
    #: watertight mesh in metres; metadata 'vt' (T,2) / 'ft' (F,3) when UVs were kept
    mesh: trimesh.Trimesh
    report: ValidationReport
    #: metres per unit of model_normalized.obj
    scale: float
    #: PIL image for the kept UVs, or None
    texture: object | None


def prepare_shapenet_object(
    model: ShapeNetModel,
    base_seed: int,
    face_budget: int = FACE_BUDGET,
    voxel_divisions: int = VOXEL_DIVISIONS,
) -> PreparedObject:
    """Load, repair and scale one model. Raises :class:`ObjectRejected` with the reason.

    The repair runs in ShapeNet's normalised units (thresholds are relative);
    the scale is drawn for the repaired extents so the written object's
    largest extent lands exactly in the category's range.
    """
    try:
        mesh = load_mesh(model.obj_path)
    except MeshLoadError as exc:
        raise ObjectRejected(exc.reason) from exc
    texture = texture_image(mesh)
    repaired, report = repair_mesh(mesh, face_budget=face_budget, voxel_divisions=voxel_divisions)
    if not report.ok:
        raise ObjectRejected(report.reason or "failed validation")
    scale = shapenet_scale(repaired.extents, model.category, base_seed, model.id)
    repaired.apply_scale(scale)
    return PreparedObject(model, repaired, report, scale, texture if report.uv_kept else None)
