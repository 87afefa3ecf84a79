"""Procedural objects for the ObMan categories: watertight, UV-mapped, real-world sized.

    >>> from obman_gen.objects.procedural import generate
    >>> from obman_gen.seeding import derive_rng
    >>> mesh = generate("bottle", derive_rng(0, "objects", "bottle/0"))

``generate(category, rng)`` returns a ``trimesh.Trimesh`` in metres, centred at
its bounding-box centre, whose largest extent lies in
``CATEGORIES[category].size_range_m``. It is closed, watertight, consistently
wound with outward normals, one body, a few hundred to ~4K faces.

Object frames (ShapeNet-like, +y up):

- bottle, bowl, can, jar, mug: axis of revolution +y, standing on their base
  (mug handle towards +x).
- knife: long axis +x (tip at +x, handle at -x), cutting edge towards -y, spine
  +y, flat sides facing +-z.
- cellphone: upright, long axis +y, screen facing +z, thickness along z.
- remote_control: long axis +y (IR end at +y), buttons facing +z.
- camera: upright, lens pointing +z, width along x, top (shutter, viewfinder) +y.

``mesh.metadata``: ``category``; ``params`` (sampled parameters, JSON-ready; also
``attempt`` and ``scale_correction``); ``vt`` (T,2) UVs in [0,1]; ``ft`` (F,3)
UV indices per face corner (seams duplicate UVs, never vertices);
``material_hint``; ``part_ids`` (F,) int; ``part_names`` (list, indexed by part id).

UV layouts (texture v up, all in [0,1]):

- bottle, bowl, can, jar: u = theta/2pi with (x, z) = r (cos theta, -sin theta),
  i.e. counter-clockwise seen from above, seam at +x duplicated in ``vt``; v = profile arc length normalised from the bottom centre (0) to the
  top centre (1) (:mod:`.revolve`). A can's pull tab maps into the small square
  [0,0.05]^2, which is the base's metal end on the body.
- mug: the body as above squeezed into v in [0,0.8]; the handle tube (u around
  the tube, v along it) in v in [0.8,1].
- cellphone, remote_control, knife, camera: box projection (:func:`.core.box_uv`):
  each face goes to the chart of its dominant normal; bottom row +z, -z, +x, -x,
  top row +y, -y, all at one texel density, none mirrored.

Parts (``part_names`` per category): bottle body/label/cap; bowl
outside/inside/foot; can label/end/tab; jar glass/label/lid; mug
outside/inside/handle; knife blade/handle/bolster/rivet; cellphone
frame/screen/back/bezel/camera_bump/lens/button/key; remote body/button/
power_button/ir_window; camera body/grip/lens_barrel/lens_glass/button/screen/flash.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import trimesh

from ..categories import CATEGORIES
from . import containers, camera, knife, slab
from .core import Built, box_uv

#: category -> builder (rng -> unvalidated :class:`Built`)
BUILDERS: dict[str, Callable[[np.random.Generator], Built]] = {
    "bottle": containers.bottle,
    "bowl": containers.bowl,
    "can": containers.can,
    "jar": containers.jar,
    "knife": knife.knife,
    "cellphone": slab.cellphone,
    "camera": camera.camera,
    "remote_control": slab.remote_control,
    "mug": containers.mug,
}

MAX_ATTEMPTS = 8
#: a face counts as degenerate below this area (m^2) or this height over its longest edge (m)
MIN_FACE_AREA = 1e-12
MIN_FACE_HEIGHT = 1e-8


class InvalidMesh(RuntimeError):
    """A sampled instance failed validation (the caller draws again from the same rng)."""


def category_names() -> tuple[str, ...]:
    """Categories with a procedural generator, in registry order."""
    return tuple(BUILDERS)


def _json_ready(value):
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    return str(value)


def finalize(built: Built, category: str) -> trimesh.Trimesh:
    """Centre, size-check, validate and package a built piece.

    Raises:
        InvalidMesh: if the mesh is not a clean closed single body.
    """
    p = built.piece
    v = p.vertices - 0.5 * (p.vertices.min(0) + p.vertices.max(0))
    lo, hi = CATEGORIES[category].size_range_m
    ext = float((v.max(0) - v.min(0)).max())
    # builders sample sizes inside the range; this only fixes rare overshoots by a few %
    scale = 1.0 if lo <= ext <= hi else float(np.clip(ext, lo * 1.0005, hi * 0.9995) / ext)
    v = v * scale
    faces = p.faces
    if built.uv == "box":
        vt, ft = box_uv(v, faces)
    else:
        vt, ft = p.vt, p.ft
    used_t, ft = np.unique(ft, return_inverse=True)  # drop unused UVs
    vt, ft = np.clip(vt[used_t], 0.0, 1.0), ft.reshape(-1, 3)

    mesh = trimesh.Trimesh(vertices=v, faces=faces, process=False, validate=False)
    problems = []
    if len(np.unique(faces)) != len(v):
        problems.append("unreferenced vertices")
    if np.any((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])):
        problems.append("repeated vertex in a face")
    area = mesh.area_faces
    longest = np.linalg.norm(
        v[faces] - v[np.roll(faces, 1, axis=1)], axis=2).max(axis=1)
    if area.min() < MIN_FACE_AREA or (2 * area / longest).min() < MIN_FACE_HEIGHT:
        problems.append(f"degenerate face (area {area.min():.2e} m^2, height {(2 * area / longest).min():.1e} m)")
    if not mesh.is_watertight:
        problems.append("not watertight")
    if not mesh.is_winding_consistent:
        problems.append("inconsistent winding")
    if not problems and mesh.volume <= 0:
        problems.append("non-positive volume")
    if not problems and mesh.body_count != 1:
        problems.append(f"{mesh.body_count} bodies")
    if problems:
        raise InvalidMesh(f"{category}: " + ", ".join(problems))

    params = dict(built.params)
    params["scale_correction"] = scale
    mesh.metadata.update(
        category=category,
        params=_json_ready(params),
        vt=vt,
        ft=ft.astype(np.int64),
        material_hint=built.material_hint,
        part_ids=p.part.astype(np.int64),
        part_names=list(built.part_names),
    )
    return mesh


def generate(category: str, rng: np.random.Generator) -> trimesh.Trimesh:
    """One procedural instance of ``category`` drawn from ``rng`` (deterministic per rng state).

    Args:
        category: one of :func:`category_names`.
        rng: the only source of randomness (e.g. :func:`obman_gen.seeding.derive_rng`).

    Returns:
        A validated ``trimesh.Trimesh`` (metres, object frame as in the module
        docstring) with metadata as described there.

    Raises:
        ValueError: unknown category.
        InvalidMesh: no valid instance in ``MAX_ATTEMPTS`` draws (should not happen).
    """
    if category not in BUILDERS:
        raise ValueError(f"no procedural generator for category {category!r}; valid: {', '.join(BUILDERS)}")
    last: Exception | None = None
    for attempt in range(MAX_ATTEMPTS):
        try:
            built = BUILDERS[category](rng)
            built.params["attempt"] = attempt
            return finalize(built, category)
        except (InvalidMesh, ValueError) as err:  # ValueError: a failed boolean in a builder
            last = err
    raise InvalidMesh(f"{category}: no valid instance in {MAX_ATTEMPTS} attempts; last error: {last}")


def _generator(category: str) -> Callable[[np.random.Generator], trimesh.Trimesh]:
    def gen(rng: np.random.Generator) -> trimesh.Trimesh:
        return generate(category, rng)

    gen.__name__ = f"generate_{category}"
    gen.__doc__ = f"``generate({category!r}, rng)``."
    return gen


#: category -> ``rng -> trimesh.Trimesh`` (same as :func:`generate` with the category bound)
GENERATORS: dict[str, Callable[[np.random.Generator], trimesh.Trimesh]] = {c: _generator(c) for c in BUILDERS}

__all__ = ["generate", "GENERATORS", "category_names", "InvalidMesh", "BUILDERS"]
