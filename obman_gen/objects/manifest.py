"""Build the object manifest: procedural and ShapeNet objects → meshes + ``objects.jsonl``.

Outputs (``out_dir`` is usually ``manifests/``, ``mesh_dir`` ``assets/objects/``):

``<out_dir>/objects.jsonl``
    Line 1 is a header ``{"_manifest": {...}}`` (format version, base seed,
    ``mesh_dir`` relative to ``out_dir``, categories, split fractions, counts);
    readers skip it (:class:`obman_gen.objects.library.ObjectLibrary` does).
    Then one record per object, sorted by id, with the fields of
    :data:`RECORD_FIELDS`. ``mesh`` is relative to ``mesh_dir``. Same inputs
    and seed → byte-identical file; written atomically.
``<out_dir>/rejected_objects.jsonl``
    One line per skipped object: id, category, source, source_path, reason. When every
    candidate is rejected this is the only file written (:class:`NoUsableObjects`).
``<mesh_dir>/procedural/<category>/<n:06d>.obj``
    Procedural meshes (metres, with UVs), generated with
    ``derive_rng(base_seed, 'objects', id)``.
``<mesh_dir>/shapenet/<synset>/<model_id>.obj`` (+ ``.mtl``/``.png`` when UVs were kept)
    Repaired, watertight ShapeNet meshes in metres; the original is untouched
    and recorded as ``source_path``.
``<mesh_dir>/mesh/<source name>/<relative path>.obj`` (+ ``.mtl``/``.png``)
    Objects of user mesh folders (``[[objects.sources]]``, :mod:`obman_gen.objects.mesh_folder`),
    repaired, at their real size (or rescaled when the source says ``units = "category"``).

Every mesh has a sidecar ``<mesh>.record.json`` (or ``<stem>.rejected.json``)
holding its record and a cache key (format, base seed, repair/generator
version, source checksum). A re-run reuses an object whose cache key matches
and whose mesh file still has the recorded sha256, so an interrupted run
resumes where it stopped. Splits are by object instance from a hash of
(base seed, id): an object's split never changes when others are added.
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np
import trimesh
from tqdm import tqdm

from obman_gen.atomic import atomic_path, write_text
from obman_gen.checksums import sha256_bytes, sha256_file
from obman_gen.errors import UserError
from obman_gen.geometry.obj_io import obj_text, read_obj
from obman_gen.objects.categories import CATEGORIES, DEFAULT_CATEGORIES
from obman_gen.objects.library import HEADER_KEY
from obman_gen.objects.mesh_folder import MeshFileObject, discover_meshes, prepare_mesh_object
from obman_gen.objects.sources import MeshSource
from obman_gen.objects.shapenet import (
    ObjectRejected,
    ShapeNetModel,
    discover_shapenet,
    prepare_shapenet_object,
    resolve_categories,
)
from obman_gen.objects.validate import FACE_BUDGET, REPAIR_VERSION, VOXEL_DIVISIONS, validate_mesh
from obman_gen.seeding import derive_rng

MANIFEST_VERSION = 1


class NoUsableObjects(UserError, RuntimeError):
    """Every candidate object was rejected: there is nothing to plan grasps for or render."""
SPLITS = ("train", "val", "test")
#: Fields of every object record, in file order (procedural records add ``params``):
#: id ('procedural/<category>/<n:06d>' | 'shapenet/<synset>/<model_id>'), category, synset,
#: source ('procedural' | 'shapenet'), mesh (OBJ path relative to the header's mesh_dir),
#: source_path (the untouched ShapeNet original, absolute; null for procedural),
#: scale (metres per unit of the source mesh; 1.0 for procedural), watertight (closed and
#: consistently wound), volume (m^3), max_radius (m, centre of mass → farthest vertex),
#: center_mass (3, m), extents (3, m), n_faces, n_vertices, split, repair ('none' |
#: 'cleaned' | 'filled_holes' | 'union' | 'voxel_remesh'), repair_notes, has_uv, texture
#: (PNG relative to mesh_dir or null), material_hint, parts (per-face part ids .npy or null),
#: part_names, seed (base seed) + rng_stream (derive_rng(seed, *rng_stream) drew the object
#: or its scale), mesh_sha256 (of the OBJ file), repair_warnings (repairs that changed the
#: volume > 1% or an extent > 2%), source_frame (mesh folders: units, up_axis, rotation (3,3),
#: scale_override; metres = scale * rotation @ source; null otherwise). Mesh-folder objects
#: have id 'mesh/<source name>/<relative path>', source 'mesh', a free-form category, synset null.
RECORD_FIELDS = (
    "id", "category", "synset", "source", "mesh", "source_path", "scale", "watertight", "volume",
    "max_radius", "center_mass", "extents", "n_faces", "n_vertices", "split", "repair", "repair_notes",
    "has_uv", "texture", "material_hint", "parts", "part_names", "seed", "rng_stream", "mesh_sha256",
    "repair_warnings", "source_frame",
)


# ----------------------------------------------------------------------------- helpers


def assign_split(object_id: str, base_seed: int, fractions: Sequence[float] = (0.7, 0.15, 0.15)) -> str:
    """'train' | 'val' | 'test' from a uniform draw keyed by (base_seed, object id) alone.

    Independent of every other object, so adding objects never moves one.
    """
    u = float(derive_rng(base_seed, "object_split", object_id).random())
    edges = np.cumsum(np.asarray(fractions, dtype=np.float64))
    for name, edge in zip(SPLITS, edges):
        if u < edge:
            return name
    return SPLITS[-1]


def _jsonable(value: Any) -> Any:
    """numpy scalars/arrays and tuples → plain JSON types (generator params)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float):
        return round(value, 9)
    return value


