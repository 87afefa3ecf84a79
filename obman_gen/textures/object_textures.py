"""Procedural object textures per category and part, painted in the object's own UV layout.

    >>> mesh = generate("bottle", rng)                       # procedural object
    >>> tex = object_texture_for_mesh(mesh, rng, 512)        # (512,512,3) uint8
    >>> tex = object_texture("can", ["label", "end", "tab"], "metal", rng)   # without geometry

With the mesh's geometry (``vertices``, ``faces``, ``vt``, ``ft``, ``part_ids``)
every texel is painted as the part that covers it (UV triangles are
rasterised; where box-projection charts overlap, the outermost surface wins),
with solid noise evaluated at the texel's 3-D point — seamless, at physical
scale, for any atlas. Without geometry a default layout is assumed: revolved
categories get their parts as bands in v at the procedural generators'
typical positions (and a synthetic cylinder for 3-D noise); box-UV categories
get their main material over the whole texture.

Materials by category (see :mod:`.materials`): printed product labels with
bands, lettering, emblem, small print and barcode on bottles, cans and jars;
tinted glass; knurled caps; brushed aluminium can ends; ceramic glazes (with
optional bands, dots or speckle), unglazed feet, wood or plastic bowls; brushed
steel blades with a bright edge bevel, wood or plastic knife handles, brass or
steel rivets; phone frames in metal or plastic, glossy backs, black bezels,
dark screens with a faint UI; remote bodies with rubber buttons; camera bodies
with pebbled grips, ribbed lens barrels and coated lens glass.

:func:`body_texture` (clothing fabrics for the body) is re-exported from :mod:`.clothing`.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.ndimage import label as connected_labels

from . import materials as M
from .clothing import body_texture  # noqa: F401  (re-exported)
from .color import hsv_to_rgb, mix, to_uint8
from .labels import product_label
from .materials import Surface
from .noise import smoothstep
from .palettes import METALS, NEUTRALS, choice, glaze, metal, neutral, plastic_colour, saturated
from .uvraster import fill_background, rasterize_uv

__all__ = ["object_texture", "object_texture_for_mesh", "body_texture", "REVOLVED", "DEFAULT_BANDS"]

#: categories with revolved UVs (u = angle / 2pi, v = profile arc length)
REVOLVED = ("bottle", "bowl", "can", "jar", "mug")
#: default part bands in v (no geometry given), from the procedural generators' typical layouts
DEFAULT_BANDS: dict[str, list[tuple[str, float, float]]] = {
    "bottle": [("body", 0.0, 0.9), ("label", 0.2, 0.6), ("cap", 0.9, 1.0)],
    "bowl": [("foot", 0.0, 0.14), ("outside", 0.14, 0.54), ("inside", 0.54, 1.0)],
    "can": [("end", 0.0, 1.0), ("label", 0.2, 0.78)],
    "jar": [("glass", 0.0, 0.74), ("label", 0.27, 0.53), ("lid", 0.74, 1.0)],
    "mug": [("outside", 0.0, 0.43), ("inside", 0.43, 0.8), ("handle", 0.8, 1.0)],
}

Painter = Callable[[Surface, np.random.Generator], np.ndarray]


# --------------------------------------------------------------------------- per-part painters


def _label_painter(metallic_base=None) -> Painter:
    def paint(s: Surface, rng: np.random.Generator) -> np.ndarray:
        if len(s) == 0:
            return np.zeros((0, 3))
        r = np.median(np.hypot(s.P[:, 0], s.P[:, 2]))
        circ_mm = max(2 * np.pi * r * 1000, 20.0)
        y = s.P[:, 1] * 1000
        y0, y1 = float(y.min()), float(y.max())
        h_mm = max(y1 - y0, 5.0)
        px = float(np.clip(min(circ_mm, 2 * h_mm) / 1400, 0.15, 0.6))
        cv = product_label(rng, circ_mm, h_mm, px, metallic_base)
        col = cv.sample((s.uv[:, 0] % 1.0) * circ_mm, y - y0, wrap_x=True)
        # Paper/print has a little tooth; metallic print gets a faint brushing.
        return M.value_jitter(col, 0.015 * M.noise3d(rng, s.P, M.fine_cell(s, 0.5), order=1))
    return paint


def _glaze_decor(color, rng: np.random.Generator) -> Painter:
    """Outside of a bowl or mug: a glaze, sometimes with bands, dots or speckle."""
    kind = choice(rng, ["plain", "bands", "dots", "speckle", "dip"], [4, 2, 1, 2, 1])
    accent = glaze(rng) if rng.random() < 0.5 else saturated(rng)
    speck = 0.6 if kind == "speckle" else 0.0

    def paint(s: Surface, r: np.random.Generator) -> np.ndarray:
        c = M.ceramic(s, r, color, speckle=speck)
        if len(s) == 0 or kind in ("plain", "speckle"):
            return c
        y = s.P[:, 1]
        yn = (y - y.min()) / max(np.ptp(y), 1e-6)
        if kind == "bands":
            for _ in range(int(r.integers(1, 4))):
                y0, w = r.uniform(0.55, 0.95), r.uniform(0.02, 0.08)
                c = mix(c, np.broadcast_to(accent, c.shape), smoothstep(w, w * 0.7, np.abs(yn - y0)))
        elif kind == "dip":  # two-tone: the lower part dipped in a second glaze, wavy edge
            edge = r.uniform(0.3, 0.6) + 0.03 * np.sin(2 * np.pi * s.uv[:, 0] * r.integers(3, 9))
            c = mix(c, M.ceramic(s, r, accent), smoothstep(edge + 0.01, edge - 0.01, yn))
        else:  # dots on a lattice around the object
            rad = np.median(np.hypot(s.P[:, 0], s.P[:, 2]))
            pitch = r.uniform(0.008, 0.02)
            nu = max(6, int(round(2 * np.pi * rad / pitch)))
            row = np.floor(y / pitch)
            gu = ((s.uv[:, 0] * nu + 0.5 * (row % 2)) % 1.0) - 0.5
            gv = (y / pitch) % 1.0 - 0.5
            dot = smoothstep(0.28, 0.22, np.hypot(gu, gv))
            c = mix(c, np.broadcast_to(accent, c.shape), dot)
        return c
    return paint


def _knife_blade(steel) -> Painter:
    def paint(s: Surface, rng: np.random.Generator) -> np.ndarray:
        c = M.brushed_metal(s, rng, steel, axis=0)
        if len(s) == 0:
            return c
        edge = s.P[:, 1] - s.P[:, 1].min()  # cutting edge towards -y
        bevel = smoothstep(0.004, 0.0025, edge)
        c = mix(c, np.clip(c * 1.18 + 0.04, 0, 1), bevel)
        return c
    return paint


def _per_component(colors: Sequence, base: Callable) -> Callable:
    """Painter factory for parts made of separate islands (buttons): one colour per UV island."""
    def make(shape, mask_idx):
        def paint(s: Surface, rng: np.random.Generator) -> np.ndarray:
            if len(s) == 0:
                return np.zeros((0, 3))
            h, w = shape
            m = np.zeros(shape, bool)
            m.flat[mask_idx] = True
            lab, n = connected_labels(m)
            comp = lab.flat[mask_idx]
            pal = np.asarray([colors[int(rng.integers(len(colors)))] for _ in range(n + 1)])
            out = base(s, rng, (0.5, 0.5, 0.5)) / 0.5  # a unit-brightness texture
            return np.clip(out * pal[comp], 0, 1)
        return paint
    return make


def _style(category: str, hint: str, rng: np.random.Generator) -> dict[str, Painter | tuple]:
    """part name -> painter for one object instance (colours drawn once, so parts agree)."""
    h = hint or "plastic"
    P: dict[str, Painter | tuple] = {}
    if category == "bottle":
        if h == "glass":
            tint = np.asarray(choice(rng, [(0.80, 0.86, 0.84), (0.20, 0.42, 0.24), (0.42, 0.24, 0.08),
                                           (0.22, 0.36, 0.62)], [3, 3, 3, 1]))
            P["body"] = lambda s, r: M.glass(s, r, tint)
        else:
            col = np.asarray((0.82, 0.88, 0.93)) if rng.random() < 0.4 else plastic_colour(rng)
            P["body"] = lambda s, r: M.plastic(s, r, col)
        P["label"] = _label_painter()
        cap = metal(rng, ["gold", "silver", "steel"]) if (h == "glass" and rng.random() < 0.4) else plastic_colour(rng)
        P["cap"] = lambda s, r: M.knurled(s, r, cap, axis=1)
    elif category == "can":
        alu = np.asarray(METALS["aluminium"])
        P["label"] = _label_painter(metallic_base=alu)
        P["end"] = lambda s, r: M.brushed_metal(s, r, alu * 0.95, circular_about=1)
        P["tab"] = lambda s, r: M.polished_metal(s, r, alu)
    elif category == "jar":
        tint = np.asarray(choice(rng, [(0.86, 0.9, 0.88), (0.78, 0.85, 0.8), (0.55, 0.35, 0.18)], [5, 2, 1]))
        P["glass"] = lambda s, r: M.glass(s, r, tint)
        P["label"] = _label_painter()
        if rng.random() < 0.2:  # gingham lid cover
            c1, c2 = saturated(rng), np.asarray(NEUTRALS["white"])

            def gingham(s, r, c1=c1, c2=c2):
                pitch = r.uniform(0.004, 0.008)
                a = (np.floor(s.P[:, 0] / pitch) % 2) + (np.floor(s.P[:, 2] / pitch) % 2)
                base = np.where(a[:, None] == 0, c2, np.where(a[:, None] == 2, c1, mix(c1, c2, 0.5)))
                return M.value_jitter(base, 0.03 * M.noise3d(r, s.P, M.fine_cell(s, 0.4), order=1))
            P["lid"] = gingham
        else:
            lid = metal(rng, ["gold", "silver"]) if rng.random() < 0.4 else plastic_colour(rng)
            P["lid"] = lambda s, r: M.painted_metal(s, r, lid)
    elif category in ("bowl", "mug"):
        if h in ("ceramic",) or category == "mug":
            out_c = glaze(rng)
            in_c = out_c if rng.random() < 0.5 else np.asarray(NEUTRALS["white"])
            P["outside"] = _glaze_decor(out_c, rng)
            P["inside"] = lambda s, r: M.ceramic(s, r, in_c)
            P["handle"] = lambda s, r: M.ceramic(s, r, out_c)
            clay = np.asarray((0.78, 0.68, 0.55)) * rng.uniform(0.85, 1.05)
            P["foot"] = (lambda s, r: M.unglazed_clay(s, r, clay)) if rng.random() < 0.6 else \
                (lambda s, r: M.ceramic(s, r, out_c))
        elif h == "wood":
            base = hsv_to_rgb([rng.uniform(0.05, 0.09), rng.uniform(0.45, 0.7), rng.uniform(0.35, 0.75)])
            for part in ("outside", "inside", "foot"):
                P[part] = lambda s, r: M.wood(s, r, base, grain_axis=0)
        else:
            col = plastic_colour(rng)
            for part in ("outside", "inside", "foot"):
                P[part] = lambda s, r: M.plastic(s, r, col)
    elif category == "knife":
        steel = metal(rng, ["steel", "silver", "dark_steel"])
        P["blade"] = _knife_blade(steel)
        kind = choice(rng, ["wood", "black", "colour"], [4, 4, 2])
        if kind == "wood":
            P["handle"] = lambda s, r: M.wood(s, r, None, grain_axis=0)
        else:
            hc = neutral(rng, ["black", "charcoal"]) if kind == "black" else saturated(rng)
            P["handle"] = lambda s, r: M.plastic(s, r, hc)
        P["bolster"] = lambda s, r: M.polished_metal(s, r, steel * 1.05)
        rv = metal(rng, ["brass", "steel", "silver"])
        P["rivet"] = lambda s, r: M.polished_metal(s, r, rv)
    elif category == "cellphone":
        frame = metal(rng, ["silver", "space_grey", "gold", "rose_gold", "dark_steel"]) if rng.random() < 0.6 \
            else plastic_colour(rng)
        back = frame if rng.random() < 0.4 else (
            neutral(rng, ["black", "white", "charcoal"]) if rng.random() < 0.6 else M.tinted(saturated(rng), sat=0.6))
        bezel = np.asarray(NEUTRALS["black"]) if rng.random() < 0.85 else np.asarray(NEUTRALS["white"])
        P["frame"] = lambda s, r: M.brushed_metal(s, r, frame, axis=1)
        P["back"] = lambda s, r: M.plastic(s, r, back, 0.015)
        P["bezel"] = lambda s, r: M.plastic(s, r, bezel, 0.01)
        P["screen"] = lambda s, r: M.screen(s, r, normal_axis=2, up_axis=1)
        P["camera_bump"] = lambda s, r: M.plastic(s, r, np.asarray(back) * 0.85, 0.015)
        P["lens"] = lambda s, r: M.lens_glass(s, r, axis=2)
        P["button"] = lambda s, r: M.brushed_metal(s, r, frame, axis=1)
        P["key"] = lambda s, r: M.plastic(s, r, NEUTRALS["charcoal"])
    elif category == "remote_control":
        body = neutral(rng, ["black", "charcoal", "grey", "light_grey", "white"])
        P["body"] = lambda s, r: M.plastic(s, r, body)
        dark = np.mean(body) < 0.4
        greys = [NEUTRALS["grey"], NEUTRALS["light_grey"]] if dark else [NEUTRALS["charcoal"], NEUTRALS["grey"]]
        colours = list(greys) * 4 + [saturated(rng, 0.0), saturated(rng, 0.33), saturated(rng, 0.15),
                                     saturated(rng, 0.6)]
        P["button"] = ("components", colours, M.rubber)
        P["power_button"] = lambda s, r: M.rubber(s, r, (0.75, 0.08, 0.06))
        P["ir_window"] = lambda s, r: M.plastic(s, r, (0.10, 0.02, 0.03), 0.01)
    elif category == "camera":
        two_tone = rng.random() < 0.3
        body = neutral(rng, ["black", "charcoal"]) if rng.random() < 0.65 else metal(rng, ["silver", "steel"])
        top = metal(rng, ["silver", "aluminium"])

        def body_paint(s, r, body=body, top=top):
            c = M.plastic(s, r, body, 0.02)
            if two_tone and len(s):
                y = s.P[:, 1]
                cut = y.min() + 0.7 * np.ptp(y)
                c = np.where((y > cut)[:, None], M.brushed_metal(s, r, top, axis=0), c)
            return c
        P["body"] = body_paint
        grip = neutral(rng, ["black", "charcoal"]) if rng.random() < 0.8 else np.asarray((0.35, 0.22, 0.14))
        P["grip"] = lambda s, r: M.leatherette(s, r, grip)
        P["lens_barrel"] = lambda s, r: M.ribbed(s, r, NEUTRALS["black"], axis=2)
        P["lens_glass"] = lambda s, r: M.lens_glass(s, r, axis=2)
        btn = metal(rng, ["silver", "steel"]) if rng.random() < 0.6 else np.asarray((0.7, 0.08, 0.06))
        P["button"] = lambda s, r: M.polished_metal(s, r, btn)
        P["screen"] = lambda s, r: M.screen(s, r, normal_axis=2, up_axis=1, on=r.random() < 0.5, ui="camera")
        P["flash"] = lambda s, r: M.plastic(s, r, (0.9, 0.9, 0.86), 0.01)
    return P


def _fallback(hint: str, rng: np.random.Generator) -> Painter:
    """Painter for a part no category style names, by material hint."""
    h = hint or "plastic"
    if h == "metal":
        c = metal(rng)
        return lambda s, r: M.brushed_metal(s, r, c, axis=int(r.integers(3)))
    if h == "glass":
        return lambda s, r: M.glass(s, r, (0.84, 0.88, 0.86))
    if h == "ceramic":
        c = glaze(rng)
        return lambda s, r: M.ceramic(s, r, c)
    if h == "wood":
        return lambda s, r: M.wood(s, r, None, grain_axis=0)
    if h == "screen":
        return lambda s, r: M.screen(s, r)
    if h == "rubber":
        c = neutral(rng, ["black", "charcoal", "grey"])
        return lambda s, r: M.rubber(s, r, c)
    c = plastic_colour(rng)
    return lambda s, r: M.plastic(s, r, c)


# --------------------------------------------------------------------------- texel geometry


def _face_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-20)


def _texels_from_mesh(vertices, faces, vt, ft, part_ids, size):
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fn = _face_normals(v, f)
    vt = np.asarray(vt, dtype=np.float64)
    ft = np.asarray(ft, dtype=np.int64)
    if vt.size and (vt.min() < 0.0 or vt.max() > 1.0):
        # Tiled UVs (common in ShapeNet): move each triangle into the unit square by whole
        # tiles, as a repeating sampler sees it (triangles across a tile edge are clipped).
        corners = vt[ft]
        corners = corners - np.floor(corners.min(axis=1, keepdims=True))
        vt, ft = corners.reshape(-1, 2), np.arange(3 * len(ft)).reshape(-1, 3)
    # Outermost surface wins where UV charts overlap (box projection of stepped shapes).
    key = np.einsum("fkc,fc->fk", v[f], fn)
    r = rasterize_uv(vt, ft, size, priority=key)
    P = r.interpolate(v, f)
    N = fn[r.face]
    parts = np.zeros(len(r.face), dtype=np.int64) if part_ids is None else np.asarray(part_ids)[r.face]
    t3 = v[f]
    a3 = 0.5 * np.linalg.norm(np.cross(t3[:, 1] - t3[:, 0], t3[:, 2] - t3[:, 0]), axis=1).sum()
    t2 = vt[ft]
    a2 = 0.5 * np.abs(np.cross(t2[:, 1] - t2[:, 0], t2[:, 2] - t2[:, 0])).sum()
    mm = 1000.0 * np.sqrt(a3 / max(a2, 1e-12)) / size
    return r, P, N, parts, float(mm)


def _texels_default(category: str, part_names: list[str], size: int):
    """No geometry: the whole texture; revolved categories as a synthetic cylinder with v bands."""
    from .uvraster import UVRaster

    rows, cols = np.divmod(np.arange(size * size), size)
    r = UVRaster((size, size), rows, cols, np.zeros(size * size, dtype=np.int64), np.zeros((size * size, 3)))
    uv = r.uv
    parts = np.zeros(len(rows), dtype=np.int64)
    if category in REVOLVED:
        rad, height = 0.035, 0.2
        th = 2 * np.pi * uv[:, 0]
        P = np.stack([rad * np.cos(th), uv[:, 1] * height, -rad * np.sin(th)], axis=1)
        N = np.stack([np.cos(th), np.zeros_like(th), -np.sin(th)], axis=1)
        for name, v0, v1 in DEFAULT_BANDS.get(category, []):
            if name in part_names:
                parts[(uv[:, 1] >= v0) & (uv[:, 1] < v1 + (1e-9 if v1 >= 1 else 0))] = part_names.index(name)
        mm = 1000.0 * 2 * np.pi * rad / size
    else:
        P = np.stack([uv[:, 0] * 0.2, uv[:, 1] * 0.2, np.zeros(len(uv))], axis=1)
        N = np.tile([0.0, 0.0, 1.0], (len(uv), 1))
        mm = 200.0 / size
    return r, P, N, parts, mm


# --------------------------------------------------------------------------- public API


def object_texture(category: str, part_names: Sequence[str] | None, material_hint: str | None,
                   rng: np.random.Generator, size: int = 512, *, vertices=None, faces=None, vt=None, ft=None,
                   part_ids=None) -> np.ndarray:
    """A procedural texture for one object, (size, size, 3) uint8 sRGB.

    Args:
        category: ObMan category ('bottle', 'can', 'knife'…); unknown categories
            are painted by ``material_hint`` alone.
        part_names: the mesh's part names (``mesh.metadata['part_names']``);
            None or empty: one part, 'body'.
        material_hint: 'plastic', 'metal', 'glass', 'ceramic', 'wood'…
        rng: the only source of randomness.
        size: texture side in texels.
        vertices, faces, vt, ft, part_ids: the mesh geometry, UVs and per-face
            part ids; give all of vertices/faces/vt/ft to paint each texel by
            its own part and 3-D point (recommended). Without them a default
            layout is used (module docstring).

    Returns:
        (size, size, 3) uint8; texels no UV triangle covers repeat the nearest covered texel.
    """
    names = list(part_names) if part_names else ["body"]
    have_geo = all(x is not None for x in (vertices, faces, vt, ft))
    if have_geo:
        r, P, N, parts, mm = _texels_from_mesh(vertices, faces, vt, ft, part_ids, size)
        if part_ids is not None and len(np.asarray(part_ids)) != len(np.asarray(faces)):
            raise ValueError(f"part_ids has {len(np.asarray(part_ids))} entries for {len(np.asarray(faces))} faces")
    else:
        r, P, N, parts, mm = _texels_default(category, names, size)
    style = _style(category, material_hint or "plastic", rng)
    uv = r.uv
    out = np.zeros((len(P), 3))
    for pid, name in enumerate(names):
        sel = np.flatnonzero(parts == pid)
        if len(sel) == 0:
            continue
        painter = style.get(name)
        if painter is None:
            painter = _fallback(material_hint, rng)
        elif isinstance(painter, tuple):  # per-island colours (buttons)
            _, colours, base = painter
            painter = _per_component(colours, base)(r.shape, r.rows[sel] * r.shape[1] + r.cols[sel])
        surf = Surface(P[sel], N[sel], uv[sel], mm)
        out[sel] = painter(surf, rng)
    img = r.to_image(out.astype(np.float32))
    if have_geo:
        img = fill_background(img, r.mask)
    return to_uint8(img)


def object_texture_for_mesh(mesh, rng: np.random.Generator, size: int = 512, category: str | None = None
                            ) -> np.ndarray:
    """:func:`object_texture` for a ``trimesh.Trimesh`` carrying obman-gen's metadata
    (``category``, ``vt``, ``ft``, ``part_ids``, ``part_names``, ``material_hint``), as made by
    :func:`obman_gen.objects.procedural.generate` or the object library.

    Raises:
        ValueError: the mesh has no UVs.
    """
    md = getattr(mesh, "metadata", {}) or {}
    vt, ft = md.get("vt"), md.get("ft")
    if vt is None or ft is None:
        raise ValueError("the mesh has no UV coordinates (metadata 'vt'/'ft'); cannot texture it")
    cat = category or md.get("category", "")
    return object_texture(cat, md.get("part_names"), md.get("material_hint"), rng, size,
                          vertices=mesh.vertices, faces=mesh.faces, vt=vt, ft=ft, part_ids=md.get("part_ids"))
