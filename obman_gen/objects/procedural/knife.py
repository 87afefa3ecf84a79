"""Knives: a tapered blade of real thickness, a lofted handle, optional bolster and rivets.

Object frame: long axis +x (tip at +x, butt at -x), cutting edge towards -y,
spine towards +y, flat faces of the blade facing +-z. UVs: box projection
(:func:`.core.box_uv`); the +-z charts hold the blade and handle sides.
"""
from __future__ import annotations

import numpy as np

from .core import Built, choice, circle_loop, loft, superellipse_loop, uniform, union

KNIFE_PARTS = ["blade", "handle", "bolster", "rivet"]
_BLADE, _HANDLE, _BOLSTER, _RIVET = range(4)

#: style -> (total length range m, blade fraction of length, blade height range m)
_STYLES = {
    "chef": ((0.24, 0.295), (0.58, 0.64), (0.038, 0.052)),
    "santoku": ((0.24, 0.29), (0.56, 0.62), (0.040, 0.050)),
    "utility": ((0.20, 0.25), (0.55, 0.60), (0.022, 0.030)),
    "paring": ((0.165, 0.21), (0.45, 0.52), (0.017, 0.024)),
    "bread": ((0.27, 0.295), (0.62, 0.68), (0.025, 0.032)),
    "butter": ((0.19, 0.24), (0.45, 0.52), (0.015, 0.021)),
    "cleaver": ((0.24, 0.29), (0.55, 0.62), (0.070, 0.095)),
}