def _rounded(values: Iterable[float], ndigits: int = 9) -> list[float]:
    return [round(float(x), ndigits) + 0.0 for x in values]  # + 0.0: no "-0.0" in the file


def mesh_properties(vertices: np.ndarray, faces: np.ndarray) -> dict:
    """Physical summary of a mesh as written (metres).

    Args:
        vertices: (V,3) metres; faces: (F,3).
    Returns:
        watertight (closed and consistently wound), volume (m^3), center_mass (3,)
        (uniform density), max_radius (max distance centre of mass → vertex, m,
        GraspIt's torque normaliser), extents (3,), n_faces, n_vertices.
    """
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    watertight = bool(mesh.is_watertight and mesh.is_winding_consistent)
    com = mesh.center_mass if watertight else mesh.bounds.mean(axis=0)
    return {
        "watertight": watertight,
        "volume": round(float(mesh.volume), 12) if watertight else 0.0,
        "max_radius": round(float(np.linalg.norm(vertices - com, axis=1).max()), 9),
        "center_mass": _rounded(com),
        "extents": _rounded(mesh.extents),
        "n_faces": int(len(faces)),
        "n_vertices": int(len(vertices)),
    }


# ----------------------------------------------------------------------------- jobs


@dataclass
class _Job:
    """One object to build; ``build`` writes its mesh and returns the record (minus split)."""

    id: str
    category: str
    source: str
    mesh_path: Path  # absolute
    source_path: str | None
    #: computed lazily (hashing a ShapeNet source happens inside the progress loop)
    make_key: Callable[[], dict]
    build: Callable[[], dict]
    _key: dict | None = None

    @property
    def cache_key(self) -> dict:
        if self._key is None:
            self._key = self.make_key()
        return self._key

    @property
    def record_path(self) -> Path:
        return self.mesh_path.with_suffix(".record.json")

    @property
    def rejected_path(self) -> Path:
        return self.mesh_path.with_suffix(".rejected.json")


