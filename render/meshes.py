"""Mesh objects from :class:`obman_gen.scene.MeshSpec`, updated in place with ``foreach_set``.

One Blender object per ``MeshSpec.name``, at the identity transform (vertices are already
in the camera frame, which is the Blender world frame here). When a new spec has the same
faces as the cached one only the vertex positions are rewritten (~0.3 ms for a MANO-sized
mesh); a different topology clears and refills the geometry of the same mesh datablock.
"""
from __future__ import annotations

import numpy as np

from .materials import UV_LAYER


class _Entry:
    __slots__ = ("obj", "mesh", "faces", "n_verts", "materials", "face_material", "loop_uv", "smooth")

    def __init__(self, obj, mesh):
        self.obj, self.mesh = obj, mesh
        self.faces: np.ndarray | None = None
        self.n_verts = -1
        self.materials: list[int] = []  # as_pointer() of the slot materials
        self.face_material: np.ndarray | None = None
        self.loop_uv: np.ndarray | None = None
        self.smooth: bool | None = None


def loop_uvs(spec) -> np.ndarray | None:
    """(F*3, 2) float32 per-loop UVs of a spec, or None without UVs."""
    if spec.uv is None:
        return None
    uv = np.asarray(spec.uv, dtype=np.float32)
    idx = spec.faces if spec.face_uv is None else spec.face_uv
    idx = np.asarray(idx)
    if spec.face_uv is None and len(uv) != len(spec.vertices):
        raise ValueError(f"mesh {spec.name!r}: uv has {len(uv)} rows but no face_uv was given "
                         f"(per-vertex UVs need one row per vertex, {len(spec.vertices)})")
    return uv[idx].reshape(-1, 2)


class MeshCache:
    """Scene mesh objects keyed by ``MeshSpec.name``."""

    def __init__(self, scene, prefix: str):
        self.scene, self.prefix = scene, prefix
        self.entries: dict[str, _Entry] = {}
        self.rebuilds = 0  # topology (re)builds, for tests and benchmarks

    # -- geometry ---------------------------------------------------------------------------
    def _build(self, e: _Entry, verts: np.ndarray, faces: np.ndarray) -> None:
        me = e.mesh
        me.clear_geometry()
        nv, nf = len(verts), len(faces)
        me.vertices.add(nv)
        me.loops.add(3 * nf)
        me.polygons.add(nf)
        me.vertices.foreach_set("co", verts.ravel())
        me.loops.foreach_set("vertex_index", faces.ravel())
        me.polygons.foreach_set("loop_start", np.arange(0, 3 * nf, 3, dtype=np.int32))
        me.polygons.foreach_set("loop_total", np.full(nf, 3, dtype=np.int32))
        me.update(calc_edges=True)
        e.faces, e.n_verts = faces.copy(), nv
        e.face_material = e.loop_uv = e.smooth = None  # per-face data must be rewritten
        self.rebuilds += 1

    def update(self, spec, materials: list) -> object:
        """Create or update the object for ``spec``; ``materials`` are the bpy materials of ``spec.materials``."""
        import bpy

        e = self.entries.get(spec.name)
        if e is None:
            me = bpy.data.meshes.new(f"{self.prefix}{spec.name}")
            ob = bpy.data.objects.new(me.name, me)
            self.scene.collection.objects.link(ob)
            e = self.entries[spec.name] = _Entry(ob, me)
        me = e.mesh
        verts = np.ascontiguousarray(spec.vertices, dtype=np.float32)
        faces = np.ascontiguousarray(spec.faces, dtype=np.int32)
        if verts.ndim != 2 or verts.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"mesh {spec.name!r}: vertices must be (V,3) and faces (F,3), "
                             f"got {verts.shape} and {faces.shape}")
        if len(faces) and (faces.min() < 0 or faces.max() >= len(verts)):
            raise ValueError(f"mesh {spec.name!r}: face indices outside 0..{len(verts) - 1}")
        if e.faces is None or len(verts) != e.n_verts or not np.array_equal(faces, e.faces):
            self._build(e, verts, faces)
        else:
            me.vertices.foreach_set("co", verts.ravel())
            me.update()

        names = [m.as_pointer() for m in materials]  # identity: materials get renamed and recycled
        if names != e.materials:
            me.materials.clear()
            for m in materials:
                me.materials.append(m)
            e.materials = names
            e.face_material = None  # clearing the slots reset every face's material index to 0
        fm = np.zeros(len(faces), np.int32) if spec.face_material is None else \
            np.ascontiguousarray(spec.face_material, dtype=np.int32)
        if len(fm) != len(faces) or (len(fm) and (fm.min() < 0 or fm.max() >= len(materials))):
            raise ValueError(f"mesh {spec.name!r}: face_material must have one index in "
                             f"0..{len(materials) - 1} per face")
        if e.face_material is None or not np.array_equal(fm, e.face_material):
            me.polygons.foreach_set("material_index", fm)
            e.face_material = fm.copy()
        if e.smooth != bool(spec.smooth):
            me.polygons.foreach_set("use_smooth", np.full(len(faces), bool(spec.smooth)))
            e.smooth = bool(spec.smooth)

        luv = loop_uvs(spec)
        if luv is not None and (e.loop_uv is None or not np.array_equal(luv, e.loop_uv)):
            layer = me.uv_layers.get(UV_LAYER) or me.uv_layers.new(name=UV_LAYER)
            layer.data.foreach_set("uv", luv.ravel())
            e.loop_uv = luv.copy()
        elif luv is None and e.loop_uv is not None:
            layer = me.uv_layers.get(UV_LAYER)
            if layer is not None:
                me.uv_layers.remove(layer)
            e.loop_uv = None
        me.update()
        return e.obj

    def keep_only(self, names) -> None:
        """Delete the objects (and meshes) whose names are not in ``names``."""
        import bpy

        for n in [n for n in self.entries if n not in set(names)]:
            e = self.entries.pop(n)
            bpy.data.objects.remove(e.obj, do_unlink=True)
            bpy.data.meshes.remove(e.mesh)

    def clear(self) -> None:
        self.keep_only(())
