"""Cameras: rounded body box, lens barrel(s) with glass, grip bulge, viewfinder hump, controls.

Object frame: upright, lens pointing +z (front), width along x, top (shutter,
dial, viewfinder) at +y; the grip is on the -x side (the user's right hand when
shooting). UVs: box projection (:func:`.core.box_uv`); the +z chart is the front.
"""
from __future__ import annotations

import numpy as np

from .core import (Built, choice, circle_loop, loft, rot_x, rounded_edge_profile, rounded_polygon_loop,
                   rounded_rect_loop, superellipse_loop, uniform, union)
from .revolve import Profile, revolve
from .slab import layered_slab, raised_button

CAMERA_PARTS = ["body", "grip", "lens_barrel", "lens_glass", "button", "screen", "flash"]
_BODY, _GRIP, _BARREL, _GLASS, _BUTTON, _SCREEN, _FLASH = range(7)

#: style -> width, height/width, body depth, lens radius, lens length (metres)
_STYLES = {
    "compact": ((0.092, 0.112), (0.55, 0.65), (0.020, 0.032), (0.011, 0.019), (0.006, 0.020)),
    "mirrorless": ((0.110, 0.130), (0.56, 0.66), (0.034, 0.048), (0.022, 0.030), (0.025, 0.050)),
    "dslr": ((0.122, 0.138), (0.66, 0.76), (0.055, 0.072), (0.030, 0.037), (0.035, 0.065)),
}


def _lens(rng: np.random.Generator, r: float, length: float, z0: float, z_front_body: float, style: str) -> Profile:
    """Revolve profile (r, height-along-axis) of a lens barrel ending in a recessed glass."""
    p = Profile(0.0, z0, part=_BARREL)
    r_mount = r * uniform(rng, 1.02, 1.12)
    m_h = min(uniform(rng, 0.002, 0.006), 0.25 * length)
    p.to(r_mount, z0).to(r_mount, z_front_body + m_h)
    p.to(r, z_front_body + m_h + 0.0008)
    z_end = z_front_body + length
    n_rings = int(rng.integers(0, 3)) if style != "compact" else 0
    span = z_end - (z_front_body + m_h) - 0.003
    for k in range(n_rings):  # rubber focus/zoom rings: knurled, slightly proud
        za = z_front_body + m_h + 0.002 + span * (0.15 + 0.45 * k)
        zb = za + span * uniform(rng, 0.18, 0.3)
        p.to(r, za).to(r * 1.03, za + 0.0005).to(r * 1.03, zb, n=2, mod=(0.012, 24)).to(r, zb + 0.0005)
    r_front = r * uniform(rng, 0.95, 1.06)
    p.to(r_front, z_end - 0.001).fillet_corner((r_front, z_end), (0.0, z_end), 0.0008, n=2)
    r_glass = r_front * uniform(rng, 0.62, 0.82)
    recess = uniform(rng, 0.0015, 0.005)
    p.to(r_glass, z_end).to(r_glass, z_end - recess)
    p.part = _GLASS
    bulge = uniform(rng, -0.3, 0.5) * r_glass * 0.3  # convex or concave front element
    p.bezier((0.7 * r_glass, z_end - recess + 0.5 * bulge), (0.3 * r_glass, z_end - recess + bulge),
             (0.0, z_end - recess + bulge), n=4)
    return p