def _write_mesh(path: Path, vertices: np.ndarray, faces: np.ndarray, vt: np.ndarray | None, ft: np.ndarray | None,
                mtl_name: str | None = None, material: str | None = None) -> tuple[str, np.ndarray, np.ndarray]:
    """Write the OBJ atomically; returns (sha256, vertices as written, faces as written)."""
    data = obj_text(vertices, faces, vt, ft, mtl_name=mtl_name, material=material).encode("utf-8")
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    # Properties come from the file as written (7-decimal vertices), i.e. what the library loads.
    v, f, _, _ = read_obj(path)
    return sha256_bytes(data), v, f


def _base_record(job: _Job, mesh_dir: Path, synset: str) -> dict:
    return {
        "id": job.id,
        "category": job.category,
        "synset": synset,
        "source": job.source,
        "mesh": job.mesh_path.relative_to(mesh_dir).as_posix(),
        "source_path": job.source_path,
    }


def _procedural_job(category: str, index: int, base_seed: int, mesh_dir: Path, generator_version: str) -> _Job:
    object_id = f"procedural/{category}/{index:06d}"
    mesh_path = mesh_dir / "procedural" / category / f"{index:06d}.obj"
    key = {"manifest_version": MANIFEST_VERSION, "base_seed": int(base_seed), "generator": generator_version,
           "size_range_m": list(CATEGORIES[category].size_range_m)}
    make_key = key.copy

    def build() -> dict:
        from obman_gen.objects.procedural import generate  # the embedded generators

        mesh = generate(category, derive_rng(base_seed, "objects", object_id))
        meta = mesh.metadata or {}
        report = validate_mesh(mesh)
        if not report.ok:
            raise ObjectRejected(
                f"procedural generator produced an unusable mesh: {report.reason or ''}"
                f"(watertight={report.watertight}, winding_consistent={report.winding_consistent}, "
                f"volume={report.volume:.3g}, bodies={report.n_bodies})"
            )
        vt, ft = meta.get("vt"), meta.get("ft")
        has_uv = vt is not None and ft is not None and len(ft) == len(mesh.faces)
        parts = None
        part_ids = meta.get("part_ids")
        if part_ids is not None and len(part_ids) == len(mesh.faces):
            # per-face part ids (e.g. label vs cap, for materials) beside the mesh: (F,) int16
            parts_path = mesh_path.with_suffix(".parts.npy")
            with atomic_path(parts_path) as tmp, open(tmp, "wb") as fh:
                np.save(fh, np.asarray(part_ids, dtype=np.int16), allow_pickle=False)
            parts = parts_path.relative_to(mesh_dir).as_posix()
        sha, v, f = _write_mesh(mesh_path, mesh.vertices, mesh.faces, vt if has_uv else None, ft if has_uv else None)
        rec = _base_record(job, mesh_dir, CATEGORIES[category].synset)
        rec.update(scale=1.0, **mesh_properties(v, f))
        rec.update(repair="none", repair_notes=[], has_uv=bool(has_uv), texture=None,
                   material_hint=_jsonable(meta.get("material_hint")), parts=parts,
                   part_names=_jsonable(meta.get("part_names")), seed=int(base_seed),
                   rng_stream=["objects", object_id], mesh_sha256=sha, params=_jsonable(meta.get("params")))
        return rec

    job = _Job(object_id, category, "procedural", mesh_path, None, make_key, build)
    return job


def _shapenet_job(model: ShapeNetModel, base_seed: int, mesh_dir: Path, face_budget: int, voxel_divisions: int) -> _Job:
    mesh_path = mesh_dir / "shapenet" / model.synset / f"{model.model_id}.obj"
    source = model.obj_path
    def make_key() -> dict:
        return {
            "manifest_version": MANIFEST_VERSION, "base_seed": int(base_seed), "repair_version": REPAIR_VERSION,
            "face_budget": int(face_budget), "voxel_divisions": int(voxel_divisions),
            "size_range_m": list(CATEGORIES[model.category].size_range_m),
            "source_sha256": sha256_file(source) if source.is_file() else None,
        }

    def build() -> dict:
        prep = prepare_shapenet_object(model, base_seed, face_budget, voxel_divisions)
        mesh, rep = prep.mesh, prep.report
        sha, v, f, has_uv, texture = _write_textured(mesh_path, mesh, prep.texture, mesh_dir)
        rec = _base_record(job, mesh_dir, model.synset)
        rec.update(scale=float(prep.scale), **mesh_properties(v, f))
        rec.update(repair=rep.repair, repair_notes=list(rep.steps), has_uv=has_uv, texture=texture,
                   material_hint=None, parts=None, part_names=None, seed=int(base_seed), rng_stream=["object_scale", model.id], mesh_sha256=sha,
                   repair_warnings=list(rep.warnings))
        return rec

    job = _Job(model.id, model.category, "shapenet", mesh_path, os.path.abspath(source), make_key, build)
    return job


