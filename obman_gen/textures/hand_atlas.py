"""The hand's texture atlas seen from the surface: the 3-D rest-pose point of every texel.

:func:`hand_texels` rasterises the hand's UV triangles (``vt``/``ft``) and
interpolates, per covered texel, the rest-pose position, normal and skinning
weights of the skin there, plus a few derived fields the skin painter uses:

* ``side``: a smooth dorsal (+1) / palmar (-1) field, continuous across the UV
  seams (it is a per-vertex field, so both copies of a seam vertex agree);
* palm-plane coordinates (along the wrist -> middle knuckle axis and across
  the knuckle line, metres) for palmar creases;
* per-finger frames (bone axes, dorsal direction) and nail coordinates.

Everything is decided from 3-D positions relative to the joints, so the painter
works for any atlas shape; the embedded hand's ``uv_layout`` record (chart
boxes, nail UV centres) is used where present, with geometric fallbacks.
The result is cached per (model, size).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import distance_transform_edt

from .uvraster import UVRaster, rasterize_uv

FINGERS = ("thumb", "index", "middle", "ring", "pinky")


@dataclass
class FingerFrame:
    """Rest-pose geometry of one finger (metres, model frame)."""

    name: str
    joints: np.ndarray    # (4,3): the three joints (MCP/PIP/DIP; thumb CMC/MCP/IP) and the tip
    joint_ids: tuple[int, int, int]
    axes: np.ndarray      # (3,3) unit bone directions of the three segments
    dorsal: np.ndarray    # (3,) unit dorsal direction of the distal segment (nail normal)
    radius: float         # finger radius at the nail (m)
    nail_centre: np.ndarray  # (3,)


@dataclass
class HandTexels:
    """Per-texel surface attributes of the hand atlas (N covered texels)."""

    raster: UVRaster
    size: int
    mm_per_texel: float
    P: np.ndarray          # (N,3) rest-pose positions
    normal: np.ndarray     # (N,3) unit normals
    weights: np.ndarray    # (N,16) skinning weights
    side: np.ndarray       # (N,) smooth dorsal(+1)/palmar(-1) field
    chart_dorsal: np.ndarray  # (N,) bool, texel lies in the dorsal chart
    finger_w: np.ndarray   # (N,5) summed weights of each finger's bones, FINGERS order
    palm_w: np.ndarray     # (N,) weight of the wrist/palm bone
    palm_st: np.ndarray    # (N,2) (along, across) palm-plane coordinates in metres
    palm_len: float        # wrist -> middle MCP distance (m)
    palm_half_width: float  # half the index-MCP -> pinky-MCP distance (m)
    fingers: dict[str, FingerFrame] = field(default_factory=dict)
    nail: np.ndarray = None      # (N,) elliptical nail coordinate (<1 inside a nail), inf elsewhere
    nail_along: np.ndarray = None  # (N,) position along the nail, -1 proximal .. +1 distal
    nail_finger: np.ndarray = None  # (N,) finger index of the nail (or -1)
    verts: np.ndarray = None     # (V,3) rest-pose vertices (for per-vertex fields, interpolated per texel)
    faces: np.ndarray = None     # (F,3) geometric faces matching ``raster.face``

    _fill: tuple | None = None

    def fill_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the nearest covered texel for every texel (edge padding), cached."""
        if self._fill is None:
            _, (ri, ci) = distance_transform_edt(~self.raster.mask, return_indices=True)
            self._fill = (ri, ci)
        return self._fill

    def from_vertices(self, values: np.ndarray) -> np.ndarray:
        """Per-texel interpolation of a per-vertex field (smooth fields are cheaper per vertex)."""
        return self.raster.interpolate(values, self.faces)

    @property
    def skin_mask(self) -> np.ndarray:
        """(H,W) bool: covered texels that are skin (not nail)."""
        m = np.zeros(self.raster.shape, dtype=bool)
        keep = self.nail > 1.15
        m[self.raster.rows[keep], self.raster.cols[keep]] = True
        return m

    @property
    def nail_mask(self) -> np.ndarray:
        m = np.zeros(self.raster.shape, dtype=bool)
        keep = self.nail < 1.0
        m[self.raster.rows[keep], self.raster.cols[keep]] = True
        return m


def vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def _smooth_vertex_field(values: np.ndarray, faces: np.ndarray, iters: int) -> np.ndarray:
    nv = len(values)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    deg = np.bincount(e.ravel(), minlength=nv).astype(np.float64)
    x = values.astype(np.float64)
    for _ in range(iters):
        s = np.zeros(nv)
        np.add.at(s, e[:, 0], x[e[:, 1]])
        np.add.at(s, e[:, 1], x[e[:, 0]])
        x = 0.5 * x + 0.5 * s / np.maximum(deg, 1)
    return x


