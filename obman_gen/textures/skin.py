"""Procedural hand-skin textures in the hand's UV layout.

    >>> from obman_gen.textures import subjects_library, skin_texture
    >>> subject = subjects_library(24, seed=0)[5]
    >>> tex = skin_texture(subject, 512, rng)      # (512,512,3) uint8

Every texel is painted from the 3-D rest-pose point it maps to
(:mod:`.hand_atlas`), so the texture is seamless across UV seams and the
anatomy lands where it belongs whatever the atlas looks like:

* base tone with low-frequency mottling (solid noise), redder knuckles and
  fingertips;
* a lighter, less saturated palm (more so for dark skin) with pinker eminences
  and finger pads, blended smoothly around the sides of the hand and fingers;
* palmar creases: thenar ("life"), proximal and distal transverse ("head",
  "heart") lines, wrist creases and a few minor lines, drawn in the palm plane;
  finger flexion creases at the digital base, PIP and DIP joints and the
  thumb's MCP and IP joints;
* dorsal knuckle wrinkles and pigment over the MCP, PIP and DIP joints;
* bluish dorsal veins, freckles (light skin);
* nails: pinkish plates with a pale lunula and a whitish free edge, at the
  nails of the distal phalanges (centred on the layout's nail UV centres);
* fine noise.

The subject's ``pattern_seed`` fixes its crease and freckle layout; ``rng``
varies the rest (noise, small tone shifts), so textures from one subject look
like several scans of the same person.
"""
from __future__ import annotations

import cv2
import numpy as np
from scipy.ndimage import map_coordinates
from scipy.spatial.distance import cdist

from .color import lab_to_srgb, srgb_to_lab, to_uint8
from .hand_atlas import FINGERS, HandTexels, hand_texels
from .noise import fbm3d, noise3d, smoothstep
from .subjects import SkinSubject, split_subjects, subjects_library  # noqa: F401  (re-exported)

__all__ = ["SkinSubject", "skin_texture", "subjects_library", "split_subjects"]


class _PlaneCanvas:
    """A float image over palm-plane coordinates (along, across) in metres, for drawing lines."""

    def __init__(self, lo: tuple[float, float], hi: tuple[float, float], px_m: float):
        self.lo = np.asarray(lo, dtype=np.float64)
        self.px_m = px_m
        w = int(np.ceil((hi[1] - lo[1]) / px_m)) + 1
        h = int(np.ceil((hi[0] - lo[0]) / px_m)) + 1
        self.img = np.zeros((h, w), dtype=np.float32)

    def _pix(self, pts_sa: np.ndarray) -> np.ndarray:
        p = (np.asarray(pts_sa) - self.lo) / self.px_m  # (n,2) (row=along, col=across)
        return np.round(p[:, ::-1] * 16).astype(np.int32)  # cv2 points (x=col, y=row), 4 fractional bits

    def polyline(self, pts_sa: np.ndarray, width_m: float, strength: np.ndarray | float) -> None:
        pix = self._pix(pts_sa)
        s = np.broadcast_to(np.asarray(strength, dtype=np.float64), (len(pts_sa),))
        th = max(1, int(round(width_m / self.px_m)))
        for i in range(len(pix) - 1):
            val = float(0.5 * (s[i] + s[i + 1]))
            if val > 0:  # drawn straight into the canvas (blurred afterwards)
                cv2.line(self.img, tuple(int(x) for x in pix[i]), tuple(int(x) for x in pix[i + 1]), val, th,
                         cv2.LINE_8, shift=4)

    def blurred(self, sigma_m: float) -> np.ndarray:
        s = max(sigma_m / self.px_m, 0.5)
        return cv2.GaussianBlur(self.img, (0, 0), s)

    def sample(self, img: np.ndarray, pts_sa: np.ndarray) -> np.ndarray:
        p = (np.asarray(pts_sa) - self.lo) / self.px_m
        return map_coordinates(img, p.T, order=1, mode="constant", cval=0.0).astype(np.float64)


