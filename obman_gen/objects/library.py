"""Read an object manifest (``objects.jsonl``) and load its meshes by object id.

Manifest format (written by :mod:`obman_gen.objects.manifest`): JSON lines;
the first line is a header ``{"_manifest": {...}}`` (format version, base seed,
``mesh_dir``), every other line one object record. Record ``mesh`` paths are
relative to ``mesh_dir``; ``mesh_dir`` is relative to the manifest's folder
(or absolute), so a manifest and its meshes can move together.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator

import numpy as np

from obman_gen.errors import UserError
from obman_gen.geometry import obj_io
from obman_gen.geometry.obj_io import ObjFileError

if TYPE_CHECKING:
    import trimesh

HEADER_KEY = "_manifest"


class ManifestNotFoundError(UserError, FileNotFoundError):
    """No objects.jsonl where one was expected."""


class ManifestError(UserError, ValueError):
    """An objects.jsonl line is not valid JSON."""


class UnknownObjectError(UserError, KeyError):
    """An object id that is not in the manifest."""

    def __str__(self) -> str:  # KeyError would print the message's repr
        return str(self.args[0])


@dataclass
class ObjectMesh:
    """A manifest mesh as plain arrays: what the renderer needs, without trimesh (a render worker
    never imports it: 0.6 s of its start). Metres; ``metadata`` as :meth:`ObjectLibrary.load`."""

    vertices: np.ndarray  # (V,3) float64
    faces: np.ndarray  # (F,3) int64
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def extents(self) -> np.ndarray:
        """(3,) size of the axis-aligned bounding box (m)."""
        return np.ptp(self.vertices, axis=0)


class MeshFileError(ObjFileError):
    """A manifest mesh file that cannot be read as the OBJ it should be."""


def read_obj(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """A manifest mesh: :func:`obman_gen.geometry.obj_io.read_obj`, whose error here also names the fix.

    Raises:
        MeshFileError: the file is damaged (it names the file and `obman-gen assets`).
    """
    try:
        return obj_io.read_obj(path)
    except ObjFileError as exc:
        raise MeshFileError(f"{exc}; rewrite it (`obman-gen assets`)") from None


def read_manifest(path: str | os.PathLike) -> tuple[dict, list[dict]]:
    """(header, records) of an objects.jsonl. Raises :class:`ManifestNotFoundError` if missing."""
    path = Path(path)
    if not path.is_file():
        raise ManifestNotFoundError(
            f"object manifest {path} not found: run `obman-gen assets` (or `make assets`) to build it"
        )
    header: dict = {}
    records: list[dict] = []
    with open(path, "r", encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                item = json.loads(line)
            except json.JSONDecodeError as exc:
                raise ManifestError(f"{path}:{lineno}: not valid JSON ({exc}); rebuild it with `obman-gen assets`") from exc
            if HEADER_KEY in item:
                header = item[HEADER_KEY]
            else:
                records.append(item)
    return header, records


class ObjectLibrary:
    """The objects of one manifest.

    Example::

        lib = ObjectLibrary("manifests/objects.jsonl")
        mesh = lib.load(lib.ids(split="train", category="bottle")[0])  # metres
    """

    def __init__(self, manifest_path: str | os.PathLike):
        self.manifest_path = Path(manifest_path)
        self.header, self.records = read_manifest(self.manifest_path)
        mesh_dir = Path(self.header.get("mesh_dir", "."))
        #: folder the records' ``mesh`` paths are relative to
        self.mesh_dir = mesh_dir if mesh_dir.is_absolute() else (self.manifest_path.parent / mesh_dir)
        self._by_id = {r["id"]: r for r in self.records}

    def __len__(self) -> int:
        return len(self.records)

    def __contains__(self, object_id: str) -> bool:
        return object_id in self._by_id

    def __iter__(self) -> Iterator[dict]:
        return iter(self.records)

    def ids(self, split: str | None = None, category: str | None = None, source: str | None = None) -> list[str]:
        """Object ids (manifest order), optionally filtered by split, category and source."""
        return [
            r["id"]
            for r in self.records
            if (split is None or r["split"] == split)
            and (category is None or r["category"] == category)
            and (source is None or r["source"] == source)
        ]

    def record(self, object_id: str) -> dict:
        try:
            return self._by_id[object_id]
        except KeyError:
            raise UnknownObjectError(f"object {object_id!r} is not in {self.manifest_path} ({len(self)} objects)") from None

    def mesh_path(self, object_id: str) -> Path:
        p = Path(self.record(object_id)["mesh"])
        return p if p.is_absolute() else self.mesh_dir / p

    def load(self, object_id: str) -> trimesh.Trimesh:
        """The object's watertight mesh in metres, as written by the manifest builder.

        ``mesh.metadata`` holds ``id``, ``category`` and, when the mesh has UVs,
        ``vt`` (T,2) and ``ft`` (F,3) (OBJ-style, separate from the vertices,
        so the surface stays watertight), ``texture`` (absolute path or None) and,
        for procedural objects, ``part_ids`` (F,) and ``part_names``.
        """
        import trimesh

        arrays = self.load_arrays(object_id)
        mesh = trimesh.Trimesh(arrays.vertices, arrays.faces, process=False)
        mesh.metadata = arrays.metadata
        return mesh

    def load_arrays(self, object_id: str) -> ObjectMesh:
        """:meth:`load` as an :class:`ObjectMesh` (the same arrays and metadata, no trimesh)."""
        rec = self.record(object_id)
        path = self.mesh_path(object_id)
        if not path.is_file():
            raise FileNotFoundError(f"mesh {path} of object {object_id!r} is missing: re-run `obman-gen assets`")
        vertices, faces, vt, ft = read_obj(path)
        texture = rec.get("texture")
        metadata: dict[str, Any] = {
            "id": object_id,
            "category": rec["category"],
            "source": rec["source"],
            "texture": str(self.mesh_dir / texture) if texture else None,
            "material_hint": rec.get("material_hint"),
        }
        if vt is not None:
            metadata["vt"], metadata["ft"] = vt, ft
        if rec.get("parts"):
            metadata["part_ids"] = np.load(self.mesh_dir / rec["parts"], allow_pickle=False).astype(np.int64)
            metadata["part_names"] = rec.get("part_names")
        return ObjectMesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int64), metadata)
