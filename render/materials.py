"""Principled-BSDF materials from :class:`obman_gen.scene.MaterialSpec`, cached by name.

Each material is one node tree (UV Map -> Image Texture -> Principled BSDF -> Output); the
texture link exists only when the spec carries a texture. ``pass_index`` is the spec's
segmentation label, which Cycles' Material Index pass returns exactly.

Texture convention: ``MaterialSpec.texture`` is an (H,W,3) uint8 sRGB image with row 0 at
the top; UV (0,0) is the texture's bottom-left corner (OBJ / OpenGL / Blender convention).
"""
from __future__ import annotations

import numpy as np

UV_LAYER = "UVMap"
SUBSURFACE_SCALE_M = 0.004  # mean free path scale for skin-like subsurface (the Blender default, 5 cm, is for big things)
SUBSURFACE_METHOD = "BURLEY"  # 3 views at 8 spp: random walk +0.5 CPU-s, Burley +0.15 CPU-s (measured)


def texture_pixels(tex: np.ndarray) -> np.ndarray:
    """(H,W,3|4) uint8 image, row 0 = top -> flat float32 RGBA in Blender's bottom-up order."""
    tex = np.asarray(tex)
    if tex.ndim == 2:
        tex = np.repeat(tex[..., None], 3, axis=2)
    h, w = tex.shape[:2]
    px = np.ones((h, w, 4), dtype=np.float32)
    scale = 1.0 / 255.0 if tex.dtype == np.uint8 else 1.0
    px[..., :3] = tex[::-1, :, :3] * scale
    return px.ravel()


def _remove_images(e) -> None:
    import bpy

    for img in (e.image, e.spare):
        if img is not None:
            bpy.data.images.remove(img)
    e.image = e.spare = None


class _Entry:
    __slots__ = ("material", "bsdf", "tex_node", "image", "spare", "texture")

    def __init__(self, material, bsdf, tex_node):
        self.material, self.bsdf, self.tex_node = material, bsdf, tex_node
        self.image = None  # the image the texture node shows
        self.spare = None  # the other buffer, written at the next texture change
        self.texture: np.ndarray | None = None  # a copy of the texture last written


class MaterialCache:
    """Materials keyed by ``MaterialSpec.name``; values are refreshed on every :meth:`get`.

    Materials a scene no longer uses go to a free pool and are renamed and reused for new
    names: with persistent data, every material created and removed leaks ~0.2 MB inside
    Cycles (measured, bpy 5.0.1: +70 MB over 300 samples with a new material name each),
    while recycled datablocks keep memory flat.
    """

    POOL_MAX = 64  # free materials kept for reuse; more are deleted

    def __init__(self, prefix: str):
        self.prefix = prefix
        self.entries: dict[str, _Entry] = {}
        self.free: list[_Entry] = []
        self._n_images = 0

    def _create(self, key: str) -> _Entry:
        import bpy

        mat = bpy.data.materials.new(f"{self.prefix}{key}")
        mat.use_fake_user = True  # pooled materials have no user: keep orphans_purge off them
        if mat.node_tree is None:  # bpy < 5.0: materials start without nodes
            mat.use_nodes = True
        nt = mat.node_tree
        nt.nodes.clear()
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        tex = nt.nodes.new("ShaderNodeTexImage")
        uv = nt.nodes.new("ShaderNodeUVMap")
        uv.uv_map = UV_LAYER
        tex.interpolation = "Linear"
        tex.extension = "REPEAT"
        nt.links.new(uv.outputs["UV"], tex.inputs["Vector"])
        nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
        bsdf.subsurface_method = SUBSURFACE_METHOD
        bsdf.inputs["Subsurface Scale"].default_value = SUBSURFACE_SCALE_M
        bsdf.inputs["Subsurface Radius"].default_value = (1.0, 0.35, 0.2)
        entry = _Entry(mat, bsdf, tex)
        self.entries[key] = entry
        return entry

    def _set_texture(self, e: _Entry, tex: np.ndarray | None) -> None:
        import bpy

        nt = e.material.node_tree
        link = [l for l in nt.links if l.to_socket == e.bsdf.inputs["Base Color"]]
        if tex is None:
            for l in link:
                nt.links.remove(l)
            return
        if not link:
            nt.links.new(e.tex_node.outputs["Color"], e.bsdf.inputs["Base Color"])
        if e.texture is not None and e.texture.shape == tex.shape and np.array_equal(e.texture, tex):
            return
        # Double buffering: write the new pixels into the image the node does *not* show and
        # switch the node to it. With persistent data Cycles never sees pixels rewritten in an
        # image it is using (measured, bpy 5.0.1), while creating a new image per change leaks
        # ~0.1 MB per sample inside Cycles; two images per material swapped keep memory flat.
        h, w = tex.shape[:2]
        spare = e.spare
        if spare is None or tuple(spare.size) != (w, h):
            if spare is not None:
                bpy.data.images.remove(spare)
            spare = bpy.data.images.new(f"{e.material.name}_tex{self._n_images}", w, h, alpha=False)
            self._n_images += 1
            spare.colorspace_settings.name = "sRGB"
            spare.use_fake_user = True  # the idle buffer has no user: keep orphans_purge off it
        spare.pixels.foreach_set(texture_pixels(tex))
        spare.update()
        e.tex_node.image = spare
        e.spare, e.image = e.image, spare
        e.texture = np.array(tex, copy=True)

    def get(self, spec, key: str | None = None):
        """The bpy material realising ``spec`` (created once per key, parameters refreshed)."""
        key = spec.name if key is None else key
        e = self.entries.get(key)
        if e is None and self.free:
            e = self.entries[key] = self.free.pop()
            e.material.name = f"{self.prefix}{key}"
        elif e is None:
            e = self._create(key)
        b = e.bsdf.inputs
        b["Base Color"].default_value = (*(float(c) for c in spec.base_color[:3]), 1.0)
        b["Roughness"].default_value = float(spec.roughness)
        b["Metallic"].default_value = float(spec.metallic)
        b["Specular IOR Level"].default_value = float(spec.specular)
        b["Transmission Weight"].default_value = float(spec.transmission)
        b["Subsurface Weight"].default_value = float(spec.subsurface)
        self._set_texture(e, spec.texture)
        label = int(spec.label)
        if not 0 <= label <= 255:
            raise ValueError(f"material {spec.name!r}: label {label} outside 0..255 (labels are stored as uint8)")
        e.material.pass_index = label
        return e.material

    def release_except(self, keys) -> None:
        """Move the materials whose keys are not in ``keys`` to the free pool (deleting beyond POOL_MAX)."""
        import bpy

        keys = set(keys)
        for k in [k for k in self.entries if k not in keys]:
            e = self.entries.pop(k)
            if len(self.free) < self.POOL_MAX:
                self.free.append(e)
                continue
            _remove_images(e)
            bpy.data.materials.remove(e.material)

    def clear(self) -> None:
        """Delete every material (and image) of this cache."""
        import bpy

        self.release_except(())
        for e in self.free:
            _remove_images(e)
            bpy.data.materials.remove(e.material)
        self.free = []