def _write_textured(mesh_path: Path, mesh: trimesh.Trimesh, texture, mesh_dir: Path) -> tuple[str, np.ndarray, np.ndarray, bool, str | None]:
    """Write a repaired mesh with its texture (PNG + MTL) when it kept UVs and has an image.

    Returns (sha256, vertices and faces as written, has_uv, texture path relative to mesh_dir or None)."""
    vt, ft = mesh.metadata.get("vt"), mesh.metadata.get("ft")
    tex = mtl_name = material = None
    if texture is not None and vt is not None:
        png = mesh_path.with_suffix(".png")
        with atomic_path(png) as tmp:
            texture.convert("RGB").save(tmp, format="PNG")
        mtl_name, material = mesh_path.with_suffix(".mtl").name, "material_0"
        write_text(mesh_path.with_suffix(".mtl"), f"newmtl {material}\nKa 0 0 0\nKd 1 1 1\nKs 0 0 0\nmap_Kd {png.name}\n")
        tex = png.relative_to(mesh_dir).as_posix()
    else:
        vt = ft = None  # UVs without an image are of no use to the renderer
    sha, v, f = _write_mesh(mesh_path, mesh.vertices, mesh.faces, vt, ft, mtl_name, material)
    return sha, v, f, vt is not None, tex


def _mesh_folder_job(obj: MeshFileObject, base_seed: int, mesh_dir: Path, face_budget: int, voxel_divisions: int) -> _Job:
    src = obj.source
    mesh_path = mesh_dir / "mesh" / src.name / f"{obj.rel}.obj"

    def make_key() -> dict:
        return {
            "manifest_version": MANIFEST_VERSION, "base_seed": int(base_seed), "repair_version": REPAIR_VERSION,
            "face_budget": int(face_budget), "voxel_divisions": int(voxel_divisions), "category": obj.category,
            "units": src.units, "up_axis": src.up_axis, "scale_override": obj.lookup(src.scale), "strict": src.strict,
            "source_sha256": sha256_file(obj.path) if obj.path.is_file() else None,
        }

    def build() -> dict:
        prep = prepare_mesh_object(obj, base_seed, face_budget, voxel_divisions)
        rep = prep.report
        sha, v, f, has_uv, texture = _write_textured(mesh_path, prep.mesh, prep.texture, mesh_dir)
        rec = _base_record(job, mesh_dir, None)
        rec.update(scale=float(prep.scale), **mesh_properties(v, f))
        rec.update(repair=rep.repair, repair_notes=list(rep.steps), has_uv=has_uv, texture=texture,
                   material_hint=None, parts=None, part_names=None, seed=int(base_seed),
                   rng_stream=["object_scale", obj.id] if src.units == "category" else None, mesh_sha256=sha,
                   repair_warnings=list(rep.warnings),
                   source_frame={"units": src.units, "up_axis": src.up_axis,
                                 "rotation": prep.rotation.astype(int).tolist(),
                                 "scale_override": obj.lookup(src.scale)})
        return rec

    job = _Job(obj.id, obj.category, "mesh", mesh_path, os.path.abspath(obj.path), make_key, build)
    return job


