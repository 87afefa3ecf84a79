"""Revolved containers: bottle, bowl, can, jar (and the mug body).

Object frame: the axis of revolution is +y, the object stands on its base
(before the final centring at the bounding-box centre). Every builder draws
only from the ``rng`` it is given and returns a :class:`~.core.Built`.
UVs: see :mod:`.revolve` (u = angle / 2pi, v = normalised profile arc length).
"""
from __future__ import annotations

import numpy as np

from .core import Built, Piece, choice, loft, rounded_rect_loop, rot_y, uniform, union
from .revolve import Profile, revolve

# ---------------------------------------------------------------- bottle

BOTTLE_PARTS = ["body", "label", "cap"]
_BODY, _LABEL, _CAP = 0, 1, 2

#: style -> (height, body radius, neck radius, body fraction of height) ranges, metres
_BOTTLE_STYLES = {
    "wine": ((0.26, 0.30), (0.034, 0.042), (0.0125, 0.015), (0.50, 0.64)),
    "beer": ((0.20, 0.25), (0.029, 0.034), (0.0105, 0.0125), (0.48, 0.60)),
    "water": ((0.18, 0.27), (0.030, 0.038), (0.0125, 0.0145), (0.66, 0.80)),
    "soda": ((0.19, 0.29), (0.032, 0.045), (0.0125, 0.0140), (0.58, 0.70)),
    "sauce": ((0.145, 0.22), (0.024, 0.036), (0.0110, 0.0170), (0.62, 0.80)),
}


def _body_knots(y0: float, y1: float, radius_fn, grooves: list[float], groove_w: float, groove_d: float,
                n_uniform: int) -> list[tuple[float, float]]:
    """(r, y) points of a body wall from y0 to y1 (excluded y0), with V-shaped grooves."""
    ys = list(np.linspace(y0, y1, n_uniform + 1)[1:])
    ys = [y for y in ys if all(abs(y - g) > 1.5 * groove_w for g in grooves) or y == ys[-1]]
    pts = [(radius_fn(y), y) for y in ys]
    for g in grooves:
        pts += [(radius_fn(g - groove_w), g - groove_w), (radius_fn(g) - groove_d, g),
                (radius_fn(g + groove_w), g + groove_w)]
    return sorted(pts, key=lambda p: p[1])


