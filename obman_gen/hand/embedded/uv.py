"""UV charts of the hand: one dorsal and one palmar chart, flattened by LSCM + ARAP.

The skin is cut along the hand's outline, i.e. where a smooth "dorsal-ness"
field changes sign (per part: height above the bone along its nail-side
normal; palm: height above the palm's mid-plane; blended by the skinning
weights). Each side is a topological disk, flattened by least-squares
conformal maps (Lévy et al. 2002) and then relaxed as-rigid-as-possible (Liu
et al. 2008), so both angles and areas stay close to the skin's and each chart
looks like a hand print. The flattening works on a copy of the skin posed with
the fingers fanned apart (:func:`spread_pose`) so neighbouring finger strips do
not overlap in the chart. Seam vertices get one ``vt`` entry per chart
(OBJ-style separate UV stream); vertices are never duplicated.

Layout in the unit square (u right, v up; both charts at the same texel
density, fingers pointing to +v):

* ``u`` in [0, 0.5]: the DORSUM (back of the hand, nails), seen from outside:
  thumb on the left, pinky on the right; the nails are at the top end of each
  finger strip (their UV centres are recorded in ``uv_layout['nails']``).
* ``u`` in [0.5, 1]: the PALM, seen from outside: thumb on the right; finger
  pads at the top of each strip, thenar bottom right, the wrist at the bottom.
* Each half of the wrist cap belongs to its side's chart (bottom edge).

Every ``ft`` triangle has positive (counter-clockwise) area in UV.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import splu, spsolve

from ..lbs import lbs
from ..schema import PARENTS
from .kinematics import pose_from_dofs
from .shape_space import PALM_CENTRE_Y
from .skeleton import FINGER_JOINTS, Skeleton

MARGIN = 0.02


def dorsal_field(skel: Skeleton, verts: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(V,) signed height of each vertex above the hand's mid-surface (positive: dorsal)."""
    s = weights[:, 0] * (verts[:, 1] - PALM_CENTRE_Y)
    for j in range(1, 16):
        s += weights[:, j] * ((verts - skel.J[j]) @ skel.dorsal[j])
    return s


def _face_adjacency(faces: np.ndarray) -> sp.csr_matrix:
    he = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    fid = np.tile(np.arange(len(faces)), 3)
    key = np.sort(he, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, fid = key[order], fid[order]
    same = np.all(key[1:] == key[:-1], axis=1)
    a, b = fid[:-1][same], fid[1:][same]
    n = len(faces)
    return sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)).tocsr() + \
        sp.coo_matrix((np.ones(len(a)), (b, a)), shape=(n, n)).tocsr()


