"""Printed graphics: product labels with bands, brand lettering, emblems, small text and barcodes.

A label is designed on a canvas in millimetres (x around the object, y up),
then sampled at the label texels' (x, y). Lettering uses OpenCV's Hershey
fonts with random letters: it reads as print without being real words.
"""
from __future__ import annotations

import cv2
import numpy as np

from .palettes import brand_palette, choice

FONTS = (cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_TRIPLEX,
         cv2.FONT_HERSHEY_COMPLEX, cv2.FONT_HERSHEY_PLAIN, cv2.FONT_HERSHEY_SCRIPT_SIMPLEX)
_LETTERS = "ABCDEFGHIJKLMNOPRSTUVWYZ"


def _word(rng: np.random.Generator, lo: int, hi: int) -> str:
    return "".join(rng.choice(list(_LETTERS), size=int(rng.integers(lo, hi + 1))))


class Canvas:
    """An RGB float canvas over [0,width_mm] x [0,height_mm] (y up), ``px_mm`` per pixel."""

    def __init__(self, width_mm: float, height_mm: float, px_mm: float, background):
        self.px = px_mm
        self.w = max(8, int(np.ceil(width_mm / px_mm)))
        self.h = max(8, int(np.ceil(height_mm / px_mm)))
        self.width_mm, self.height_mm = width_mm, height_mm
        self.img = np.empty((self.h, self.w, 3), np.float32)
        self.img[:] = np.asarray(background, np.float32)

    def xy(self, x_mm: float, y_mm: float) -> tuple[int, int]:
        return int(round(x_mm / self.px)), int(round((self.height_mm - y_mm) / self.px))

    def rect(self, x0, y0, x1, y1, color) -> None:
        cv2.rectangle(self.img, self.xy(x0, y1), self.xy(x1, y0), tuple(float(c) for c in color), -1, cv2.LINE_AA)

    def ellipse(self, cx, cy, rx, ry, color, thickness_mm: float | None = None) -> None:
        th = -1 if thickness_mm is None else max(1, int(round(thickness_mm / self.px)))
        cv2.ellipse(self.img, self.xy(cx, cy), (max(1, int(rx / self.px)), max(1, int(ry / self.px))), 0, 0, 360,
                    tuple(float(c) for c in color), th, cv2.LINE_AA)

    def text(self, s: str, cx, cy, height_mm: float, color, font=cv2.FONT_HERSHEY_SIMPLEX,
             max_width_mm: float | None = None, bold: float = 0.12) -> tuple[float, float]:
        """Centred text of cap height ~``height_mm``; returns its (width, height) in mm."""
        base = 22.0  # Hershey cap height at scale 1, pixels
        scale = height_mm / self.px / base
        th = max(1, int(round(bold * height_mm / self.px)))
        (tw, tht), _ = cv2.getTextSize(s, font, scale, th)
        if max_width_mm is not None and tw * self.px > max_width_mm:
            f = max_width_mm / (tw * self.px)
            scale *= f
            th = max(1, int(round(th * f)))
            (tw, tht), _ = cv2.getTextSize(s, font, scale, th)
        x, y = self.xy(cx, cy)
        cv2.putText(self.img, s, (x - tw // 2, y + tht // 2), font, scale, tuple(float(c) for c in color), th,
                    cv2.LINE_AA)
        return tw * self.px, tht * self.px

    def text_block(self, rng, x0, y0, x1, y1, line_mm: float, color) -> None:
        """Rows of word-like marks (small print) filling a box."""
        y = y1 - line_mm
        while y > y0:
            x = x0
            end = x1 - rng.uniform(0, 0.3) * (x1 - x0) if rng.random() < 0.3 else x1
            while x < end:
                wl = rng.uniform(1.5, 5.5) * line_mm
                self.rect(x, y, min(x + wl, end), y + 0.55 * line_mm, color)
                x += wl + 0.6 * line_mm
            y -= 1.7 * line_mm

    def barcode(self, rng, x0, y0, w, h) -> None:
        self.rect(x0 - 1.5, y0 - 1.5, x0 + w + 1.5, y0 + h + 1.5, (0.97, 0.97, 0.96))
        x = x0
        while x < x0 + w:
            bw = rng.choice([0.25, 0.35, 0.5, 0.7])
            if rng.random() < 0.55:
                self.rect(x, y0 + 0.12 * h, x + bw, y0 + h, (0.02, 0.02, 0.02))
            x += bw

    def sample(self, x_mm: np.ndarray, y_mm: np.ndarray, wrap_x: bool = True) -> np.ndarray:
        """(n,3) bilinear lookup; ``wrap_x``: the canvas wraps around in x (labels on revolved objects)."""
        mx = (np.asarray(x_mm) / self.px).astype(np.float32)
        my = ((self.height_mm - np.asarray(y_mm)) / self.px).astype(np.float32)
        n = len(mx)
        side = int(np.ceil(np.sqrt(max(n, 1))))
        pad = side * side - n
        mx2 = np.pad(mx, (0, pad)).reshape(side, side)
        my2 = np.pad(my, (0, pad)).reshape(side, side)
        border = cv2.BORDER_WRAP if wrap_x else cv2.BORDER_REPLICATE
        out = cv2.remap(self.img, mx2, my2, cv2.INTER_LINEAR, borderMode=border)
        return out.reshape(-1, 3)[:n].astype(np.float64)


def product_label(rng: np.random.Generator, width_mm: float, height_mm: float, px_mm: float = 0.3,
                  metallic_base=None) -> Canvas:
    """A wrap-around product label: colour bands, brand lettering and emblem (front, x ~ 3/4 of
    the width: the object's +z side for revolved UVs), small print and a barcode (back)."""
    pal = brand_palette(rng)
    bg = pal[2] if rng.random() < 0.45 else pal[0]
    if metallic_base is not None and rng.random() < 0.4:
        bg = metallic_base
    fg = pal[0] if bg is not pal[0] else pal[2]
    cv = Canvas(width_mm, height_mm, px_mm, bg)
    H, W = height_mm, width_mm
    # Bands at the top and bottom.
    for _ in range(int(rng.integers(0, 4))):
        t = rng.uniform(0.03, 0.18) * H
        y = choice(rng, [0.0, H - t]) if rng.random() < 0.7 else rng.uniform(0.1, 0.8) * H
        cv.rect(0, y, W, y + t, pal[int(rng.integers(0, 4))])
    if rng.random() < 0.5:  # a diagonal or wavy swoosh across the front
        for k in range(2):
            cx, cy = rng.uniform(0.5, 1.0) * W, rng.uniform(-0.2, 0.4) * H
            cv.ellipse(cx, cy, rng.uniform(0.3, 0.6) * W, rng.uniform(0.25, 0.5) * H, pal[1],
                       thickness_mm=rng.uniform(0.04, 0.12) * H)
    front = 0.75 * W
    panel_w = min(0.42 * W, 1.6 * H)
    # Emblem behind the brand name.
    if rng.random() < 0.65:
        col = pal[1] if rng.random() < 0.6 else pal[3]
        if rng.random() < 0.5:
            cv.ellipse(front, 0.58 * H, 0.5 * panel_w, rng.uniform(0.2, 0.3) * H, col)
        else:
            cv.rect(front - 0.5 * panel_w, 0.42 * H, front + 0.5 * panel_w, 0.74 * H, col)
        txt_col = fg if not np.allclose(col, fg) else pal[2]
    else:
        txt_col = fg
    cv.text(_word(rng, 3, 7), front, 0.58 * H, rng.uniform(0.12, 0.2) * H, txt_col, font=choice(rng, FONTS[:4]),
            max_width_mm=0.9 * panel_w, bold=rng.uniform(0.08, 0.18))
    cv.text(_word(rng, 4, 10), front, 0.33 * H, rng.uniform(0.05, 0.08) * H, fg, font=choice(rng, FONTS),
            max_width_mm=0.9 * panel_w, bold=0.1)
    if rng.random() < 0.6:
        cv.text(_word(rng, 2, 5), front, 0.84 * H, 0.05 * H, fg, font=choice(rng, FONTS[:4]), max_width_mm=0.6 * panel_w)
    # Back: small print and a barcode.
    back = 0.25 * W
    bw = min(0.3 * W, 1.2 * H)
    cv.text_block(rng, back - 0.5 * bw, 0.45 * H, back + 0.5 * bw, 0.85 * H, max(0.6, 0.025 * H), fg)
    cv.barcode(rng, back - 0.25 * bw, 0.12 * H, 0.5 * bw, min(0.22 * H, 14.0))
    return cv
