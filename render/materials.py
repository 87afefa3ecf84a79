"""Principled-BSDF materials from :class:`obman_gen.scene.MaterialSpec`, cached by name.

Each material is one node tree (UV Map -> Image Texture -> Principled BSDF -> Output); the
texture link exists only when the spec carries a texture. ``pass_index`` is the spec's
segmentation label, which Cycles' Material Index pass returns exactly.

Texture convention: ``MaterialSpec.texture`` is an (H,W,3) uint8 sRGB image with row 0 at
the top; UV (0,0) is the texture's bottom-left corner (OBJ / OpenGL / Blender convention).

Textures reach Cycles as image *files* with a new name per change (uncompressed PNG on the
engine's tmpfs directory). With persistent data Cycles caches a generated image's pixels by
datablock, so rewriting an image it has ever seen renders stale pixels, and a new datablock
can land on a freed one's address and hit the same cache entry (measured, bpy 5.0.1: every
dataset sample showed the first two objects' textures). File images are keyed by path.
"""
from __future__ import annotations

import os
import tempfile

import numpy as np

UV_LAYER = "UVMap"
SUBSURFACE_SCALE_M = 0.004  # mean free path scale for skin-like subsurface (the Blender default, 5 cm, is for big things)
SUBSURFACE_METHOD = "BURLEY"  # 3 views at 8 spp: random walk +0.5 CPU-s, Burley +0.15 CPU-s (measured)


def texture_uint8(tex: np.ndarray) -> np.ndarray:
    """(H,W,3) uint8 RGB from an (H,W), (H,W,3|4) uint8 or float [0,1] image."""
    tex = np.asarray(tex)
    if tex.ndim == 2:
        tex = np.repeat(tex[..., None], 3, axis=2)
    tex = tex[..., :3]
    if tex.dtype != np.uint8:
        tex = np.clip(np.rint(tex * 255.0), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(tex)


def _remove_image(img) -> None:
    """Delete a texture image datablock and its file."""
    import bpy

    path = bpy.path.abspath(img.filepath)
    bpy.data.images.remove(img)
    if path and os.path.isfile(path):
        os.remove(path)


def texture_digest(tex: np.ndarray) -> str:
    import hashlib

    tex = np.ascontiguousarray(tex)
    return hashlib.blake2b(tex.tobytes() + repr((tex.shape, tex.dtype.str)).encode(), digest_size=16).hexdigest()


class _Entry:
    __slots__ = ("material", "bsdf", "tex_node", "digest")

    def __init__(self, material, bsdf, tex_node):
        self.material, self.bsdf, self.tex_node = material, bsdf, tex_node
        self.digest: str | None = None  # content digest of the texture the node shows


class MaterialCache:
    """Materials keyed by ``MaterialSpec.name``; values are refreshed on every :meth:`get`.

    Materials a scene no longer uses go to a free pool and are renamed and reused for new
    names: with persistent data, every material created and removed leaks ~0.2 MB inside
    Cycles (measured, bpy 5.0.1: +70 MB over 300 samples with a new material name each),
    while recycled datablocks keep memory flat.
    """

    POOL_MAX = 64  # free materials kept for reuse; more are deleted

    def __init__(self, prefix: str, tmp_dir: str | None = None):
        self.prefix = prefix
        self.tmp_dir = tmp_dir or tempfile.mkdtemp(prefix="obman_gen_tex_")
        self.entries: dict[str, _Entry] = {}
        self.free: list[_Entry] = []
        self._n_images = 0
        # Texture images by content digest, shared by every material showing that texture
        # (a body atlas on two dozen part materials is one file): {digest: [image, users]}.
        self.images: dict[str, list] = {}
        self._digests: dict[int, tuple[np.ndarray, str]] = {}  # id(texture) -> digest, for one scene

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
        nt = e.material.node_tree
        link = [l for l in nt.links if l.to_socket == e.bsdf.inputs["Base Color"]]
        if tex is None:
            for l in link:
                nt.links.remove(l)
            return
        if not link:
            nt.links.new(e.tex_node.outputs["Color"], e.bsdf.inputs["Base Color"])
        memo = self._digests.get(id(tex))
        digest = memo[1] if memo is not None and memo[0] is tex else texture_digest(tex)
        self._digests[id(tex)] = (tex, digest)
        if digest == e.digest:
            return
        e.tex_node.image = self._acquire(tex, digest)
        self._release(e.digest)  # the previous render is done with it
        e.digest = digest

    def _acquire(self, tex: np.ndarray, digest: str):
        """The image showing ``tex`` (written and loaded once, however many materials use it)."""
        import bpy
        import cv2

        if digest in self.images:
            self.images[digest][1] += 1
            return self.images[digest][0]
        self._n_images += 1
        path = os.path.join(self.tmp_dir, f"{self.prefix}tex{self._n_images}.png")
        os.makedirs(self.tmp_dir, exist_ok=True)
        if not cv2.imwrite(path, texture_uint8(tex)[..., ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 0]):
            raise OSError(f"could not write the texture file {path}")
        img = bpy.data.images.load(path, check_existing=False)
        img.colorspace_settings.name = "sRGB"
        img.use_fake_user = True  # kept off orphans_purge until its last user lets go
        self.images[digest] = [img, 1]
        return img

    def _release(self, digest: str | None) -> None:
        if digest is None or digest not in self.images:
            return
        self.images[digest][1] -= 1
        if self.images[digest][1] <= 0:
            _remove_image(self.images.pop(digest)[0])

    def _drop_texture(self, e: _Entry) -> None:
        self._release(e.digest)
        e.digest = None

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
        self._digests = {}  # a new scene: its textures are new arrays
        for k in [k for k in self.entries if k not in keys]:
            e = self.entries.pop(k)
            if len(self.free) < self.POOL_MAX:
                self.free.append(e)
                continue
            self._drop_texture(e)
            bpy.data.materials.remove(e.material)

    def clear(self) -> None:
        """Delete every material (and image) of this cache."""
        import bpy

        self.release_except(())
        for e in self.free:
            self._drop_texture(e)
            bpy.data.materials.remove(e.material)
        self.free = []