def bottle(rng: np.random.Generator) -> Built:
    """A bottle standing on +y: base with punt, body (waist, ribs), shoulder, neck, cap.

    Parts: 0 body (glass or plastic), 1 label band, 2 cap.
    """
    style = choice(rng, list(_BOTTLE_STYLES), [3, 2, 3, 2, 2])
    (h_lo, h_hi), (r_lo, r_hi), (n_lo, n_hi), (f_lo, f_hi) = _BOTTLE_STYLES[style]
    H = uniform(rng, h_lo, h_hi)
    R = uniform(rng, r_lo, r_hi)
    rn = min(uniform(rng, n_lo, n_hi), 0.6 * R)
    body_frac = uniform(rng, f_lo, f_hi)
    glass = style in ("wine", "beer") or (style == "sauce" and rng.random() < 0.3)
    punt = uniform(rng, 0.012, 0.028) if style == "wine" else uniform(rng, 0.001, 0.006)
    fillet = R * uniform(rng, 0.10, 0.30)
    foot_r = R * uniform(rng, 0.70, 0.85)
    # shoulder tangent lengths: long k_body + short k_neck = round (bordeaux), else sloped
    k_body, k_neck = uniform(rng, 0.15, 0.75), uniform(rng, 0.10, 0.70)
    waist = uniform(rng, 0.04, 0.14) if (style == "soda" and rng.random() < 0.6) else 0.0
    n_grooves = int(rng.integers(2, 6)) if (style in ("water", "soda") and rng.random() < 0.5) else 0

    if style == "wine":
        cap_h, cap_dr, cap_knurl = uniform(rng, 0.035, 0.050), 0.0008, 0
    elif style == "beer":
        cap_h, cap_dr, cap_knurl = uniform(rng, 0.006, 0.008), 0.0018, 20
    elif style == "sauce":
        cap_h, cap_dr, cap_knurl = uniform(rng, 0.018, 0.032), uniform(rng, 0.002, 0.006), 0
    else:
        cap_h, cap_dr, cap_knurl = uniform(rng, 0.011, 0.020), uniform(rng, 0.0012, 0.0022), 20 if rng.random() < 0.7 else 0
    neck_len = {"wine": (0.03, 0.05), "beer": (0.045, 0.065), "water": (0.008, 0.02),
                "soda": (0.012, 0.025), "sauce": (0.003, 0.02)}[style]
    neck_len = H * uniform(rng, *neck_len) / 0.25
    y_body = H * body_frac
    y_cap0 = H - cap_h
    y_neck0 = y_cap0 - neck_len
    if y_neck0 < y_body + 0.02:  # keep a shoulder of at least 2 cm
        y_body = max(y_neck0 - 0.02, 0.3 * H)
        y_neck0 = max(y_neck0, y_body + 0.02)
    rc = min(rn + cap_dr, 0.75 * R)  # a cap never as wide as the body
    label = rng.random() < 0.75
    ly0 = uniform(rng, 0.15, 0.35) * y_body
    ly1 = y_body - uniform(rng, 0.05, 0.25) * (y_body - ly0)

    def radius(y: float) -> float:
        w = waist * np.exp(-(((y - 0.5 * y_body) / (0.18 * y_body)) ** 2))
        return R * (1.0 - w)

    p = Profile(0.0, punt, part=_BODY)
    p.bezier((0.5 * foot_r, punt), (0.85 * foot_r, 0.3 * punt), (foot_r, 0.0), n=3)
    p.fillet_corner((R, 0.0), (R, y_body), fillet, n=3)
    grooves = list(np.linspace(0.25, 0.85, n_grooves) * y_body) if n_grooves else []
    knots = _body_knots(fillet, y_body, radius, grooves, 0.0025, 0.0018, 6)
    if label:
        knots = sorted(knots + [(radius(ly0), ly0), (radius(ly1), ly1)], key=lambda q: q[1])
    for r, y in knots:
        p.part = _LABEL if (label and ly0 < y <= ly1 + 1e-9) else _BODY
        p.to(r, y)
    p.part = _BODY
    dy = y_neck0 - y_body
    p.bezier((R, y_body + k_body * dy), (rn, y_neck0 - k_neck * dy), (rn, y_neck0), n=8)
    if style in ("water", "soda"):  # neck support ring (flange) below the cap
        yf = y_cap0 - uniform(rng, 0.003, 0.008)
        p.to(rn, yf - 0.0015).to(rc + 0.0015, yf - 0.0012).to(rc + 0.0015, yf).to(rn, yf + 0.0003)
    elif style == "beer":  # lip bead under the crown cap
        p.to(rn, y_cap0 - 0.004).to(rn + 0.0012, y_cap0 - 0.003)
    p.to(rn, y_cap0, n=2 if y_cap0 - y_neck0 > 0.04 else 1)
    p.part = _CAP
    knurl = (0.03 if style == "beer" else 0.02, cap_knurl) if cap_knurl else (0.0, 0)
    p.to(rc, y_cap0)
    top_r = min(0.002, 0.4 * cap_h)
    p.to(rc, H - top_r, n=2, mod=knurl)
    if style == "sauce":  # domed flip-top cap
        p.bezier((rc, H - 0.3 * top_r), (0.7 * rc, H + 0.003), (0.25 * rc, H + 0.003), n=4)
        p.close(H + 0.003)
    else:
        p.fillet_corner((rc, H), (0.0, H), top_r, n=2)
        p.close(H)
    piece = revolve(p, 40)
    params = dict(style=style, height=H, body_radius=R, neck_radius=rn, body_fraction=body_frac,
                  punt_depth=punt, base_fillet=fillet, shoulder_k_body=k_body, shoulder_k_neck=k_neck,
                  waist=waist, n_grooves=n_grooves, neck_length=neck_len, cap_height=cap_h,
                  cap_radius=rc, cap_knurl=cap_knurl, label=int(label), label_y0=ly0, label_y1=ly1)
    return Built(piece, params, "glass" if glass else "plastic", BOTTLE_PARTS)