def _joint_index(names, name: str) -> int:
    return list(names).index(name)


def _palm_dorsal_direction(J: np.ndarray, names, side: str) -> np.ndarray:
    a = J[_joint_index(names, "index1")] - J[0]
    b = J[_joint_index(names, "pinky1")] - J[0]
    n = np.cross(a, b)
    n /= np.linalg.norm(n)
    return -n if side == "right" else n


_CACHE: dict[tuple, HandTexels] = {}
_DEFAULT: list = []


def _default_model():
    if not _DEFAULT:
        from obman_gen.hand import load_hand_model

        _DEFAULT.append(load_hand_model("right"))
    return _DEFAULT[0]


def hand_texels(size: int = 512, model=None) -> HandTexels:
    """Per-texel surface attributes of ``model``'s atlas (default: the embedded right hand).

    Raises:
        ValueError: the model has no UVs (``vt``/``ft``).
    """
    if model is None:
        model = _default_model()
    key = (getattr(model, "sha256", None) or id(model), model.side, int(size))
    if key in _CACHE:
        return _CACHE[key]
    if getattr(model, "vt", None) is None or getattr(model, "ft", None) is None:
        raise ValueError(f"hand model {getattr(model, 'path', model)!s} has no UV coordinates (vt/ft); "
                         "skin textures need a UV-mapped hand")
    ht = _build(model, int(size))
    _CACHE[key] = ht
    return ht