def _smooth(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _outline(style: str, u: np.ndarray, hb: float,
             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, dict, float]:
    """Blade outline along u = x / blade length (0 heel, 1 tip), spine at y = 0 at the heel.

    Returns:
        y_top (n,), y_bot (n,) in metres, sampled parameters, and the radius (m)
        of a rounded tip to apply (0 for pointed or square tips).
    """
    p: dict = {}
    if style in ("chef", "utility", "paring"):
        tip = hb * uniform(rng, 0.02, 0.35)  # tip height below the spine line
        u_drop = uniform(rng, 0.55, 0.8)
        u_belly = uniform(rng, 0.35, 0.65)
        q = uniform(rng, 1.6, 2.6)
        top = -tip * _smooth((u - u_drop) / (1 - u_drop)) ** 1.5
        rise = np.clip((u - u_belly) / (1 - u_belly), 0, 1) ** q
        bot = -hb + (hb - tip) * rise
        p.update(tip_drop=tip, spine_drop_start=u_drop, belly_start=u_belly, belly_power=q)
    elif style == "santoku":
        u_drop = uniform(rng, 0.6, 0.75)
        top = -hb * 0.92 * np.clip((u - u_drop) / (1 - u_drop), 0, 1) ** uniform(rng, 1.4, 2.2)
        bot = -hb + hb * 0.08 * np.clip((u - 0.7) / 0.3, 0, 1) ** 2
        p.update(spine_drop_start=u_drop)
    elif style in ("bread", "butter"):
        top, bot = np.zeros_like(u), np.full_like(u, -hb)
        if style == "butter":  # slight taper towards the tip
            bot = bot + hb * 0.25 * u
        p["tip_radius"] = uniform(rng, 0.6, 1.0) * hb / 2
    else:  # cleaver: rectangle, corner at the tip slightly rounded via the loft ends
        top, bot = np.zeros_like(u), -hb + hb * uniform(rng, 0.0, 0.08) * u
    return top, bot, p, float(p.get("tip_radius", 0.0))


def knife(rng: np.random.Generator) -> Built:
    """A kitchen/table knife: chef, santoku, utility, paring, bread, butter or cleaver.

    Parts: 0 blade (metal), 1 handle, 2 bolster (metal), 3 rivets (metal).
    """
    style = choice(rng, list(_STYLES), [3, 2, 2, 2, 2, 2, 1])
    (l_lo, l_hi), (f_lo, f_hi), (h_lo, h_hi) = _STYLES[style]
    L = uniform(rng, l_lo, l_hi)
    Lb = L * uniform(rng, f_lo, f_hi)
    Lh = L - Lb
    hb = uniform(rng, h_lo, h_hi)
    t_edge = uniform(rng, 0.0016, 0.0019)
    t_spine = uniform(rng, 0.0022, 0.0034) if style != "cleaver" else uniform(rng, 0.004, 0.006)
    grind = uniform(rng, 0.6, 1.0)  # thickness ~ s^grind across the blade (convex section)
    hh = uniform(rng, 0.0095, 0.0135) if style not in ("paring", "butter") else uniform(rng, 0.008, 0.011)
    ht = uniform(rng, 0.0065, 0.0095) if style != "butter" else uniform(rng, 0.004, 0.006)
    spine_y = hh * uniform(rng, 0.35, 0.85) if style not in ("butter", "bread") else hb / 2
    if style in ("paring", "utility", "bread"):
        spine_y = min(spine_y, hb * 0.6)

    # ---- blade: loops across the blade (edge -> spine on +z, back on -z), marching to the tip
    n_col, n_side = 30, 6
    uu = 1 - (1 - np.linspace(0, 1, n_col)) ** 1.6  # denser towards the tip
    top, bot, op, r_tip = _outline(style, uu, hb, rng)
    if r_tip > 0:  # rounded tip: both outlines close onto an elliptic arc of length r_tip
        ur = 1 - r_tip / Lb
        mid = 0.5 * (top + bot)
        half = 0.5 * (top - bot)
        q = np.clip((uu - ur) / (1 - ur), 0, 1)
        shrink = np.sqrt(1 - q**2)  # elliptical arc in (x, y)
        top, bot = mid + half * shrink, mid - half * shrink
    w_min = 0.0018
    bot = np.minimum(bot, top - w_min)
    s = np.linspace(0.0, 1.0, n_side)
    loops = []
    for k, x in enumerate(uu * Lb):
        ts = max(t_spine * (1 - 0.45 * uu[k]), t_edge + 0.0002)
        ys = spine_y + bot[k] + s * (top[k] - bot[k])
        zs = 0.5 * (t_edge + (ts - t_edge) * s**grind)
        y = np.concatenate([ys, ys[::-1]])
        z = np.concatenate([zs, -zs[::-1]])
        loops.append(np.column_stack([np.full(2 * n_side, x), y, z]))
    loops[0][:, 0] = -0.004  # heel starts inside the handle/bolster so the union overlaps
    pieces = [loft(np.stack(loops), strip_part=_BLADE)]

    # ---- handle: superellipse sections, swelling in the middle, rounded butt
    has_bolster = style in ("chef", "santoku", "utility") and rng.random() < 0.6
    lb = uniform(rng, 0.008, 0.016) if has_bolster else 0.0
    expo = uniform(rng, 2.2, 3.5)
    swell, flare = uniform(rng, 0.0, 0.15), uniform(rng, 0.0, 0.25)
    drop = uniform(rng, -0.004, 0.002)  # butt sits lower/higher than the front
    n_h = 16
    hu = np.concatenate([np.sin(np.linspace(0.15, np.pi / 2, 5)) * 0.08, np.linspace(0.12, 1.0, n_h - 5)])
    h_loops = []
    x_front = -lb + 0.001 if has_bolster else 0.0
    for k, t in enumerate(hu):
        x = -Lh + t * (Lh + x_front)
        g = 1 + swell * np.sin(np.pi * t) + flare * (1 - t) ** 4
        endr = 0.55 + 0.45 * np.sin(np.pi / 2 * min(t / 0.08, 1.0))  # rounded butt
        sec = superellipse_loop(hh * g * endr, ht * g * endr, expo, 16)
        yc = drop * (1 - t) ** 2
        h_loops.append(np.column_stack([np.full(16, x), sec[:, 0] + yc, sec[:, 1]]))
    pieces.append(loft(np.stack(h_loops), strip_part=_HANDLE))

    if has_bolster:  # collar from the handle front onto the blade heel
        b_loops = []
        for x, sy, sz in ((-lb, 1.04, 1.06), (-0.3 * lb, 1.0, 0.85), (0.006, 0.8, 0.0)):
            sec = superellipse_loop(hh * sy, max(ht * sz, 0.5 * t_spine + 0.001), expo, 16)
            b_loops.append(np.column_stack([np.full(16, x), sec[:, 0], sec[:, 1]]))
        pieces.append(loft(np.stack(b_loops), strip_part=_BOLSTER))

    n_rivets = int(rng.integers(0, 4)) if style not in ("butter",) else 0
    rr = uniform(rng, 0.0018, 0.0028)
    for k in range(n_rivets):
        t = 0.2 + 0.6 * (k + 0.5) / n_rivets
        x = -Lh + t * (Lh + x_front)
        c = circle_loop(rr, 10)
        z_out = ht * (1 + swell * np.sin(np.pi * t) + flare * (1 - t) ** 4) + 0.0003  # nearly flush heads
        yc = drop * (1 - t) ** 2
        pieces.append(loft(np.stack([np.column_stack([c[:, 0] + x, c[:, 1] + yc, np.full(10, z)])
                                     for z in (-z_out, z_out)]), strip_part=_RIVET))
    op.update(style=style, length=L, blade_length=Lb, handle_length=Lh, blade_height=hb, edge_thickness=t_edge,
              spine_thickness=t_spine, grind=grind, handle_half_height=hh, handle_half_thickness=ht,
              spine_y=spine_y, bolster=int(has_bolster), bolster_length=lb, handle_exponent=expo,
              handle_swell=swell, handle_flare=flare, butt_drop=drop, n_rivets=n_rivets, rivet_radius=rr)
    hint = "metal"
    return Built(union(pieces), op, hint, KNIFE_PARTS, uv="box")