def split_sides(skel: Skeleton, verts: np.ndarray, faces: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(F,) bool, True for dorsal faces; each side is made one connected piece."""
    s = dorsal_field(skel, verts, weights)
    dorsal = s[faces].mean(axis=1) > 0
    adj = _face_adjacency(faces)
    for _ in range(10):
        changed = False
        for side in (True, False):
            mask = dorsal == side
            idx = np.flatnonzero(mask)
            n, lab = connected_components(adj[idx][:, idx], directed=False)
            if n > 1:
                keep = np.argmax(np.bincount(lab))
                dorsal[idx[lab != keep]] = not side
                changed = True
        if not changed:
            return dorsal
    raise RuntimeError("could not split the hand skin into two connected UV charts")


def lscm(verts: np.ndarray, faces: np.ndarray, pins: tuple[int, int]) -> np.ndarray:
    """Least-squares conformal map of a disk-like patch: (n,3), (m,3) -> (n,2).

    ``pins`` are two local vertex ids mapped to (0,0) and (|p1-p0|, 0).
    """
    n = len(verts)
    p0, p1, p2 = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    nrm = np.cross(p1 - p0, p2 - p0)
    area2 = np.linalg.norm(nrm, axis=1)
    nrm /= area2[:, None]
    e1 = (p1 - p0) / np.linalg.norm(p1 - p0, axis=1, keepdims=True)
    e2 = np.cross(nrm, e1)
    q = np.stack([np.zeros((len(faces), 2)),
                  np.stack([np.sum((p1 - p0) * e1, 1), np.zeros(len(faces))], 1),
                  np.stack([np.sum((p2 - p0) * e1, 1), np.sum((p2 - p0) * e2, 1)], 1)], axis=1)
    # grad phi_l = perp(q_{l+2} - q_{l+1}) / (2A), perp(x, y) = (-y, x)
    rows, cols, vals = [], [], []
    w = 1.0 / np.sqrt(area2)  # sqrt(A) / (2A) up to a constant
    for l in range(3):
        e = q[:, (l + 2) % 3] - q[:, (l + 1) % 3]
        gx, gy = -e[:, 1], e[:, 0]          # grad phi_l (times 2A)
        px, py = -gy, gx                    # perp(grad phi_l)
        vid = faces[:, l]
        t = np.arange(len(faces))
        # Residual r = grad v - perp(grad u); row 2t: x component, row 2t+1: y component.
        rows += [2 * t, 2 * t, 2 * t + 1, 2 * t + 1]
        cols += [n + vid, vid, n + vid, vid]
        vals += [w * gx, -w * px, w * gy, -w * py]
    A = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(2 * len(faces), 2 * n)).tocsr()
    fixed = np.array([pins[0], pins[1], n + pins[0], n + pins[1]])
    fixed_val = np.array([0.0, np.linalg.norm(verts[pins[1]] - verts[pins[0]]), 0.0, 0.0])
    free = np.setdiff1d(np.arange(2 * n), fixed)
    Af, Ac = A[:, free], A[:, fixed]
    rhs = -Ac @ fixed_val
    x = np.zeros(2 * n)
    x[fixed] = fixed_val
    x[free] = spsolve((Af.T @ Af).tocsc(), Af.T @ rhs)
    return np.stack([x[:n], x[n:]], axis=1)


def _local_triangles(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,3,2) isometric 2D coordinates of each triangle (counter-clockwise seen from outside)."""
    p0, p1, p2 = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    nrm = np.cross(p1 - p0, p2 - p0)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    e1 = (p1 - p0) / np.linalg.norm(p1 - p0, axis=1, keepdims=True)
    e2 = np.cross(nrm, e1)
    z = np.zeros(len(faces))
    return np.stack([np.stack([z, z], 1),
                     np.stack([np.sum((p1 - p0) * e1, 1), z], 1),
                     np.stack([np.sum((p2 - p0) * e1, 1), np.sum((p2 - p0) * e2, 1)], 1)], axis=1)


def arap(verts: np.ndarray, faces: np.ndarray, uv: np.ndarray, iters: int = 30) -> np.ndarray:
    """As-rigid-as-possible parameterisation (local/global, cotangent weights) from ``uv``."""
    n = len(verts)
    x = _local_triangles(verts, faces)
    # cot of the angle at each corner k weighs the opposite edge (k+1, k+2).
    cot = np.zeros((len(faces), 3))
    for k in range(3):
        a, b = x[:, (k + 1) % 3] - x[:, k], x[:, (k + 2) % 3] - x[:, k]
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        cot[:, k] = np.sum(a * b, 1) / np.maximum(np.abs(cross), 1e-20)
    w = 0.5 * np.maximum(cot, 1e-3)
    I = np.concatenate([faces[:, (k + 1) % 3] for k in range(3)])
    Jv = np.concatenate([faces[:, (k + 2) % 3] for k in range(3)])
    W = np.concatenate([w[:, k] for k in range(3)])
    L = sp.coo_matrix((np.concatenate([-W, -W, W, W]), (np.concatenate([I, Jv, I, Jv]), np.concatenate([Jv, I, I, Jv]))),
                      shape=(n, n)).tocsr()
    # Pin vertex 0 (translation); the rest is free.
    free = np.arange(1, n)
    Lf = splu(L[free][:, free].tocsc())
    dx = np.stack([x[:, (k + 1) % 3] - x[:, (k + 2) % 3] for k in range(3)], axis=1)  # (m,3,2) edge vectors
    for _ in range(iters):
        du = np.stack([uv[faces[:, (k + 1) % 3]] - uv[faces[:, (k + 2) % 3]] for k in range(3)], axis=1)
        S = np.einsum("mk,mki,mkj->mij", w, du, dx)
        U, _, Vt = np.linalg.svd(S)
        D = np.ones((len(faces), 2))
        D[:, 1] = np.sign(np.linalg.det(U @ Vt))
        R = U @ (D[:, :, None] * Vt)
        rhs = np.zeros((n, 2))
        for k in range(3):
            e = np.einsum("mij,mj->mi", R, dx[:, k]) * w[:, k : k + 1]
            np.add.at(rhs, faces[:, (k + 1) % 3], e)
            np.add.at(rhs, faces[:, (k + 2) % 3], -e)
        b = rhs[free] - L[free][:, [0]] @ uv[[0]]
        uv = uv.copy()
        uv[free] = Lf.solve(b)
    return uv


def _chart(verts: np.ndarray, faces: np.ndarray, vids: np.ndarray, wrist: np.ndarray, knuckle: np.ndarray) -> np.ndarray:
    """UVs (len(vids),2) of one side: LSCM then ARAP, rotated so wrist->knuckle is +v, metres."""
    local = {int(v): i for i, v in enumerate(vids)}
    lf = np.vectorize(local.__getitem__)(faces)
    lv = verts[vids]
    a = int(np.argmin(np.linalg.norm(lv - wrist, axis=1)))
    b = int(np.argmin(np.linalg.norm(lv - knuckle, axis=1)))
    # Pins on the nearly flat back/front of the palm, where 3D distance ~ flattened distance.
    uv = arap(lv, lf, lscm(lv, lf, (a, b)))
    d = uv[b] - uv[a]
    ang = np.arctan2(d[0], d[1])  # rotate d onto +v
    c, s = np.cos(ang), np.sin(ang)
    uv = (uv - uv[a]) @ np.array([[c, -s], [s, c]]).T
    # Same scale as 3D (LSCM with two pins is close to it; fix it by area).
    t3 = verts[faces]
    a3 = 0.5 * np.linalg.norm(np.cross(t3[:, 1] - t3[:, 0], t3[:, 2] - t3[:, 0]), axis=1).sum()
    t2 = uv[lf]
    a2 = 0.5 * np.abs(np.cross(t2[:, 1] - t2[:, 0], t2[:, 2] - t2[:, 0])).sum()
    return uv * np.sqrt(a3 / a2)


def spread_pose(skel: Skeleton, verts: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The skin with the fingers fanned far apart (beyond their limits), for flattening.

    Flattened side by side, the dorsal halves of neighbouring fingers are wider than
    their spacing; fanning them first keeps the strips apart in the chart. The
    parts are rigid, so distortion relative to the rest skin stays small.
    """
    dofs = np.zeros((15, 3))
    for finger, abd in (("index", 0.45), ("middle", 0.12), ("ring", -0.30), ("pinky", -0.70)):
        dofs[FINGER_JOINTS[finger][0] - 1, 1] = abd
    dofs[FINGER_JOINTS["thumb"][0] - 1, 0] = -0.35  # extend the thumb away from the index
    pose = np.concatenate([np.zeros(3), pose_from_dofs(dofs, skel.joint_axes)])[None]
    # Append the joints as extra "vertices" so a selection regressor yields them exactly.
    n = len(verts)
    v_all = np.concatenate([verts, skel.J])
    w_all = np.concatenate([weights, np.eye(16)])
    reg = np.zeros((16, n + 16))
    reg[np.arange(16), n + np.arange(16)] = 1.0
    v, _, _ = lbs(v_all, np.zeros((n + 16, 3, 1)), np.zeros((n + 16, 3, 135)), reg, w_all, PARENTS, pose,
                  np.zeros((1, 1)))
    return v[0, :n]


def uv_charts(skel: Skeleton, verts: np.ndarray, faces: np.ndarray,
              weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
    """Texture coordinates of the hand.

    The charts are cut on the rest skin and flattened from :func:`spread_pose`.

    Returns:
        vt (T,2) in [0,1], ft (F,3) indices into vt, and a layout record (plain types):
        chart boxes, nail centres per finger, texels per metre at 1 px = 1/1024.
    """
    dorsal = split_sides(skel, verts, faces, weights)
    flat_src = spread_pose(skel, verts, weights)
    wrist = np.array([skel.J[0, 0] + 0.01, 0.0, 0.0])
    knuckle = skel.J[FINGER_JOINTS["middle"][0]]
    charts = {}
    for name, mask in (("dorsal", dorsal), ("palmar", ~dorsal)):
        fsel = faces[mask]
        vids = np.unique(fsel)
        charts[name] = (mask, vids, _chart(flat_src, fsel, vids, wrist, knuckle))
    # One scale for both charts so texel density matches; each fits its half with a margin.
    spans = [uv.max(0) - uv.min(0) for _, _, uv in charts.values()]
    scale = min(min((0.5 - 2 * MARGIN) / s[0], (1.0 - 2 * MARGIN) / s[1]) for s in spans)
    vt_parts, ft = [], np.zeros_like(faces)
    layout: dict = {"texels_per_metre_at_1024": float(scale * 1024)}
    offset = 0
    for k, (name, (mask, vids, uv)) in enumerate(charts.items()):
        lo, hi = uv.min(0), uv.max(0)
        centre = np.array([0.25 + 0.5 * k, 0.5])
        uvn = (uv - 0.5 * (lo + hi)) * scale + centre
        lookup = np.full(len(verts), -1)
        lookup[vids] = np.arange(len(vids)) + offset
        ft[mask] = lookup[faces[mask]]
        vt_parts.append(uvn)
        layout[name] = [float(x) for x in (*uvn.min(0), *uvn.max(0))]
        offset += len(vids)
        if name == "dorsal":
            nails = {}
            for finger, (_, _, j3) in FINGER_JOINTS.items():
                centre3 = skel.J[j3] + 0.62 * skel.length[j3] * skel.direction[j3] \
                    + skel.squash[j3] * skel.r_end[j3] * skel.dorsal[j3]
                i = int(np.argmin(np.linalg.norm(verts[vids] - centre3, axis=1)))
                nails[finger] = [float(x) for x in uvn[i]]
            layout["nails"] = nails
    return np.concatenate(vt_parts), ft, layout