def _bezier(p0, p1, p2, n: int = 48) -> np.ndarray:
    t = np.linspace(0, 1, n)[:, None]
    p0, p1, p2 = (np.asarray(p, dtype=np.float64) for p in (p0, p1, p2))
    return (1 - t) ** 2 * p0 + 2 * (1 - t) * t * p1 + t ** 2 * p2


def _bezier3(p0, p1, p2, p3, n: int = 64) -> np.ndarray:
    t = np.linspace(0, 1, n)[:, None]
    p0, p1, p2, p3 = (np.asarray(p, dtype=np.float64) for p in (p0, p1, p2, p3))
    return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t ** 2 * p2 + t ** 3 * p3


def _taper(n: int, rng: np.random.Generator, lo: float = 0.15) -> np.ndarray:
    """Crease depth along a line: fading at both ends, slightly irregular."""
    t = np.linspace(0, 1, n)
    base = np.sin(np.pi * np.clip(t * 1.08 - 0.04, 0, 1)) ** 0.6
    wobble = 1 + 0.25 * np.interp(t, np.linspace(0, 1, 6), rng.uniform(-1, 1, 6))
    return np.clip(lo + (1 - lo) * base * wobble, 0, 1.2) * (base > 0)


def _palm_creases(ht: HandTexels, prng: np.random.Generator, sel: np.ndarray) -> np.ndarray:
    """(n,) crease depth 0..1 at the selected (palmar, palm) texels, from lines in the palm plane."""
    pl, ph = ht.palm_len, ht.palm_half_width
    st = ht.palm_st[sel]
    px = min(0.2e-3, ht.mm_per_texel * 1e-3 / 3)
    lo = st.min(0) - 0.005
    hi = st.max(0) + 0.005
    cv = _PlaneCanvas(tuple(lo), tuple(hi), px)

    def P(c, a, jit=0.04):  # normalised (across, along) -> metres (along, across), jittered
        return np.array([(a + prng.uniform(-jit, jit)) * pl, (c + prng.uniform(-jit, jit)) * ph])

    w_major = 0.8e-3
    lines = []
    # Distal transverse ("heart") line: ulnar border -> curving up between index and middle.
    lines.append((_bezier3(P(-1.55, 0.78), P(-0.6, 0.76, 0.05), P(0.15, 0.84, 0.06), P(0.55, 1.07, 0.05)),
                  w_major, 1.0))
    # Proximal transverse ("head") line: radial border above the thumb -> obliquely across.
    head_start = P(1.32, 0.80, 0.03)
    lines.append((_bezier3(head_start, P(0.6, 0.73, 0.05), P(-0.2, 0.63, 0.06), P(-0.95, 0.50, 0.08)),
                  w_major, 0.95))
    # Thenar ("life") line: from the head line's start around the thenar eminence to the wrist.
    lines.append((_bezier3(head_start + np.array([-0.012 * pl, 0.0]), P(0.3, 0.64, 0.05), P(0.15, 0.25, 0.05),
                           P(0.55, -0.03, 0.04)), w_major, 1.0))
    # Wrist creases.
    for a0 in (-0.04, -0.11):
        lines.append((_bezier(P(-1.15, a0, 0.015), P(0.0, a0 - 0.03, 0.015), P(1.05, a0, 0.015)), 0.45e-3, 0.7))
    # Optional longitudinal ("fate") line and minor lines.
    if prng.random() < 0.6:
        lines.append((_bezier(P(-0.05, 0.1), P(0.0, 0.45), P(0.05, 0.78)), 0.4e-3, 0.45))
    if prng.random() < 0.5:
        lines.append((_bezier(P(-1.3, 0.55), P(-0.9, 0.45), P(-0.6, 0.30)), 0.35e-3, 0.35))
    for _ in range(int(prng.integers(6, 14))):
        c, a = prng.uniform(-1.2, 1.1), prng.uniform(0.05, 0.95)
        ang = prng.normal(0.0, 0.6) + (np.pi / 2 if prng.random() < 0.4 else 0.0)
        ln = prng.uniform(0.08, 0.25)
        p0 = np.array([a * pl, c * ph])
        d = np.array([np.sin(ang) * ln * pl, np.cos(ang) * ln * ph])
        lines.append((_bezier(p0 - d / 2, p0 + prng.normal(0, 0.02, 2) * pl, p0 + d / 2, 12), 0.3e-3,
                      prng.uniform(0.15, 0.35)))
    for pts, width, strength in lines:
        cv.polyline(pts, width, strength * _taper(len(pts), prng))
    sigma = max(0.3e-3, 0.45 * ht.mm_per_texel * 1e-3)
    return np.clip(cv.sample(cv.blurred(sigma), st), 0, 1)