# ---------------------------------------------------------------- bowl

BOWL_PARTS = ["outside", "inside", "foot"]


def _offset_inward(curve: np.ndarray, t: float) -> np.ndarray:
    """Offset a (N,2) (r,y) wall curve, running bottom -> rim, by t towards the cavity."""
    tan = np.gradient(curve, axis=0)
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    return curve + t * np.stack([-tan[:, 1], tan[:, 0]], -1)


def bowl(rng: np.random.Generator) -> Built:
    """A hollow bowl (closed thick-walled solid) with a rounded rim and optional foot ring.

    Parts: 0 outside wall, 1 inside (cavity and floor), 2 foot ring / base.
    """
    D = uniform(rng, 0.105, 0.195)
    R = D / 2
    H = D * uniform(rng, 0.28, 0.52)
    t = uniform(rng, 0.0035, 0.0075)
    tb = uniform(rng, 0.004, 0.008)
    has_foot = rng.random() < 0.7
    a1, a2, flare = uniform(rng, 0.25, 0.8), uniform(rng, 0.25, 0.7), uniform(rng, 0.0, 1.0)
    if has_foot:  # foot ring: the underside inside it is recessed by `rec`
        fh = uniform(rng, 0.004, 0.009)
        rf = R * uniform(rng, 0.32, 0.48)
        fw = uniform(rng, 0.003, 0.006)
        rec = fh * uniform(rng, 0.4, 0.8)
        p = Profile(0.0, rec, part=2)
        p.to(rf - fw - 0.001, rec).to(rf - fw, 0.0).to(rf, 0.0).to(rf + 0.0015, fh)
        rb, yb = rf + 0.0015, fh
    else:
        fh, rf, fw, rec = 0.0, 0.0, 0.0, 0.0
        rb, yb = R * uniform(rng, 0.30, 0.45), 0.0015
        p = Profile(0.0, 0.0, part=2)
        p.to(rb - 0.004, 0.0)
        p.fillet_corner((rb, 0.0), (rb + 0.01, 0.004), 0.002, n=2)
    # outer wall: cubic from the base (horizontal tangent) to the rim
    s = np.linspace(0.0, 1.0, 13)[:, None]
    c0, c1 = np.array([rb, yb]), np.array([rb + a1 * (R - rb), yb])
    c2, c3 = np.array([R - flare * 0.5 * (R - rb), H - a2 * (H - yb)]), np.array([R, H])
    outer = (1 - s) ** 3 * c0 + 3 * (1 - s) ** 2 * s * c1 + 3 * (1 - s) * s**2 * c2 + s**3 * c3
    p.part = 0
    for q in outer[1:]:
        p.to(*q)
    # rim: half circle from the outer to the inner wall, through the wall's tangent direction
    inner = _offset_inward(outer, t)
    centre = 0.5 * (outer[-1] + inner[-1])
    d = outer[-1] - centre
    a0 = float(np.arctan2(d[1], d[0]))
    p.arc(centre, a0 + np.pi, n=6)
    # inner wall down to the floor: keep the part of the offset curve above the floor, monotone
    y_floor = yb + tb
    p.part = 1
    kept = [inner[-1]]
    for q in inner[-2::-1]:
        if q[1] <= y_floor + 1e-4:
            prev = kept[-1]
            f = (prev[1] - y_floor) / max(prev[1] - q[1], 1e-9)
            kept.append(prev + f * (q - prev))
            break
        if q[0] < kept[-1][0] and q[1] < kept[-1][1]:
            kept.append(q)
    else:
        kept.append(np.array([max(kept[-1][0] - 0.01, 0.005), y_floor]))
    kept[-1] = np.array([kept[-1][0], y_floor])
    for q in kept[1:]:
        p.to(*q)
    p.close(y_floor)
    piece = revolve(p, 48)
    params = dict(diameter=D, height=H, wall_thickness=t, bottom_thickness=tb, has_foot=int(has_foot),
                  foot_height=fh, foot_radius=rf, foot_width=fw, foot_recess=rec, base_radius=rb,
                  wall_a1=a1, wall_a2=a2, flare=flare)
    return Built(piece, params, choice(rng, ["ceramic", "plastic", "wood"], [6, 3, 1]), BOWL_PARTS)


