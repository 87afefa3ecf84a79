"""World lighting: 2nd-order spherical harmonics as an equirectangular environment, plus point lights.

SH convention (the one ObMan/SURREAL's ``sh.osl`` uses): 9 coefficients in the order
``L00, L1-1, L10, L11, L2-2, L2-1, L20, L21, L22`` on the real SH basis ``Y_lm`` of a
unit direction ``(x, y, z)`` in the Blender world frame (= the camera frame here:
x right, y up, z towards the viewer). SURREAL shades a surface of albedo ``a`` with
``a * E(n)``, E being Ramamoorthi & Hanrahan's irradiance ``E(n) = sum_l A_l L_lm Y_lm(n)``.
A Lambertian surface under an environment of radiance ``R(w)`` leaves with
``a / pi * E_R(n)``; so the environment radiance used here is
``R(w) = strength * pi * sum_lm L_lm Y_lm(w)`` (clamped at 0), which makes a diffuse
surface look as it did in ObMan. Pure ambient ``L00 = 1`` gives a uniform radiance of
``pi * 0.2821 = 0.886``.
"""
from __future__ import annotations

import numpy as np

# Real SH basis normalisation constants, l <= 2.
_C0 = 0.282095
_C1 = 0.488603
_C2 = 1.092548
_C20 = 0.315392
_C22 = 0.546274

ENV_WIDTH = 64
ENV_HEIGHT = 32


def sh_basis(dirs: np.ndarray) -> np.ndarray:
    """(N,3) unit directions -> (N,9) real SH basis values in the order L00, L1-1, L10, L11, L2-2, L2-1, L20, L21, L22."""
    x, y, z = dirs[:, 0], dirs[:, 1], dirs[:, 2]
    return np.stack([
        np.full_like(x, _C0),
        _C1 * y, _C1 * z, _C1 * x,
        _C2 * x * y, _C2 * y * z, _C20 * (3 * z * z - 1), _C2 * x * z, _C22 * (x * x - y * y),
    ], axis=1)


def as_rgb_coeffs(sh_coeffs: np.ndarray) -> np.ndarray:
    """(9,) grey or (9,3) RGB coefficients -> (9,3) float64."""
    c = np.asarray(sh_coeffs, dtype=np.float64)
    if c.shape == (9,):
        c = np.repeat(c[:, None], 3, axis=1)
    if c.shape != (9, 3):
        raise ValueError(f"sh_coeffs must have shape (9,) or (9,3), got {c.shape}")
    return c


def equirect_directions(width: int = ENV_WIDTH, height: int = ENV_HEIGHT) -> np.ndarray:
    """(H,W,3) unit world directions at the texel centres of an equirectangular image, row 0 = top.

    Blender's mapping: u = 0.5 - atan2(y, x) / (2 pi), v = 0.5 + asin(z) / pi with v = 0 at the
    image bottom (z is the world's up axis for the environment texture).
    """
    u = (np.arange(width) + 0.5) / width
    v = 1.0 - (np.arange(height) + 0.5) / height  # row 0 is the top of the image
    phi = (0.5 - u) * 2 * np.pi
    el = (v - 0.5) * np.pi
    phi, el = np.meshgrid(phi, el)
    return np.stack([np.cos(el) * np.cos(phi), np.cos(el) * np.sin(phi), np.sin(el)], axis=-1)


def sh_environment(sh_coeffs: np.ndarray, strength: float = 1.0,
                   width: int = ENV_WIDTH, height: int = ENV_HEIGHT) -> np.ndarray:
    """Equirectangular radiance image (H,W,3) float32, row 0 = top, of the SH lighting (see module doc)."""
    d = equirect_directions(width, height).reshape(-1, 3)
    rad = np.pi * strength * (sh_basis(d) @ as_rgb_coeffs(sh_coeffs))
    return np.clip(rad, 0.0, None).reshape(height, width, 3).astype(np.float32)