def _dorsal_veins(ht: HandTexels, prng: np.random.Generator, sel: np.ndarray) -> np.ndarray:
    pl, ph = ht.palm_len, ht.palm_half_width
    st = ht.palm_st[sel]
    cv = _PlaneCanvas(tuple(st.min(0) - 0.005), tuple(st.max(0) + 0.005), 0.4e-3)
    ends = [0.55, -0.05, -0.65]
    starts = [0.35, -0.2, -0.75]
    for c0, c1 in zip(starts, ends):
        if prng.random() < 0.85:
            a_end = prng.uniform(0.65, 0.85)
            p0 = np.array([-0.15 * pl, (c0 + prng.uniform(-0.15, 0.15)) * ph])
            p2 = np.array([a_end * pl, (c1 + prng.uniform(-0.15, 0.15)) * ph])
            p1 = 0.5 * (p0 + p2) + prng.normal(0, 0.08, 2) * np.array([pl, ph])
            pts = _bezier(p0, p1, p2, 24)
            cv.polyline(pts, prng.uniform(1.8, 2.8) * 1e-3, _taper(len(pts), prng, 0.3))
    # A cross-connecting arch.
    a = prng.uniform(0.35, 0.55)
    pts = _bezier(np.array([a * pl, 0.45 * ph]), np.array([(a - 0.12) * pl, -0.1 * ph]),
                  np.array([(a + 0.05) * pl, -0.7 * ph]), 24)
    cv.polyline(pts, 1.6e-3, 0.7 * _taper(len(pts), prng, 0.3))
    return cv.sample(cv.blurred(1.2e-3), st)


def _finger_creases(ht: HandTexels, prng: np.random.Generator, palmar: np.ndarray) -> np.ndarray:
    """(N,) flexion-crease depth on the palmar side of the fingers and thumb."""
    out = np.zeros(len(ht.P))
    sigma = max(0.35e-3, 0.5 * ht.mm_per_texel * 1e-3)
    for k, name in enumerate(FINGERS):
        fr = ht.fingers[name]
        j = fr.joints
        seg_len = np.linalg.norm(np.diff(j, axis=0), axis=1)
        if name == "thumb":
            # Thumb MCP (double) and IP creases.
            creases = [(1, 0.0, -0.8e-3, 0.8), (1, 0.0, 1.0e-3, 0.7), (2, 0.0, 0.3e-3, 0.9)]
        else:
            creases = [(0, 0.30, 0.0, 0.8), (0, 0.30, 1.5e-3, 0.5 * prng.random() + 0.2),
                       (1, 0.0, -1.0e-3, 0.9), (1, 0.0, 0.9e-3, 0.75), (2, 0.0, 0.4e-3, 0.8)]
        for seg, frac, offset, strength in creases:
            # Crease across segment ``seg`` at ``frac`` of its length (frac 0: at its proximal joint).
            c = j[seg] + fr.axes[seg] * (frac * seg_len[seg] + offset + prng.normal(0, 0.25e-3))
            axis = fr.axes[seg] if frac > 0 or seg == 0 else fr.axes[seg - 1] + fr.axes[seg]
            axis = axis / np.linalg.norm(axis)
            rel = ht.P - c
            d = rel @ axis
            near = np.abs(d) < 6 * sigma
            if not near.any():
                continue
            # The finger's own texels (skinning weights separate neighbouring fingers).
            idx = np.flatnonzero(near & (ht.finger_w[:, k] > (0.35 if seg == 0 else 0.5)))
            r = rel[idx] - np.outer(d[idx], axis)
            lat = np.linalg.norm(r, axis=1)
            ok = lat < 0.016
            idx, lat = idx[ok], lat[ok]
            dd = d[idx] - 18.0 * lat ** 2 * (1 if seg > 0 else -1)  # slight curvature
            val = strength * np.exp(-0.5 * (dd / sigma) ** 2) * palmar[idx]
            out[idx] = np.maximum(out[idx], val)
    return out