# ---------------------------------------------------------------- can

CAN_PARTS = ["label", "end", "tab"]


def _pull_tab(y_top: float, r_lid: float, rng: np.random.Generator) -> Piece:
    """Small rounded-rectangle tab lying on the lid (y_top = lid height), pointing to +x."""
    length, width = r_lid * uniform(rng, 0.55, 0.7), r_lid * uniform(rng, 0.32, 0.42)
    loop = rounded_rect_loop(length / 2, width / 2, width * 0.45, n_corner=4)
    loops = [np.column_stack([loop[:, 0] + length * 0.35, np.full(len(loop), y), loop[:, 1]])
             for y in (y_top - 0.0006, y_top + 0.0012)]
    return loft(np.stack(loops), strip_part=2).with_uv_rect(0.0, 0.0, 0.05, 0.05)


def can(rng: np.random.Generator) -> Built:
    """A metal can on +y: beverage can (domed base, necked top, recessed lid, tab) or food can.

    Parts: 0 side wall (label), 1 ends (lid, base, rims), 2 pull tab.
    """
    style = choice(rng, ["soda", "slim", "stubby", "food", "tuna"], [4, 2, 1, 3, 1])
    R, H = {
        "soda": lambda: (uniform(rng, 0.031, 0.034), uniform(rng, 0.112, 0.126)),
        "slim": lambda: (uniform(rng, 0.0275, 0.030), uniform(rng, 0.130, 0.158)),
        "stubby": lambda: (uniform(rng, 0.032, 0.034), uniform(rng, 0.092, 0.100)),
        "food": lambda: (uniform(rng, 0.037, 0.050), uniform(rng, 0.095, 0.125)),
        "tuna": lambda: (uniform(rng, 0.0455, 0.050), uniform(rng, 0.035, 0.050)),
    }[style]()
    params: dict = dict(style=style, radius=R, height=H)
    has_tab = False
    if style in ("soda", "slim", "stubby"):
        dome = uniform(rng, 0.006, 0.011)
        ring_r = R * uniform(rng, 0.68, 0.78)
        taper_h = uniform(rng, 0.007, 0.012)
        neck_h = uniform(rng, 0.008, 0.015)
        r_top = R * uniform(rng, 0.80, 0.88)
        recess = uniform(rng, 0.004, 0.0065)
        p = Profile(0.0, dome, part=1)
        p.bezier((0.5 * ring_r, dome), (0.9 * ring_r, 0.5 * dome), (ring_r, 0.0), n=3)
        p.bezier((ring_r + 0.35 * (R - ring_r), 0.0), (R, 0.3 * taper_h), (R, taper_h), n=3)
        p.part = 0
        p.to(R, H - neck_h, n=2)
        p.part = 1
        p.bezier((R, H - 0.4 * neck_h), (r_top, H - 0.6 * neck_h), (r_top, H - 0.002), n=4)
        p.arc((r_top - 0.0008, H - 0.002), np.pi, n=4)
        p.to(r_top - 0.0022, H - recess).to(r_top - 0.0035, H - recess)
        p.close(H - recess)
        body = revolve(p, 40)
        params.update(dome=dome, ring_radius=ring_r, taper_height=taper_h, neck_height=neck_h,
                      top_radius=r_top, lid_recess=recess)
        has_tab = rng.random() < 0.8
        if has_tab:
            body = union([body, _pull_tab(H - recess, r_top - 0.0035, rng).transformed(
                rot_y(uniform(rng, 0, 2 * np.pi)))])
    else:
        seam_h = uniform(rng, 0.003, 0.005)
        seam_dr = uniform(rng, 0.0006, 0.0012)
        recess = uniform(rng, 0.002, 0.004)
        n_beads = int(rng.integers(3, 10)) if style == "food" else int(rng.integers(0, 2))
        bead_d = uniform(rng, 0.0006, 0.0014)
        p = Profile(0.0, recess, part=1)
        p.to(R - 0.004, recess).to(R - 0.0022, 0.0).to(R + seam_dr - 0.0008, 0.0)
        p.fillet_corner((R + seam_dr, 0.0), (R + seam_dr, seam_h), 0.0007, n=2)
        p.to(R + seam_dr, seam_h).to(R, seam_h + 0.0008)
        p.part = 0
        y0, y1 = seam_h + 0.0008, H - seam_h - 0.0008
        beads = list(np.linspace(y0, y1, n_beads + 2)[1:-1]) if n_beads else []
        for r, y in _body_knots(y0, y1, lambda y: R, beads, 0.0015, bead_d, 3):
            p.to(r, y)
        p.part = 1
        p.to(R + seam_dr, H - seam_h).to(R + seam_dr, H - 0.0008)
        p.fillet_corner((R + seam_dr, H), (R - 0.0022, H), 0.0007, n=2)
        p.to(R - 0.0022, H).to(R - 0.004, H - recess)
        p.close(H - recess)
        body = revolve(p, 40)
        params.update(seam_height=seam_h, seam_overhang=seam_dr, lid_recess=recess, n_beads=n_beads,
                      bead_depth=bead_d)
    params["pull_tab"] = int(has_tab)
    return Built(body, params, "metal", CAN_PARTS)