class WorldLighting:
    """Owns the scene's world (environment texture from SH) and its point lights; updated in place."""

    IMAGE_NAME = "obman_sh_environment"

    def __init__(self, scene, width: int = ENV_WIDTH, height: int = ENV_HEIGHT):
        import bpy

        self.scene = scene
        self.width, self.height = width, height
        world = bpy.data.worlds.new(f"{scene.name}_world")
        if world.node_tree is None:  # bpy < 5.0: worlds start without nodes
            world.use_nodes = True
        nt = world.node_tree
        nt.nodes.clear()
        tex = nt.nodes.new("ShaderNodeTexEnvironment")
        bg = nt.nodes.new("ShaderNodeBackground")
        out = nt.nodes.new("ShaderNodeOutputWorld")
        tex.interpolation = "Linear"
        tex.projection = "EQUIRECTANGULAR"
        nt.links.new(tex.outputs["Color"], bg.inputs["Color"])
        bg.inputs["Strength"].default_value = 1.0
        nt.links.new(bg.outputs["Background"], out.inputs["Surface"])
        # Importance map of the environment: 'AUTOMATIC' rebuilds a 1024-wide map whenever the
        # environment changes (~1 CPU-s per sample, measured); the SH lighting is smooth, 64 is plenty.
        world.cycles.sampling_method = "MANUAL"
        world.cycles.sample_map_resolution = max(64, width)
        scene.world = world
        self.world, self.tex_node, self.image, self.spare = world, tex, None, None
        self._n_images = 0
        self._last_env: np.ndarray | None = None
        self.lights: list = []  # bpy objects of point lights, reused

    def set_environment(self, radiance: np.ndarray) -> None:
        """(H,W,3) linear radiance, row 0 = top, as the world's environment image.

        Double-buffered: the pixels go into the image the world does not show, then the node
        switches to it. With persistent data (``render.use_persistent_data``) Cycles never sees
        pixels rewritten in an image it is using, and a new image per change slowly leaks
        memory inside Cycles (both measured, bpy 5.0.1).
        """
        import bpy

        if self._last_env is not None and np.array_equal(self._last_env, radiance):
            return
        h, w = radiance.shape[:2]
        spare = self.spare
        if spare is None or tuple(spare.size) != (w, h):
            if spare is not None:
                bpy.data.images.remove(spare)
            spare = bpy.data.images.new(f"{self.scene.name}_{self.IMAGE_NAME}_{self._n_images}", w, h,
                                        alpha=True, float_buffer=True)
            self._n_images += 1
            spare.colorspace_settings.name = "Linear Rec.709"
            spare.use_fake_user = True  # the idle buffer has no user: keep orphans_purge off it
        px = np.ones((h, w, 4), dtype=np.float32)
        px[..., :3] = radiance[::-1]  # Blender stores the bottom row first
        spare.pixels.foreach_set(px.ravel())
        spare.update()
        self.tex_node.image = spare
        self.spare, self.image = self.image, spare
        self._last_env = radiance.copy()

    def set_point_lights(self, point_lights) -> None:
        """[(position (3,) camera frame m, power W, (r,g,b))...]; reuses light objects, removes extras."""
        import bpy

        for k, (pos, watts, rgb) in enumerate(point_lights):
            if k == len(self.lights):
                data = bpy.data.lights.new(f"{self.scene.name}_point{k}", type="POINT")
                data.shadow_soft_size = 0.05
                ob = bpy.data.objects.new(data.name, data)
                self.scene.collection.objects.link(ob)
                self.lights.append(ob)
            ob = self.lights[k]
            ob.location = tuple(float(x) for x in np.asarray(pos, dtype=np.float64).ravel()[:3])
            ob.data.energy = float(watts)
            ob.data.color = tuple(float(c) for c in rgb)
        while len(self.lights) > len(point_lights):
            ob = self.lights.pop()
            data = ob.data
            bpy.data.objects.remove(ob, do_unlink=True)
            bpy.data.lights.remove(data)

    def apply(self, lighting) -> None:
        """Realise a :class:`obman_gen.scene.LightingSpec`."""
        self.set_environment(sh_environment(lighting.sh_coeffs, lighting.strength, self.width, self.height))
        self.set_point_lights(lighting.point_lights)

    def remove(self) -> None:
        import bpy

        self.set_point_lights([])
        if self.scene.world == self.world:
            self.scene.world = None
        bpy.data.worlds.remove(self.world)
        for img in (self.image, self.spare):
            if img is not None:
                bpy.data.images.remove(img)
        self.image = self.spare = None