def _knuckles(ht: HandTexels, prng: np.random.Generator, dorsal: np.ndarray, wrinkle_px: float):
    """(patch, wrinkles): dorsal knuckle pigment envelope and wrinkle lines, both (N,) in 0..1."""
    patch = np.zeros(len(ht.P))
    wr = np.zeros(len(ht.P))
    cand = np.flatnonzero(dorsal > 0.01)
    joints = np.concatenate([ht.fingers[name].joints[:3] for name in FINGERS])
    d2 = cdist(ht.P[cand], joints, "sqeuclidean")  # (n, 15)
    for k, name in enumerate(FINGERS):
        fr = ht.fingers[name]
        j = fr.joints
        for jid, (sd, sl, amp, wamp) in ((0, (6.0e-3, 8.0e-3, 0.55, 0.25)), (1, (3.8e-3, 5.5e-3, 1.0, 1.0)),
                                         (2, (2.6e-3, 4.5e-3, 0.6, 0.55))):
            # Knuckle over joint ``jid`` (MCP, PIP, DIP; thumb CMC, MCP, IP).
            axis = fr.axes[jid] + (fr.axes[jid - 1] if jid > 0 else 0)
            axis = axis / np.linalg.norm(axis)
            lat_dir = np.cross(axis, fr.dorsal)
            lat_dir /= np.linalg.norm(lat_dir)
            reach = 3.0 * max(sd, sl) + 0.012
            idx = cand[d2[:, 3 * k + jid] < reach ** 2]
            rel = ht.P[idx] - j[jid]
            d = rel @ axis
            lat = rel @ lat_dir
            w = ht.finger_w[idx, k] + (ht.palm_w[idx] if jid == 0 else 0)
            env = np.exp(-0.5 * ((d / sd) ** 2 + (lat / sl) ** 2)) * dorsal[idx] * (w > 0.3)
            if jid == 0 and name == "thumb":
                env *= 0.5
            patch[idx] = np.maximum(patch[idx], amp * env)
            lam = max(1.7e-3 if jid else 2.4e-3, wrinkle_px * 1e-3)
            phase = (d + prng.uniform(10, 30) * lat ** 2) / lam + prng.random()
            lines = np.clip(np.cos(2 * np.pi * phase), 0, 1) ** 3
            wr[idx] = np.maximum(wr[idx], wamp * lines * env * smoothstep(0.15, 0.6, env))
    return patch, wr


def _pads(ht: HandTexels, palmar: np.ndarray) -> np.ndarray:
    """(N,) 0..1 envelope of the fleshy palmar pads (eminences, fingertip and MCP pads)."""
    pl, ph = ht.palm_len, ht.palm_half_width
    a = ht.palm_st[:, 0] / pl
    c = ht.palm_st[:, 1] / ph
    env = np.zeros(len(ht.P))
    for c0, a0, sc, sa in ((1.0, 0.28, 0.45, 0.25), (-1.05, 0.38, 0.35, 0.3), (0.0, 1.02, 1.1, 0.08)):
        env = np.maximum(env, np.exp(-0.5 * (((c - c0) / sc) ** 2 + ((a - a0) / sa) ** 2)) * (ht.palm_w > 0.2))
    for k, name in enumerate(FINGERS):
        fr = ht.fingers[name]
        idx = np.flatnonzero(ht.weights[:, fr.joint_ids[2]] > 0.3)
        t = ((ht.P[idx] - fr.joints[2]) @ fr.axes[2]) / np.linalg.norm(fr.joints[3] - fr.joints[2])
        env[idx] = np.maximum(env[idx], smoothstep(0.1, 0.55, t))
    return env * palmar


