"""Rounded slabs with raised features: cellphone and remote control.

Object frames: long axis +y, front (screen or buttons) facing +z, thickness
along z (the back lies at low z). UVs: box projection (:func:`.core.box_uv`),
six charts (front, back, right, left, top, bottom) at one texel density, so the
front chart holds the screen/button face undistorted.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .core import Built, Piece, choice, circle_loop, loft, rounded_edge_profile, rounded_rect_loop, uniform, union

Loop2D = Callable[[float], np.ndarray]  # inset (m) -> (M,2) outline


def layered_slab(outline: Loop2D, layers: list[tuple[float, float]]) -> np.ndarray:
    """(n,M,3) loops along +z, one per ``(z, inset)``, for :func:`.core.loft`."""
    out = []
    for z, inset in layers:
        xy = outline(inset)
        out.append(np.column_stack([xy, np.full(len(xy), z)]))
    return np.stack(out)


def raised_button(outline: Loop2D, centre: tuple[float, float], z_base: float, height: float,
                  embed: float = 0.001, part: int = 0) -> Piece:
    """A key standing on a surface at ``z_base``: straight wall, rounded-off top edge.

    Args:
        outline: inset -> (M,2) key outline centred at the origin (metres).
        centre: (x, y) of the key; z_base: surface height under it; height: how far
            it stands proud; embed: depth sunk below the surface so the union overlaps.
    """
    e = min(0.35 * height, 0.0006)
    layers = [(z_base - embed, 0.0), (z_base + height - e, 0.0), (z_base + height, e)]
    loops = layered_slab(outline, layers)
    loops[:, :, 0] += centre[0]
    loops[:, :, 1] += centre[1]
    return loft(loops, strip_part=part)


def _rrect(hw: float, hh: float, r: float, n_corner: int = 3, n_edge: int = 0) -> Loop2D:
    return lambda d: rounded_rect_loop(hw - d, hh - d, r - d, n_corner, n_edge, min_radius=0.0003)


def _circle(r: float, n: int = 12) -> Loop2D:
    return lambda d: circle_loop(r - d, n)


# ---------------------------------------------------------------- cellphone

PHONE_PARTS = ["frame", "screen", "back", "bezel", "camera_bump", "lens", "button", "key"]
_FRAME, _SCREEN, _BACK, _BEZEL, _BUMP, _LENS, _BUTTON, _KEY = range(8)


def _side_button(y: float, length: float, z: float, height: float, protrude: float, half_w: float,
                 side: int) -> Piece:
    """Button on the long side x = side * half_w, a rounded bar along y."""
    yz = rounded_rect_loop(length / 2, height / 2, height * 0.45, 3, 0)
    loops = np.stack([np.column_stack([np.full(len(yz), x), yz[:, 0] + y, yz[:, 1] + z])
                      for x in (side * (half_w - 0.0012), side * (half_w + protrude))])
    return loft(loops, strip_part=_BUTTON)


def cellphone(rng: np.random.Generator) -> Built:
    """A smartphone (screen, rounded/bevelled edges, camera bump, side buttons) or a keypad phone.

    Parts: 0 frame, 1 screen, 2 back, 3 bezel, 4 camera bump, 5 lens, 6 side button, 7 key.
    """
    style = choice(rng, ["smartphone", "keypad"], [4, 1])
    if style == "smartphone":
        H = uniform(rng, 0.115, 0.168)
        W = H * uniform(rng, 0.45, 0.52)
        D = uniform(rng, 0.0068, 0.0105)
        r = W * uniform(rng, 0.08, 0.20)
    else:
        H = uniform(rng, 0.112, 0.135)
        W = uniform(rng, 0.044, 0.054)
        D = uniform(rng, 0.011, 0.019)
        r = W * uniform(rng, 0.10, 0.30)
    edge = choice(rng, ["round", "flat", "bevel"], [3, 2, 1])
    if edge == "round":
        rb = rt = D * uniform(rng, 0.25, 0.45)
    elif edge == "flat":
        rb = rt = uniform(rng, 0.0004, 0.001)
    else:
        rb = rt = D * uniform(rng, 0.15, 0.3)
    outline = _rrect(W / 2, H / 2, r, 6, 2)
    layers = rounded_edge_profile(D, rb, rt, n_round=3, chamfer=edge == "bevel")
    if style == "smartphone":
        side = rt + uniform(rng, 0.0008, 0.004)
        top, bot = side + uniform(rng, 0.0, 0.012), side + uniform(rng, 0.0, 0.012)
    else:
        side = rt + uniform(rng, 0.003, 0.006)
        top = side + uniform(rng, 0.002, 0.008)
        bot = H - top - H * uniform(rng, 0.30, 0.42)
    sh_w, sh_h = W / 2 - side, (H - top - bot) / 2
    sy = (bot - top) / 2
    screen = rounded_rect_loop(sh_w, sh_h, r - side, 6, 2, min_radius=0.0005) + [0.0, sy]
    loops = layered_slab(outline, layers)
    loops = np.concatenate([loops, np.column_stack([screen, np.full(len(screen), D)])[None]])
    strip = np.full(len(loops) - 1, _FRAME)
    strip[-1] = _BEZEL if style == "smartphone" else _FRAME
    body = loft(loops, strip_part=strip, cap_part=(_BACK, _SCREEN))
    pieces = [body]
    params: dict = dict(style=style, height=H, width=W, depth=D, corner_radius=r, edge=edge,
                        edge_radius=rt, bezel_side=side, bezel_top=top, bezel_bottom=bot)

    # camera bump on the back (z < 0), inside the flat back region
    flat_hw, flat_hh = W / 2 - rb, H / 2 - rb
    bump_style = choice(rng, ["corner", "strip", "pill", "none"], [4, 2, 2, 1])
    n_lens = int(rng.integers(1, 4))
    lens_r = uniform(rng, 0.0028, 0.0065) if style == "smartphone" else uniform(rng, 0.002, 0.004)
    bump_h = uniform(rng, 0.0006, 0.0022) if bump_style != "none" else 0.0
    margin = uniform(rng, 0.004, 0.010)
    pitch = 2.3 * lens_r
    if bump_style == "strip":
        bw, bh = 2 * flat_hw - 2 * margin, 2 * lens_r + 0.005
        bx, by = 0.0, flat_hh - margin - bh / 2
        lens_xy = [((k - (n_lens - 1) / 2) * pitch, by) for k in range(n_lens)]
    else:
        vertical = bump_style == "pill" or rng.random() < 0.5
        span = (n_lens - 1) * pitch + 2 * lens_r + 0.004
        bw, bh = (2 * lens_r + 0.004, span) if vertical else (span, 2 * lens_r + 0.004)
        if bump_style == "corner" and n_lens == 3:
            bw = bh = 2 * pitch + 0.004
        sx = choice(rng, ["left", "centre", "right"], [2, 1 if bump_style == "pill" else 0, 2])
        bx = {"left": -1, "centre": 0, "right": 1}[sx] * (flat_hw - margin - bw / 2)
        by = flat_hh - margin - bh / 2
        if bump_style == "corner" and n_lens == 3:
            lens_xy = [(bx - pitch / 2, by + pitch / 2), (bx - pitch / 2, by - pitch / 2), (bx + pitch / 2, by)]
        else:
            lens_xy = [(bx + (0 if vertical else (k - (n_lens - 1) / 2) * pitch),
                        by + ((k - (n_lens - 1) / 2) * pitch if vertical else 0)) for k in range(n_lens)]
    bw, bh = min(bw, 2 * flat_hw - 0.002), min(bh, 2 * flat_hh - 0.002)
    if bump_style != "none":
        br = min(bw, bh) * (0.5 if bump_style == "pill" else uniform(rng, 0.2, 0.45))
        bump = raised_button(_rrect(bw / 2, bh / 2, br, 5, 1), (bx, by), 0.0, bump_h, 0.0008, _BUMP)
        pieces.append(bump.transformed(np.diag([1.0, -1.0, -1.0]), (0.0, 2 * by, 0.0)))
    lens_h = uniform(rng, 0.0003, 0.0012)
    for x, y in lens_xy:
        lens = raised_button(_circle(lens_r, 16), (x, y), bump_h, lens_h, 0.0006, _LENS)
        pieces.append(lens.transformed(np.diag([1.0, -1.0, -1.0]), (0.0, 2 * y, 0.0)))
    params.update(bump_style=bump_style, bump_height=bump_h, bump_x=bx, bump_y=by, bump_width=bw, bump_length=bh,
                  n_lens=n_lens, lens_radius=lens_r, lens_height=lens_h)

    # side buttons on the straight wall
    bz = 0.5 * D  # keeps the buttons' inner ends inside even fully rounded edges
    prot = uniform(rng, 0.0003, 0.0008)
    power_y = H * uniform(rng, 0.05, 0.25)
    pieces.append(_side_button(power_y, uniform(rng, 0.008, 0.018), D / 2, bz, prot, W / 2, +1))
    vol_side = -1 if rng.random() < 0.6 else +1
    vol_y = H * uniform(rng, 0.15, 0.32) if vol_side < 0 else power_y + H * uniform(rng, 0.12, 0.2)
    if rng.random() < 0.5:
        pieces.append(_side_button(vol_y, uniform(rng, 0.02, 0.035), D / 2, bz, prot, W / 2, vol_side))
    else:
        for k in (0, 1):
            pieces.append(_side_button(vol_y - k * 0.014, 0.011, D / 2, bz, prot, W / 2, vol_side))
    params.update(button_protrusion=prot, power_y=power_y, volume_side=vol_side, volume_y=vol_y)

    if style == "keypad":
        kx0, kx1 = -W / 2 + side, W / 2 - side
        ky1 = -H / 2 + bot - 0.003
        ky0 = -H / 2 + max(rt, 0.003) + 0.004
        key_h = uniform(rng, 0.0005, 0.0012)
        rows = 5
        pitch_x, pitch_y = (kx1 - kx0) / 3, (ky1 - ky0) / rows
        kw, kh = 0.8 * pitch_x, 0.75 * pitch_y
        shape = _rrect(kw / 2, kh / 2, min(kw, kh) * uniform(rng, 0.2, 0.5), 3, 0)
        for i in range(rows - 1):
            for j in range(3):
                c = (kx0 + (j + 0.5) * pitch_x, ky0 + (i + 0.5) * pitch_y)
                pieces.append(raised_button(shape, c, D, key_h, 0.0006, _KEY))
        # top row: two soft keys around a round navigation key
        yc = ky0 + (rows - 0.5) * pitch_y
        nav_r = min(0.45 * pitch_y, 0.45 * pitch_x)
        pieces.append(raised_button(_circle(nav_r, 16), (0.0, yc), D, key_h * 1.2, 0.0006, _KEY))
        soft = _rrect(0.32 * pitch_x, 0.3 * pitch_y, 0.1 * pitch_y, 3, 0)
        for j in (-1, 1):
            pieces.append(raised_button(soft, (j * pitch_x, yc), D, key_h, 0.0006, _KEY))
        params.update(key_height=key_h, key_rows=rows)
    return Built(union(pieces), params, "plastic", PHONE_PARTS, uv="box")


# ---------------------------------------------------------------- remote control

REMOTE_PARTS = ["body", "button", "power_button", "ir_window"]
_RBODY, _RBUTTON, _RPOWER, _RIR = range(4)


def remote_control(rng: np.random.Generator) -> Built:
    """A remote control: long slab, tapered thickness, rounded ends, raised buttons.

    Parts: 0 body, 1 button, 2 power button, 3 IR window (the +y end).
    """
    style = choice(rng, ["tv", "minimal", "dense"], [3, 2, 1])
    L = uniform(rng, 0.150, 0.215) if style != "minimal" else uniform(rng, 0.145, 0.175)
    W = uniform(rng, 0.038, 0.056) if style != "minimal" else uniform(rng, 0.032, 0.042)
    t_bot = uniform(rng, 0.016, 0.026) if style != "minimal" else uniform(rng, 0.010, 0.016)
    t_top = t_bot * uniform(rng, 0.6, 1.0)
    hump = t_bot * uniform(rng, 0.0, 0.15)  # battery bulge in the lower third
    w_top = W * uniform(rng, 0.88, 1.08)
    re = 0.5 * min(W, w_top) * uniform(rng, 0.35, 0.65)
    rc = 0.5 * min(t_bot, t_top) * uniform(rng, 0.45, 0.9)

    def half_t(y: float) -> float:
        s = (y + L / 2) / L
        return 0.5 * (t_bot + (t_top - t_bot) * s + hump * np.exp(-(((s - 0.22) / 0.15) ** 2)))

    def half_w(y: float) -> float:
        return 0.5 * (W + (w_top - W) * (y + L / 2) / L)

    phis = np.linspace(0.0, np.pi / 2, 5)
    y_lo = [-L / 2 + re * (1 - np.sin(p)) for p in phis[::-1]]  # increasing y, end first
    y_mid = list(np.linspace(-L / 2 + re, L / 2 - re, max(int((L - 2 * re) / 0.012), 2) + 1)[1:-1])
    y_hi = [L / 2 - re * (1 - np.sin(p)) for p in phis]
    ys = y_lo + y_mid + y_hi
    loops = []
    for y in ys:
        d = max(0.0, (-L / 2 + re) - y, y - (L / 2 - re))
        f = np.sqrt(max(re**2 - d**2, 0.0))
        a = half_w(y) - re + f
        b = half_t(y) * (0.62 + 0.38 * f / re)
        xz = rounded_rect_loop(a, b, min(rc, 0.95 * min(a, b)), 5, 1)
        loops.append(np.column_stack([xz[:, 0], np.full(len(xz), y), xz[:, 1] + half_t(y)]))
    strip = np.full(len(ys) - 1, _RBODY)
    strip[-3:] = _RIR
    body = loft(np.stack(loops), strip_part=strip)

    # button field: flat top region between the end roundings
    x_max = min(half_w(y) for y in (-L / 2 + re, L / 2 - re)) - rc - 0.002
    y0, y1 = -L / 2 + re + 0.004, L / 2 - re - 0.004
    top = lambda y: 2 * half_t(y)  # noqa: E731 - height of the flat top at y
    bh = uniform(rng, 0.0008, 0.0022)
    pieces = [body]

    def key(shape: Loop2D, x: float, s: float, part: int = _RBUTTON, h: float = bh) -> None:
        y = y0 + s * (y1 - y0)
        pieces.append(raised_button(shape, (x, y), top(y), h, 0.0012, part))

    span_y = y1 - y0
    power_r = min(uniform(rng, 0.003, 0.0055), 0.45 * x_max)
    key(_circle(power_r, 12), x_max * uniform(rng, -0.6, 0.6), 0.96, _RPOWER)
    if style == "tv":
        cols, rows = 3, 4
        kw, kh = 1.6 * x_max / cols, min(0.2 * span_y / rows, 0.011)
        shape = _rrect(kw / 2, kh / 2, min(kw, kh) * 0.35)
        for i in range(rows):
            for j in range(cols):
                key(shape, (j - 1) * 2 * x_max / cols, 0.05 + i * 0.26 / (rows - 1))
        for j in (-1, 1):  # volume / channel rockers
            key(_rrect(0.18 * x_max, 0.07 * span_y, 0.15 * x_max), j * 0.62 * x_max, 0.46)
        key(_circle(0.12 * x_max, 12), 0.0, 0.46)
        rd = min(0.55 * x_max, 0.09 * span_y)  # d-pad: ring of four pads around OK
        key(_circle(0.38 * rd, 12), 0.0, 0.70)
        pad = _rrect(0.28 * rd, 0.22 * rd, 0.1 * rd)
        for dx, ds in ((rd * 0.75, 0), (-rd * 0.75, 0), (0, rd * 0.75 / span_y), (0, -rd * 0.75 / span_y)):
            key(pad, dx, 0.70 + ds)
        n_color = int(rng.integers(0, 5))
        for j in range(n_color):
            key(_rrect(0.16 * x_max, 0.004, 0.002), (j - (n_color - 1) / 2) * 0.42 * x_max, 0.86)
    elif style == "minimal":
        disc_r = min(0.9 * x_max, 0.12 * span_y)
        key(_circle(disc_r, 20), 0.0, 0.72)
        pieces.append(raised_button(_circle(0.4 * disc_r, 14), (0.0, y0 + 0.72 * span_y), top(y0 + 0.72 * span_y) + bh,
                                    bh * 0.8, 0.0006, _RBUTTON))
        n_small = 2 * int(rng.integers(1, 3))
        for k in range(n_small):
            key(_circle(0.32 * x_max, 12), (-0.5 if k % 2 == 0 else 0.5) * x_max, 0.45 - (k // 2) * 0.17)
        if rng.random() < 0.5:
            key(_rrect(0.22 * x_max, 0.1 * span_y, 0.2 * x_max), 0.0, 0.12)
    else:
        cols, rows = 4, int(rng.integers(5, 8))
        kw, kh = 1.7 * x_max / cols, min(0.75 * span_y / rows * 0.7, 0.008)
        shape = _rrect(kw / 2, kh / 2, min(kw, kh) * 0.3)
        for i in range(rows):
            for j in range(cols):
                key(shape, (j - 1.5) * 2 * x_max / cols, 0.04 + i * 0.8 / (rows - 1))
    params = dict(style=style, length=L, width_bottom=W, width_top=w_top, thickness_bottom=t_bot,
                  thickness_top=t_top, battery_hump=hump, end_radius=re, edge_radius=rc, button_height=bh,
                  n_buttons=len(pieces) - 1)
    return Built(union(pieces), params, "plastic", REMOTE_PARTS, uv="box")