# ---------------------------------------------------------------- jar

JAR_PARTS = ["glass", "label", "lid"]


def jar(rng: np.random.Generator) -> Built:
    """A wide-mouthed jar on +y: curved glass body, short threaded neck, screw or knob lid.

    Parts: 0 glass body, 1 label band, 2 lid.
    """
    style = choice(rng, ["mason", "jam", "barrel", "apothecary", "spice"], [3, 3, 2, 1, 1])
    H = uniform(rng, *{"mason": (0.12, 0.20), "jam": (0.10, 0.13), "barrel": (0.11, 0.18),
                       "apothecary": (0.14, 0.21), "spice": (0.10, 0.125)}[style])
    R = min(uniform(rng, *{"mason": (0.034, 0.046), "jam": (0.032, 0.042), "barrel": (0.036, 0.050),
                           "apothecary": (0.045, 0.060), "spice": (0.019, 0.025)}[style]), 0.48 * H)
    mouth = R * uniform(rng, *{"spice": (0.75, 0.92), "apothecary": (0.55, 0.75)}.get(style, (0.70, 0.90)))
    bulge = {"barrel": uniform(rng, 0.06, 0.14), "apothecary": uniform(rng, 0.0, 0.05)}.get(
        style, uniform(rng, -0.02, 0.04))
    lid_h = uniform(rng, 0.010, 0.022) if style != "apothecary" else uniform(rng, 0.012, 0.02)
    lid_dr = uniform(rng, 0.0015, 0.0035)
    neck_h = uniform(rng, 0.006, 0.012)
    shoulder_h = (R - mouth) * uniform(rng, 0.6, 1.6) + 0.004
    knob = style == "apothecary" or (style == "jam" and rng.random() < 0.15)
    knob_h = uniform(rng, 0.012, 0.025) if knob else 0.0
    knurl = 0 if knob or rng.random() < 0.5 else 20
    fillet = R * uniform(rng, 0.08, 0.25)
    y_lid0 = H - lid_h - knob_h
    y_neck0 = y_lid0 - neck_h + 0.003  # the lid covers the top 3 mm of the neck
    y_body = y_neck0 - shoulder_h
    if y_body < 0.4 * H:
        y_body = 0.4 * H
        shoulder_h = y_neck0 - y_body
    label = rng.random() < 0.6
    ly0, ly1 = y_body * uniform(rng, 0.15, 0.3), y_body * uniform(rng, 0.7, 0.92)

    def radius(y: float) -> float:
        return R * (1.0 + bulge * np.sin(np.pi * np.clip(y / y_body, 0.0, 1.0)))

    p = Profile(0.0, uniform(rng, 0.001, 0.004), part=0)
    p.to(R - fillet - 0.002, 0.0)
    p.fillet_corner((R, 0.0), (radius(fillet * 2), fillet * 2), fillet, n=3)
    ys = sorted(set(np.linspace(fillet * 1.5, y_body, 7).tolist() + ([ly0, ly1] if label else [])))
    for y in ys:
        p.part = 1 if (label and ly0 < y <= ly1 + 1e-9) else 0
        p.to(radius(y), y)
    p.part = 0
    k1, k2 = uniform(rng, 0.2, 0.7), uniform(rng, 0.2, 0.7)
    p.bezier((R, y_body + k1 * shoulder_h), (mouth, y_neck0 - k2 * shoulder_h), (mouth, y_neck0), n=6)
    # thread ridge just below the lid
    p.to(mouth, y_lid0 - 0.004).to(mouth + 0.001, y_lid0 - 0.003).to(mouth, y_lid0 - 0.0015)
    p.part = 2
    rl = mouth + lid_dr
    p.to(mouth, y_lid0).to(rl, y_lid0)
    lid_mod = (0.015, knurl) if knurl else (0.0, 0)
    er = min(0.002, 0.3 * lid_h)
    p.to(rl, y_lid0 + lid_h - er, n=2, mod=lid_mod)
    if knob:
        dome = uniform(rng, 0.1, 0.5) * lid_h
        kr = min(uniform(rng, 0.006, 0.012), 0.5 * rl)
        p.bezier((rl, y_lid0 + lid_h + 0.3 * dome), (0.6 * rl, y_lid0 + lid_h + dome),
                 (kr * 0.6, y_lid0 + lid_h + dome), n=4)
        yk = y_lid0 + lid_h + dome
        p.to(kr * 0.6, yk + 0.25 * knob_h)
        p.bezier((kr * 1.3, yk + 0.35 * knob_h), (kr * 1.3, yk + 0.9 * knob_h), (kr * 0.3, yk + knob_h), n=4)
        p.close(yk + knob_h)
    else:
        p.fillet_corner((rl, y_lid0 + lid_h), (0.0, y_lid0 + lid_h), er, n=2)
        p.close(y_lid0 + lid_h)
    piece = revolve(p, 44)
    params = dict(style=style, height=H, body_radius=R, mouth_radius=mouth, bulge=bulge, lid_height=lid_h,
                  lid_overhang=lid_dr, neck_height=neck_h, shoulder_height=shoulder_h, knob=int(knob),
                  knob_height=knob_h, lid_knurl=knurl, base_fillet=fillet, label=int(label),
                  label_y0=ly0, label_y1=ly1, shoulder_k1=k1, shoulder_k2=k2)
    return Built(piece, params, "glass", JAR_PARTS)


