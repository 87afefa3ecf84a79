"""Skinning weights: mostly rigid parts that blend smoothly across each joint.

Every vertex belongs to one finger chain (or to the palm) and has an arc-length
coordinate ``s`` along that chain (0 at the chain's first joint, negative toward
the wrist). Along a chain the weights are a partition of unity of smoothsteps
centred on the joints:

    palm   = 1 - S(s / w1)
    bone 1 = S(s / w1) - S((s - s2) / w2)
    bone 2 = S((s - s2) / w2) - S((s - s3) / w3)
    bone 3 = S((s - s3) / w3)

with ``S`` a smoothstep over [-1, 1] and ``w_k`` a few millimetres, so each part
is rigid away from its joints. A light Laplacian smoothing over the mesh near the
seams where neighbouring vertices fall in different chains (the webs, the
thenar) then removes the jumps there.
The dominant joint of a vertex is its rigid part: palm = wrist (0), a phalanx
between joint j and its child = joint j, a fingertip = the finger's third joint.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from obman_gen.geometry.meshing import project_polyline

from ..schema import N_JOINTS
from .skeleton import FINGER_JOINTS, Skeleton

#: Blend half-widths (m) at the three joints of each chain.
BLEND: dict[str, tuple[float, float, float]] = {
    "index": (0.010, 0.0045, 0.0035),
    "middle": (0.010, 0.0045, 0.0035),
    "ring": (0.010, 0.0045, 0.0035),
    "pinky": (0.009, 0.0040, 0.0030),
    "thumb": (0.015, 0.0070, 0.0050),
}
CHAINS: tuple[str, ...] = tuple(FINGER_JOINTS)
SMOOTH_ITERS = 3


@dataclass(frozen=True)
class ChainCoords:
    """Per-vertex chain membership: ``chain`` (V,) index into :data:`CHAINS`, ``s`` (V,) metres."""

    chain: np.ndarray
    s: np.ndarray


def smoothstep(t: np.ndarray) -> np.ndarray:
    """C1 step: 0 for t <= -1, 1 for t >= 1."""
    x = np.clip(0.5 * (t + 1.0), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def chain_polyline(skel: Skeleton, finger: str) -> tuple[np.ndarray, np.ndarray]:
    """(5,3) points and (5,) arc-length of a chain: virtual metacarpal base, 3 joints, tip."""
    j1, j2, j3 = FINGER_JOINTS[finger]
    back = 0.03 if finger == "thumb" else 0.07
    pts = np.stack([skel.J[j1] - back * skel.direction[j1], skel.J[j1], skel.J[j2], skel.J[j3], skel.bone_end[j3]])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    arc = np.concatenate([[-back], np.cumsum(seg) - back])
    return pts, arc


def chain_coords(skel: Skeleton, verts: np.ndarray, part_distance: np.ndarray) -> ChainCoords:
    """Chain membership and arc length of every vertex.

    Args:
        verts: (V,3) rest vertices.
        part_distance: (V,16) distance of each vertex to the skin primitives of each bone
            (column 0: palm); a vertex nearest a finger's primitives belongs to that finger,
            a palm vertex to the chain whose axis is nearest.
    """
    dist = np.zeros((len(verts), len(CHAINS)))
    arc = np.zeros((len(verts), len(CHAINS)))
    for c, finger in enumerate(CHAINS):
        dist[:, c], arc[:, c] = project_polyline(verts, *chain_polyline(skel, finger))
    owner = np.argmin(part_distance, axis=1)
    chain = np.argmin(dist, axis=1)
    for c, finger in enumerate(CHAINS):
        chain[np.isin(owner, FINGER_JOINTS[finger])] = c
    return ChainCoords(chain=chain, s=arc[np.arange(len(verts)), chain])


def chain_weights(skel: Skeleton, coords: ChainCoords) -> np.ndarray:
    """(V,16) unsmoothed weights from chain coordinates."""
    W = np.zeros((len(coords.s), N_JOINTS))
    for c, finger in enumerate(CHAINS):
        idx = np.flatnonzero(coords.chain == c)
        s = coords.s[idx]
        j1, j2, j3 = FINGER_JOINTS[finger]
        s2 = skel.length[j1]
        s3 = s2 + skel.length[j2]
        w1, w2, w3 = BLEND[finger]
        a, b, d = smoothstep(s / w1), smoothstep((s - s2) / w2), smoothstep((s - s3) / w3)
        W[idx, 0] = 1.0 - a
        W[idx, j1] = a - b
        W[idx, j2] = b - d
        W[idx, j3] = d
    return W


def smooth_weights(W: np.ndarray, faces: np.ndarray, chain: np.ndarray, iters: int = SMOOTH_ITERS,
                   alpha: float = 0.5) -> np.ndarray:
    """Laplacian smoothing over the mesh graph near chain seams only (two rings around any
    edge joining vertices of different chains); rows stay non-negative and sum to 1."""
    import trimesh  # a build's import: the body's skinning helpers are read by render workers too

    mesh = trimesh.Trimesh(np.zeros((len(W), 3)), faces, process=False)
    edges = mesh.edges_unique
    deg = np.bincount(edges.ravel(), minlength=len(W)).astype(float)
    seam = np.zeros(len(W), bool)
    cross = chain[edges[:, 0]] != chain[edges[:, 1]]
    seam[edges[cross].ravel()] = True
    for _ in range(2):
        grow = seam.copy()
        grow[edges[seam[edges[:, 0]], 1]] = True
        grow[edges[seam[edges[:, 1]], 0]] = True
        seam = grow
    for _ in range(iters):
        acc = np.zeros_like(W)
        np.add.at(acc, edges[:, 0], W[edges[:, 1]])
        np.add.at(acc, edges[:, 1], W[edges[:, 0]])
        W = np.where(seam[:, None], (1 - alpha) * W + alpha * acc / deg[:, None], W)
    W = np.clip(W, 0.0, None)
    return W / W.sum(axis=1, keepdims=True)


def skinning_weights(skel: Skeleton, verts: np.ndarray, faces: np.ndarray,
                     part_distance: np.ndarray) -> tuple[np.ndarray, ChainCoords]:
    """(V,16) smooth skinning weights (rows sum to 1) and the chain coordinates used."""
    coords = chain_coords(skel, verts, part_distance)
    return smooth_weights(chain_weights(skel, coords), faces, coords.chain), coords


def check_tip_parts(tips: dict[str, int], weights: np.ndarray) -> None:
    """Raise if a fingertip vertex is not skinned mostly to its finger's distal joint."""
    dominant = weights.argmax(axis=1)
    for finger, vid in tips.items():
        if dominant[vid] != FINGER_JOINTS[finger][2]:
            raise RuntimeError(f"fingertip vertex {vid} of the {finger} follows joint {dominant[vid]}, "
                               f"not its distal joint {FINGER_JOINTS[finger][2]}")