def _build(model, size: int) -> HandTexels:
    v = np.asarray(model.v_template, dtype=np.float64)
    f = np.asarray(model.faces, dtype=np.int64)
    vt = np.asarray(model.vt, dtype=np.float64)
    ft = np.asarray(model.ft, dtype=np.int64)
    J = np.asarray(model.rest_joints, dtype=np.float64)
    names = list(model.joint_names)
    W = np.asarray(model.weights, dtype=np.float64)
    extras = (getattr(model, "extras", None) or {}).get("obman_gen", {}) or {}
    layout = extras.get("uv_layout") or {}
    vn = vertex_normals(v, f)
    # Orientation check: normals should point away from the hand's centre on average.
    if np.mean(np.sum((v - v.mean(0)) * vn, axis=1)) < 0:
        vn = -vn
    dorsal_dir = _palm_dorsal_direction(J, names, model.side)

    r = rasterize_uv(vt, ft, size)
    P = r.interpolate(v, f)
    nrm = r.interpolate(vn, f)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    wt = r.interpolate(W, f)

    # Dorsal / palmar side per vertex corner, smoothed into a continuous field.
    if "dorsal" in layout:
        u0, v0, u1, v1 = layout["dorsal"]
        corner_dorsal = (vt[ft][..., 0] >= u0 - 1e-6) & (vt[ft][..., 0] <= u1 + 1e-6)
    else:
        corner_dorsal = (vn[f] @ dorsal_dir) > 0  # (F,3)
    dv = np.zeros(len(v))
    cnt = np.zeros(len(v))
    np.add.at(dv, f.ravel(), np.where(corner_dorsal.ravel(), 1.0, -1.0))
    np.add.at(cnt, f.ravel(), 1.0)
    vside = dv / np.maximum(cnt, 1)  # +-1 inside a chart, in between on the seam
    vside = _smooth_vertex_field(vside, f, iters=2)
    side = r.interpolate(vside, f)
    fc_dorsal = corner_dorsal.mean(1) > 0.5
    chart_dorsal = fc_dorsal[r.face]

    # Palm frame.
    j_idx, j_mid, j_pnk = (J[_joint_index(names, n)] for n in ("index1", "middle1", "pinky1"))
    along = j_mid - J[0]
    palm_len = float(np.linalg.norm(along))
    along /= palm_len
    across = j_idx - j_pnk
    across -= along * (across @ along)
    palm_half = 0.5 * float(np.linalg.norm(j_idx - j_pnk))
    across /= np.linalg.norm(across)
    mid_across = 0.5 * ((j_idx - J[0]) @ across + (j_pnk - J[0]) @ across)
    palm_st = np.stack([(P - J[0]) @ along, (P - J[0]) @ across - mid_across], axis=1)

    # Fingers.
    tips = getattr(model, "tip_vertex_ids", None) or {}
    frames: dict[str, FingerFrame] = {}
    finger_w = np.zeros((len(P), 5))
    nail_uv = layout.get("nails", {})
    for k, name in enumerate(FINGERS):
        ids = tuple(_joint_index(names, f"{name}{i}") for i in (1, 2, 3))
        finger_w[:, k] = wt[:, list(ids)].sum(1)
        j3 = J[ids[2]]
        if name in tips:
            tip = v[int(tips[name])]
        else:  # farthest vertex of the distal part along the distal bone
            d = J[ids[2]] - J[ids[1]]
            sel = W[:, ids[2]] > 0.5
            tip = v[sel][np.argmax((v[sel] - j3) @ d)]
        pts = np.stack([J[ids[0]], J[ids[1]], j3, tip])
        axes = np.diff(pts, axis=0)
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        if name in nail_uv:
            uv = r.uv
            i = int(np.argmin(np.linalg.norm(uv - np.asarray(nail_uv[name]), axis=1)))
            centre, n_c = P[i], nrm[i]
        else:
            a = j3 + 0.6 * (tip - j3)
            sel = np.flatnonzero((W[:, ids[2]] > 0.5) & (np.linalg.norm(v - a, axis=1) < 0.6 * np.linalg.norm(tip - j3)))
            i = sel[np.argmax((v[sel] - a) @ dorsal_dir)] if len(sel) else int(np.argmin(np.linalg.norm(v - a, axis=1)))
            centre, n_c = v[i], vn[i]
        near = (np.linalg.norm(P - centre, axis=1) < 0.004) & chart_dorsal
        if near.sum() >= 3:  # average normal around the centre: steadier than one texel's
            n_c = nrm[near].mean(0)
        dn = n_c - axes[2] * (n_c @ axes[2])
        dn /= np.linalg.norm(dn)
        # Radius: distance of the nail centre from the distal bone line.
        rel = centre - j3
        radius = float(np.linalg.norm(rel - axes[2] * (rel @ axes[2])))
        frames[name] = FingerFrame(name, pts, ids, axes, dn, max(radius, 0.004), centre)

    # Nails: an elliptical patch on the dorsal side of each distal phalanx.
    nail = np.full(len(P), np.inf)
    nail_along = np.zeros(len(P))
    nail_finger = np.full(len(P), -1)
    for k, name in enumerate(FINGERS):
        fr = frames[name]
        L3 = float(np.linalg.norm(fr.joints[3] - fr.joints[2]))
        lat = np.cross(fr.axes[2], fr.dorsal)
        d = P - fr.nail_centre
        a, l, h = d @ fr.axes[2], d @ lat, d @ fr.dorsal
        half_len = (0.36 if name != "thumb" else 0.34) * L3
        half_w = (0.78 if name != "thumb" else 0.82) * fr.radius
        an = a / half_len
        # Squarer distal end, rounder cuticle end.
        e = np.where(an > 0, (np.abs(an) ** 3 + np.abs(l / half_w) ** 3) ** (1 / 3),
                     np.sqrt(an ** 2 + (l / half_w) ** 2))
        ok = (h > -0.6 * fr.radius) & chart_dorsal & (finger_w[:, k] > 0.4) & (np.abs(a) < 2 * half_len)
        better = ok & (e < nail)
        nail[better], nail_along[better], nail_finger[better] = e[better], an[better], k

    texels_per_m = layout.get("texels_per_metre_at_1024")
    if texels_per_m:
        mm = 1000.0 / (float(texels_per_m) * size / 1024.0)
    else:  # from areas: 3-D skin area over UV area
        t3 = v[f]
        a3 = 0.5 * np.linalg.norm(np.cross(t3[:, 1] - t3[:, 0], t3[:, 2] - t3[:, 0]), axis=1).sum()
        t2 = vt[ft]
        a2 = 0.5 * np.abs(np.cross(t2[:, 1] - t2[:, 0], t2[:, 2] - t2[:, 0])).sum()
        mm = 1000.0 * np.sqrt(a3 / a2) / size
    return HandTexels(raster=r, size=size, mm_per_texel=float(mm), P=P, normal=nrm, weights=wt, side=side,
                      chart_dorsal=chart_dorsal, finger_w=finger_w, palm_w=wt[:, 0], palm_st=palm_st,
                      palm_len=palm_len, palm_half_width=palm_half, fingers=frames, nail=nail,
                      nail_along=nail_along, nail_finger=nail_finger, verts=v, faces=f)


def skin_mask(size: int = 512, model=None) -> np.ndarray:
    """(H,W) bool: texels of the hand atlas that are skin (inside a chart, not a nail)."""
    return hand_texels(size, model).skin_mask