# ---------------------------------------------------------------- mug

MUG_PARTS = ["outside", "inside", "handle"]


def _handle(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray, a: float, b: float,
            n_path: int = 18, n_sec: int = 12) -> Piece:
    """Elliptic tube along a cubic Bezier in the z = 0 plane; a: in-plane, b: z half-size."""
    t = np.linspace(0.0, 1.0, n_path)[:, None]
    path = (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3
    tan = np.gradient(path, axis=0)
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    nrm = np.stack([-tan[:, 1], tan[:, 0]], -1)
    phi = np.linspace(0, 2 * np.pi, n_sec, endpoint=False)
    loops = [np.column_stack([q[0] + a * np.cos(phi) * n[0], q[1] + a * np.cos(phi) * n[1], b * np.sin(phi)])
             for q, n in zip(path, nrm)]
    return loft(np.stack(loops), strip_part=2)


def mug(rng: np.random.Generator) -> Built:
    """A thick-walled mug (hollow closed solid) with a C-shaped handle towards +x.

    Parts: 0 outside, 1 inside, 2 handle. UVs: the body as any revolved object
    squeezed into v in [0, 0.8]; the handle tube (u around, v along) in v in [0.8, 1].
    """
    R = uniform(rng, 0.036, 0.046)
    H = uniform(rng, 0.085, 0.115)
    taper = uniform(rng, -0.08, 0.12)  # top radius / bottom radius - 1
    t = uniform(rng, 0.003, 0.006)
    tb = uniform(rng, 0.006, 0.010)
    Rt = R * (1 + taper)
    rec = uniform(rng, 0.0, 0.0025)
    fillet = uniform(rng, 0.002, 0.008)
    p = Profile(0.0, rec, part=0)
    p.to(R - 0.006, rec).to(R - 0.0045, 0.0)
    p.fillet_corner((R, 0.0), (Rt, H), fillet, n=3)
    belly = uniform(rng, -0.03, 0.06) * R
    outer = np.array([[R + (Rt - R) * s + belly * np.sin(np.pi * s), H * s] for s in np.linspace(0.0, 1.0, 9)])
    outer[0, 1] = fillet * 1.2
    for q in outer[1:]:
        p.to(*q)
    inner = _offset_inward(outer, t)
    centre = 0.5 * (outer[-1] + inner[-1])
    d = outer[-1] - centre
    p.arc(centre, float(np.arctan2(d[1], d[0])) + np.pi, n=5)
    p.part = 1
    for q in inner[-2::-1]:
        if q[1] <= tb + 0.003:
            break
        p.to(*q)
    r_floor = min(inner[1][0], inner[0][0]) - 0.002
    p.fillet_corner((r_floor, tb), (0.0, tb), 0.003, n=2)
    p.close(tb)
    body = revolve(p, 48).with_uv_rect(0.0, 0.0, 1.0, 0.8)

    reach = uniform(rng, 0.020, 0.034)
    ya, yb = H * uniform(rng, 0.72, 0.86), H * uniform(rng, 0.14, 0.3)
    ha, hb = uniform(rng, 0.003, 0.0055), uniform(rng, 0.0045, 0.009)
    rad = lambda y: R + (Rt - R) * y / H + belly * np.sin(np.pi * y / H) - 0.5 * t  # noqa: E731 - mid-wall
    bend = uniform(rng, 0.9, 1.4)
    p0, p3 = np.array([rad(ya), ya]), np.array([rad(yb), yb])
    p1 = np.array([rad(ya) + bend * reach, ya + uniform(rng, -0.1, 0.15) * (ya - yb)])
    p2 = np.array([rad(yb) + bend * reach, yb - uniform(rng, 0.0, 0.1) * (ya - yb)])
    handle = _handle(p0, p1, p2, p3, ha, hb).with_uv_rect(0.0, 0.8, 1.0, 1.0)
    params = dict(radius=R, height=H, taper=taper, wall_thickness=t, bottom_thickness=tb, base_recess=rec,
                  base_fillet=fillet, belly=belly, handle_reach=reach, handle_top=ya, handle_bottom=yb,
                  handle_half_thickness=ha, handle_half_width=hb, handle_bend=bend)
    return Built(union([body, handle]), params, "ceramic", MUG_PARTS)