def camera(rng: np.random.Generator) -> Built:
    """A compact, mirrorless or DSLR camera.

    Parts: 0 body, 1 grip, 2 lens barrel, 3 lens glass, 4 buttons/dial, 5 back screen, 6 flash.
    """
    style = choice(rng, list(_STYLES), [3, 2, 2])
    (w_lo, w_hi), (a_lo, a_hi), (d_lo, d_hi), (r_lo, r_hi), (l_lo, l_hi) = _STYLES[style]
    W = uniform(rng, w_lo, w_hi)
    Hb = W * uniform(rng, a_lo, a_hi)
    D = uniform(rng, d_lo, d_hi)
    lens_r = min(uniform(rng, r_lo, r_hi), 0.42 * Hb)
    lens_len = min(uniform(rng, l_lo, l_hi), 0.97 * W - D - 0.004)
    rc = min(Hb, W) * uniform(rng, 0.06, 0.22)
    re = D * uniform(rng, 0.12, 0.35)
    outline = lambda d: rounded_rect_loop(W / 2 - d, Hb / 2 - d, rc - d, 6, 2)  # noqa: E731
    body = loft(layered_slab(outline, rounded_edge_profile(D, re, re, n_round=3)), strip_part=_BODY)
    pieces = [body]

    lx = W * uniform(rng, 0.05, 0.2) if style == "compact" else W * uniform(rng, 0.0, 0.08)
    ly = -Hb * uniform(rng, 0.0, 0.08)
    lens = revolve(_lens(rng, lens_r, lens_len, D - 0.003, D, style), 40)
    pieces.append(lens.transformed(rot_x(np.pi / 2)).transformed(None, (lx, ly, 0.0)))

    # grip bulge on the -x front, lofted along y
    gw = W * (uniform(rng, 0.08, 0.14) if style == "compact" else uniform(rng, 0.16, 0.26))
    gd = {"compact": (0.001, 0.004), "mirrorless": (0.010, 0.022), "dslr": (0.018, 0.032)}[style]
    gd = uniform(rng, *gd)
    gx = -W / 2 + gw / 2 + 0.002
    y_g0, y_g1 = -Hb / 2 + 0.004, Hb / 2 - (0.004 if style == "dslr" else Hb * uniform(rng, 0.08, 0.3))
    has_grip = style != "compact" or rng.random() < 0.7
    if has_grip:
        g_loops = []
        for t in np.linspace(0, 1, 9):
            y = y_g0 + t * (y_g1 - y_g0)
            f = 0.55 + 0.45 * np.sin(np.pi * min(t, 1 - t) / 0.3) if min(t, 1 - t) < 0.15 else 1.0
            sec = superellipse_loop(gw / 2 * f, (gd + 0.006) / 2 * f, 2.6, 16)
            g_loops.append(np.column_stack([sec[:, 0] + gx, np.full(16, y), sec[:, 1] + D + (gd - 0.006) / 2]))
        pieces.append(loft(np.stack(g_loops), strip_part=_GRIP))

    # viewfinder hump (mirrorless/dslr) over the lens axis
    hump_h = 0.0
    if style != "compact" and rng.random() < 0.85:
        hump_h = Hb * uniform(rng, 0.12, 0.25)
        wb, wt = W * uniform(rng, 0.28, 0.4), W * uniform(rng, 0.14, 0.24)
        yb, yt = Hb / 2 - 0.008, Hb / 2 + hump_h
        z0, z1 = D * uniform(rng, 0.0, 0.2), D * uniform(rng, 0.7, 0.9)
        corners = np.array([[-wb / 2, yb], [wb / 2, yb], [wt / 2, yt], [-wt / 2, yt]]) + [lx, 0.0]
        loops = []
        for z, sc in ((z0, 1.0), (z1 - 0.003, 1.0), (z1, 0.9)):
            c = corners.mean(0) + (corners - corners.mean(0)) * sc
            xy = rounded_polygon_loop(c, min(0.004, 0.3 * (yt - yb)), 4)
            loops.append(np.column_stack([xy, np.full(len(xy), z)]))
        pieces.append(loft(np.stack(loops), strip_part=_BODY))
        if style == "dslr" or rng.random() < 0.5:  # eyepiece on the back
            ep = rounded_rect_loop(wt * 0.55, 0.009, 0.003, 4, 0)
            ep_y = yb + 0.2 * (yt - yb)
            loops = [np.column_stack([ep[:, 0] + lx, ep[:, 1] + ep_y, np.full(len(ep), z)]) for z in (z0 + 0.004, -0.005)]
            pieces.append(loft(np.stack(loops), strip_part=_GRIP))

    # controls on top: shutter button on the grip, knurled mode dial on the other side
    top = Hb / 2
    sb_r = uniform(rng, 0.004, 0.0065)
    sb_x = float(np.clip(gx, -W / 2 + rc + sb_r + 0.002, W / 2))
    sb_z = D - re - sb_r - 0.001 if D - re - sb_r - 0.001 > re + sb_r else D / 2  # on the flat top, front side
    pieces.append(raised_button(lambda d: circle_loop(sb_r - d, 14), (sb_x, -sb_z), top, uniform(rng, 0.0015, 0.004),
                                0.002, _BUTTON).transformed(rot_x(-np.pi / 2)))
    if rng.random() < 0.8:
        dial_r = uniform(rng, 0.007, 0.012)
        dial_x = W / 2 - rc - dial_r - 0.003 if lx < W * 0.15 else -W / 2 + rc + dial_r + 0.012
        ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ripple = 1 + 0.035 * np.cos(12 * ang)
        dial = lambda d: np.stack([(dial_r - d) * ripple * np.cos(ang), (dial_r - d) * ripple * np.sin(ang)], -1)  # noqa: E731
        pieces.append(raised_button(dial, (dial_x, -D * 0.5), top, uniform(rng, 0.003, 0.007), 0.002,
                                    _BUTTON).transformed(rot_x(-np.pi / 2)))
    # back screen (z < 0 side) and a flash window on compacts
    sw, sh = W * uniform(rng, 0.5, 0.65), Hb * uniform(rng, 0.5, 0.7)
    sx = W / 2 - re - 0.004 - sw / 2 if style != "compact" else W * uniform(rng, -0.1, 0.1)
    sx = float(np.clip(sx, -W / 2 + re + sw / 2 + 0.002, W / 2 - re - sw / 2 - 0.002))
    screen = raised_button(lambda d: rounded_rect_loop(sw / 2 - d, sh / 2 - d, 0.003 - d, 4, 1, 0.0003),
                           (sx, 0.0), 0.0, 0.0008, 0.0008, _SCREEN)
    sy = -Hb * uniform(rng, 0.0, 0.1)
    pieces.append(screen.transformed(np.diag([1.0, -1.0, -1.0]), (0.0, sy, 0.0)))
    if style == "compact" and rng.random() < 0.8:
        fw, fh = W * uniform(rng, 0.08, 0.14), Hb * uniform(rng, 0.08, 0.12)
        fx = float(np.clip(W / 2 - rc - fw / 2 - 0.003, lx + lens_r + fw / 2 + 0.002, W / 2 - re - fw / 2))
        flash = raised_button(lambda d: rounded_rect_loop(fw / 2 - d, fh / 2 - d, 0.0015 - d, 3, 0, 0.0003),
                              (fx, Hb / 2 - re - fh / 2 - 0.003), D, 0.0006, 0.0008, _FLASH)
        pieces.append(flash)
    params = dict(style=style, width=W, height=Hb, depth=D, corner_radius=rc, edge_radius=re, lens_radius=lens_r,
                  lens_length=lens_len, lens_x=lx, lens_y=ly, grip=int(has_grip), grip_width=gw, grip_depth=gd,
                  hump_height=hump_h, shutter_radius=sb_r, screen_width=sw, screen_height=sh)
    return Built(union(pieces), params, choice(rng, ["plastic", "metal"], [3, 1]), CAMERA_PARTS, uv="box")