def skin_texture(subject: SkinSubject, size: int = 512, rng: np.random.Generator | None = None,
                 model=None) -> np.ndarray:
    """Paint one skin texture for ``subject`` in the hand's UV layout.

    Args:
        subject: the skin parameters (see :class:`SkinSubject`).
        size: texture side in texels (square).
        rng: per-texture variation (noise, small tone shifts); default: a
            generator seeded from the subject (one fixed texture per subject).
        model: a UV-mapped :class:`obman_gen.hand.HandModel` (default: the
            embedded right hand; the left hand shares its UVs).

    Returns:
        (size, size, 3) uint8 sRGB; texels outside the charts repeat the
        nearest chart texel (edge padding).
    """
    ht = hand_texels(size, model)
    if rng is None:
        rng = np.random.default_rng([int(subject.pattern_seed), 1])
    prng = np.random.default_rng([int(subject.pattern_seed), 0])  # the subject's own layout
    N = len(ht.P)
    dark = (subject.fitzpatrick - 1) / 5.0
    base = subject.base_lab + np.array([rng.normal(0, 0.8), rng.normal(0, 0.5), rng.normal(0, 0.6)])
    L = np.full(N, base[0])
    A = np.full(N, base[1])
    B = np.full(N, base[2])

    palmar = smoothstep(-0.45, 0.45, -ht.side)
    dorsal = 1.0 - palmar
    palm_part = smoothstep(0.25, 0.6, ht.palm_w)

    # Palm: lighter, less saturated, pinker pads.
    L += palmar * subject.palm_lightness
    chroma = 1.0 + palmar * (subject.palm_saturation - 1.0)
    A *= chroma
    B *= chroma
    B -= palmar * 1.5 * (1 - dark)
    pads = _pads(ht, palmar)
    A += pads * subject.palm_redness
    L -= pads * 1.0 * (1 - dark)

    # Low-frequency mottling, redness at fingertips / knuckles.
    # (Fields with features much larger than the mesh edges are evaluated per vertex.)
    vL, vA, vB = (fbm3d(rng, ht.verts, c, octaves=2) for c in (0.03, 0.02, 0.025))
    m1, nA, nB = (ht.from_vertices(x) for x in (vL, vA, vB))
    m2 = fbm3d(rng, ht.P, 0.008, octaves=2)
    mot = subject.mottling
    L += mot * (1.6 * m1 + 0.7 * m2)
    A += mot * (0.9 * nA + 0.3 * m2)
    B += mot * 0.7 * nB
    tips = np.zeros(N)
    for name in FINGERS:
        fr = ht.fingers[name]
        idx = np.flatnonzero(ht.weights[:, fr.joint_ids[2]] > 0.3)
        t = ((ht.P[idx] - fr.joints[2]) @ fr.axes[2]) / np.linalg.norm(fr.joints[3] - fr.joints[2])
        tips[idx] = np.maximum(tips[idx], smoothstep(0.3, 1.0, t))
    A += subject.redness * 3.0 * tips
    L -= subject.redness * 1.0 * tips * (1 - dark)

    # Dorsal knuckles: pigment / redness patch and wrinkles.
    wrinkle_px = 2.2 * ht.mm_per_texel
    patch, wr = _knuckles(ht, prng, dorsal, wrinkle_px)
    L -= patch * (1.0 + 9.0 * subject.knuckle_darkening * (0.3 + dark))
    A += patch * (1.5 * subject.redness * (1 - dark) + 0.8)
    B += patch * 1.0 * dark
    cs = subject.crease_strength
    L -= wr * cs * (4.0 + 5.0 * dark)

    # Palmar creases: palm lines drawn in the palm plane, finger flexion creases.
    palm_sel = np.flatnonzero((palmar > 0.02) & (ht.palm_w > 0.05))
    pc = np.zeros(N)
    pc[palm_sel] = _palm_creases(ht, prng, palm_sel) * palmar[palm_sel] * smoothstep(0.05, 0.45, ht.palm_w[palm_sel])
    fc = _finger_creases(ht, prng, palmar)
    crease = np.maximum(pc, fc)
    # Fine crease network (the skin's texture lines) on the palm.
    psel = np.flatnonzero(palmar > 0.05)
    fine = np.abs(noise3d(rng, ht.P[psel], 1.6e-3 if ht.mm_per_texel < 0.8 else 2.4e-3, order=1))
    crease[psel] = np.maximum(crease[psel], 0.14 * np.clip(1 - fine / 0.25, 0, 1) * palmar[psel])
    L -= crease * cs * (15.0 + 8.0 * dark)
    A += crease * cs * (1.2 + 1.0 * dark)
    B += crease * cs * (0.6 + 2.5 * dark)

    # Dorsal veins (bluish), only on the back of the palm.
    vsel = np.flatnonzero((dorsal > 0.05) & (palm_part > 0.05))
    if subject.vein_tint > 0 and len(vsel):
        ve = _dorsal_veins(ht, prng, vsel) * dorsal[vsel] * palm_part[vsel] * subject.vein_tint
        L[vsel] -= 3.0 * ve
        A[vsel] -= 3.0 * ve
        B[vsel] -= 6.0 * ve

    # Freckles: small darker brown spots on the dorsum (image space: they are tiny).
    if subject.freckles > 0:
        h, w = ht.raster.shape
        canvas = np.zeros((h, w), np.float32)
        cand = np.flatnonzero(dorsal > 0.6)
        nf = int(subject.freckles * 260 * len(cand) / max(1, 14000 * (size / 512) ** 2))
        pick = prng.choice(cand, size=min(nf, len(cand)), replace=False) if nf else []
        for i in pick:
            rad = max(0.6, prng.uniform(0.4, 1.1) / ht.mm_per_texel)
            cv2.circle(canvas, (int(ht.raster.cols[i]) * 4, int(ht.raster.rows[i]) * 4), int(rad * 4),
                       float(prng.uniform(0.4, 1.0)), -1, cv2.LINE_AA, shift=2)
        canvas = cv2.GaussianBlur(canvas, (0, 0), 0.6)
        fr_v = canvas[ht.raster.rows, ht.raster.cols].astype(np.float64)
        L -= fr_v * 9.0
        A += fr_v * 2.0
        B += fr_v * 6.0

    # Nails: plate, lunula, free edge, cuticle fold.
    nail_lab = srgb_to_lab(np.asarray(subject.nail_rgb)) + np.array([rng.normal(0, 1.0), rng.normal(0, 0.6), 0])
    e, t = ht.nail, ht.nail_along
    inside = smoothstep(1.04, 0.94, e)
    fold = smoothstep(1.0, 1.06, e) * smoothstep(1.3, 1.1, e) * (t < 0.2)
    L -= fold * 3.0
    A += fold * 2.0
    nL = np.full(N, nail_lab[0])
    nA = np.full(N, nail_lab[1])
    nB = np.full(N, nail_lab[2])
    # Nail bed shows pinker in the middle, lunula paler at the proximal end, free edge whitish.
    lunula = smoothstep(-0.55, -0.72, t) * smoothstep(0.95, 0.75, e)
    nL += lunula * 9.0
    nA -= lunula * 5.0
    nB -= lunula * 2.0
    free = smoothstep(0.8, 0.93, t)
    nL += free * 10.0
    nA -= free * 6.0
    nB += free * 1.0
    nsel = np.flatnonzero(inside > 0)
    nL[nsel] += 0.7 * noise3d(rng, ht.P[nsel], 0.8e-3, order=1)  # faint texture of the plate
    nL += 1.5 * m2
    L = L + inside * (nL - L)
    A = A + inside * (nA - A)
    B = B + inside * (nB - B)

    # Fine (pore-scale) noise.
    L += 0.6 * rng.standard_normal(N)

    rgb = lab_to_srgb(np.stack([L, A, B], axis=1))
    img = ht.raster.to_image(rgb.astype(np.float32))
    ri, ci = ht.fill_indices()  # edge padding: outside texels repeat the nearest chart texel
    return to_uint8(img[ri, ci])