def _cached(job: _Job, mesh_dir: Path) -> tuple[str, dict] | None:
    """('ok', record) or ('rejected', entry) from a previous run with the same cache key, else None."""
    for kind, path in (("ok", job.record_path), ("rejected", job.rejected_path)):
        if not path.is_file():
            continue
        try:
            saved = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if saved.get("cache_key") != job.cache_key:
            continue
        entry = saved["record"]
        if kind == "ok":
            mesh = mesh_dir / entry["mesh"]
            if not mesh.is_file() or sha256_file(mesh) != entry["mesh_sha256"]:
                continue
            if any(entry.get(k) and not (mesh_dir / entry[k]).is_file() for k in ("texture", "parts")):
                continue
        return kind, entry
    return None


def _run_job(job: _Job, mesh_dir: Path, resume: bool) -> tuple[str, dict, bool]:
    """(kind, record-or-rejection, reused) for one job; exceptions become rejections."""
    if resume:
        hit = _cached(job, mesh_dir)
        if hit is not None:
            return hit[0], hit[1], True
    try:
        rec = job.build()
        kind = "ok"
        job.rejected_path.unlink(missing_ok=True)
        sidecar = job.record_path
    except Exception as exc:  # any failure of one object is recorded, the run goes on
        if isinstance(exc, ObjectRejected):
            reason = exc.reason
        else:
            what = "procedural generator failed" if job.source == "procedural" else "processing failed"
            reason = f"{what}: {type(exc).__name__}" + (f": {exc}" if str(exc) else "")
        rec = {"id": job.id, "category": job.category, "source": job.source, "source_path": job.source_path,
               "reason": reason}
        kind = "rejected"
        job.record_path.unlink(missing_ok=True)  # a stale success must not be reused
        sidecar = job.rejected_path
    write_text(sidecar, json.dumps({"cache_key": job.cache_key, "record": rec}, indent=1) + "\n")
    return kind, rec, False


# ----------------------------------------------------------------------------- summary


def _procedural_jobs(cats: Sequence[str], per_category: int, base_seed: int, mesh_dir: Path,
                     generator_version: str | None) -> list[_Job]:
    return [_procedural_job(c, i, base_seed, mesh_dir, generator_version) for c in cats for i in range(per_category)]


def _shapenet_jobs(shapenet_root: str | os.PathLike | None, cats: Sequence[str], max_per_category: int | None,
                   base_seed: int, mesh_dir: Path, face_budget: int, voxel_divisions: int) -> list[_Job]:
    if shapenet_root is None:
        return []
    models = discover_shapenet(shapenet_root, cats, max_per_category=max_per_category)
    return [_shapenet_job(m, base_seed, mesh_dir, face_budget, voxel_divisions) for m in models]


def _mesh_folder_jobs(mesh_sources: Sequence[MeshSource], base_seed: int, mesh_dir: Path, face_budget: int,
                      voxel_divisions: int) -> list[_Job]:
    names = [src.name for src in mesh_sources]
    if len(set(names)) < len(names):
        raise ValueError(f"objects.sources: two sources share a name ({names}); give each a distinct 'name'")
    return [_mesh_folder_job(o, base_seed, mesh_dir, face_budget, voxel_divisions)
            for src in mesh_sources for o in discover_meshes(src)]


def _run_jobs(jobs: list[_Job], mesh_dir: Path, resume: bool, base_seed: int, fractions: tuple[float, ...],
              verbose: bool) -> tuple[list[dict], list[dict], int, dict[str, list[float]]]:
    """Build (or reuse) every job: (records with their split, rejections, reused count, build seconds
    per source), both lists sorted by id."""
    records: list[dict] = []
    rejected: list[dict] = []
    n_reused = 0
    built_time: dict[str, list[float]] = {}
    for job in tqdm(jobs, desc="objects", unit="obj", disable=not verbose, dynamic_ncols=True):
        t = time.perf_counter()
        kind, rec, reused = _run_job(job, mesh_dir, resume)
        if reused:
            n_reused += 1
        else:
            built_time.setdefault(job.source, []).append(time.perf_counter() - t)
        if kind == "ok":
            records.append(dict(rec, split=assign_split(job.id, base_seed, fractions)))
        else:
            rejected.append(rec)
    records.sort(key=lambda r: r["id"])
    rejected.sort(key=lambda r: r["id"])
    return records, rejected, n_reused, built_time


@dataclass
class ManifestSummary:
    """What a manifest build produced."""

    manifest_path: Path
    rejected_path: Path
    n_objects: int
    splits: dict[str, int]
    per_category: dict[str, int]
    per_source: dict[str, int]
    n_rejected: int
    n_reused: int
    seconds: float
    #: mean wall seconds per built (not reused) object, by source
    seconds_per_object: dict[str, float] = field(default_factory=dict)
    #: objects whose repair changed volume > 1% or an extent > 2% (kept, with repair_warnings)
    n_repair_warnings: int = 0

    def __str__(self) -> str:
        splits = " / ".join(f"{k} {self.splits.get(k, 0)}" for k in SPLITS)
        rate = ", ".join(f"{k} {v:.3f}" for k, v in self.seconds_per_object.items()) or "-"
        warned = f", {self.n_repair_warnings} changed by repair (see repair_warnings)" if self.n_repair_warnings else ""
        return (f"objects: {self.n_objects} ({splits}), rejected {self.n_rejected}{warned}, reused {self.n_reused}; "
                f"s/object {rate}; {self.seconds:.1f} s -> {self.manifest_path}")


# ----------------------------------------------------------------------------- builder


def _generator_version() -> str:
    """The procedural generators' declared version, else a hash of their source files.

    Part of the cache key, so editing a generator rebuilds its objects on resume.
    """
    try:
        from obman_gen.objects import procedural
    except ImportError as exc:
        raise ImportError(f"the procedural object generators (obman_gen.objects.procedural) failed to import: {exc}") from exc
    declared = getattr(procedural, "GENERATOR_VERSION", None)
    if declared is not None:
        return str(declared)
    h = hashlib.sha256()
    for path in sorted(Path(procedural.__file__).parent.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    return "src-" + h.hexdigest()[:16]


def build_object_manifest(
    out_dir: str | os.PathLike,
    mesh_dir: str | os.PathLike,
    base_seed: int,
    per_category: int = 20,
    categories: Iterable[str] = DEFAULT_CATEGORIES,
    shapenet_root: str | os.PathLike | None = None,
    include_mug: bool = False,
    split_fractions: Sequence[float] = (0.7, 0.15, 0.15),
    max_per_category: int | None = None,
    *,
    face_budget: int = FACE_BUDGET,
    voxel_divisions: int = VOXEL_DIVISIONS,
    resume: bool = True,
    verbose: bool = True,
    mesh_sources: Sequence[MeshSource] = (),
) -> ManifestSummary:
    """Build every object and write ``objects.jsonl`` + ``rejected_objects.jsonl`` (see module doc).

    Args:
        out_dir: folder of the manifest files (e.g. ``manifests/``).
        mesh_dir: folder of the mesh files (e.g. ``assets/objects/``).
        base_seed: the run's base seed (non-negative int).
        per_category: procedural instances per category (0: none, e.g. ShapeNet only).
        categories: category names (``categories.CATEGORIES``); ``include_mug`` adds mug.
        shapenet_root: ShapeNetCore.v2 root; None for procedural objects only.
        split_fractions: (train, val, test) fractions, non-negative, summing to 1.
        max_per_category: at most this many ShapeNet models per category (first
            model ids in sorted order); None for all. Does not limit procedural ones.
        face_budget, voxel_divisions: ShapeNet repair settings (see ``validate.repair_mesh``).
        resume: reuse objects built by an earlier run with the same settings.
        mesh_sources: user mesh folders (``sources.parse_source``), every mesh at its real size.
        verbose: tqdm progress bar and a final summary line.
    """
    t0 = time.perf_counter()
    out_dir, mesh_dir = Path(out_dir), Path(mesh_dir)
    if int(base_seed) < 0:
        raise ValueError(f"base_seed must be a non-negative int, got {base_seed}")
    fractions = tuple(float(x) for x in split_fractions)
    if len(fractions) != 3 or min(fractions) < 0 or abs(sum(fractions) - 1.0) > 1e-6:
        raise ValueError(f"split_fractions must be 3 non-negative numbers summing to 1, got {split_fractions}")
    if int(per_category) < 0:
        raise ValueError(f"per_category must be >= 0, got {per_category}")
    cats = resolve_categories(categories, include_mug)
    if per_category == 0 and shapenet_root is None and not mesh_sources:
        raise ValueError("nothing to build: per_category=0, no shapenet_root and no objects.sources; set one of them")
    mesh_dir.mkdir(parents=True, exist_ok=True)
    mesh_dir_abs = mesh_dir.resolve()

    gen_version = _generator_version() if per_category else None
    # One builder per source: procedural instances, ShapeNet models, each user mesh folder.
    jobs = (_procedural_jobs(cats, per_category, base_seed, mesh_dir_abs, gen_version)
            + _shapenet_jobs(shapenet_root, cats, max_per_category, base_seed, mesh_dir_abs, face_budget,
                             voxel_divisions)
            + _mesh_folder_jobs(mesh_sources, base_seed, mesh_dir_abs, face_budget, voxel_divisions))
    records, rejected, n_reused, built_time = _run_jobs(jobs, mesh_dir_abs, resume, base_seed, fractions, verbose)
    splits = {s: sum(r["split"] == s for r in records) for s in SPLITS}
    header = {
        "format": "obman-gen objects",
        "version": MANIFEST_VERSION,
        "base_seed": int(base_seed),
        "mesh_dir": Path(os.path.relpath(mesh_dir_abs, out_dir.resolve())).as_posix(),
        "categories": list(cats) + sorted({j.category for j in jobs} - set(cats)),
        "split_fractions": list(fractions),
        "per_category": int(per_category),
        "shapenet_root": os.path.abspath(shapenet_root) if shapenet_root is not None else None,
        "max_per_category": max_per_category,
        "mesh_sources": [{"name": m.name, "path": str(m.path.resolve()), "layout": m.layout, "units": m.units,
                          "up_axis": m.up_axis} for m in mesh_sources],
        "repair_version": REPAIR_VERSION,
        "generator_version": gen_version,
        "n_objects": len(records),
        "splits": splits,
        "n_rejected": len(rejected),
    }
    lines = [json.dumps({HEADER_KEY: header})]
    lines += [json.dumps({k: r.get(k) for k in RECORD_FIELDS} | ({"params": r["params"]} if "params" in r else {}))
              for r in records]
    manifest_path = out_dir / "objects.jsonl"
    rejected_path = out_dir / "rejected_objects.jsonl"
    write_text(rejected_path, "".join(json.dumps(r) + "\n" for r in rejected))
    if not records:  # an empty manifest would only fail later, in grasps or render
        first = rejected[0] if rejected else None
        example = f" (e.g. {first['id']}: {first['reason']})" if first else ""
        raise NoUsableObjects(f"no usable objects: all {len(rejected)} candidates were rejected{example}; "
                              f"every reason is in {rejected_path}. {manifest_path} was not written")
    write_text(manifest_path, "\n".join(lines) + "\n")

    per_cat = {c: sum(r["category"] == c for r in records) for c in header["categories"]}
    per_src = {s: sum(r["source"] == s for r in records) for s in ("procedural", "shapenet", "mesh")
               if s != "mesh" or mesh_sources}
    summary = ManifestSummary(
        manifest_path, rejected_path, len(records), splits, per_cat, per_src, len(rejected), n_reused,
        time.perf_counter() - t0, {k: float(np.mean(v)) for k, v in sorted(built_time.items())},
        n_repair_warnings=sum(bool(r.get("repair_warnings")) for r in records),
    )
    if verbose:
        tqdm.write(str(summary))
    return summary
