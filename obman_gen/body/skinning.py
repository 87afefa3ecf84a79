"""Skinning weights: rigid parts along kinematic chains, blended smoothly across each joint.

Every vertex belongs to one chain of :data:`.skeleton.CHAINS` (the chain of the
primitive it lies nearest) and has an arc-length coordinate ``s`` along that
chain's polyline. Along a chain the weights are a partition of unity of
smoothsteps centred near the joints (the embedded hand's scheme,
:mod:`obman_gen.hand.embedded.skinning`); a Laplacian smoothing near the seams
between chains (armpits, groin, neck base) then removes the jumps there.

The right forearm's distal end is rigid on ``right_wrist`` from
:data:`WRIST_RIGID` before the wrist joint on, so the part that meets the hand's
stump always moves exactly with the hand's frame.
"""
from __future__ import annotations

import numpy as np

from obman_gen.geometry.meshing import project_polyline

from ..hand.embedded.skinning import smooth_weights, smoothstep
from .skeleton import CHAINS, J, N_JOINTS, chain_polyline

#: Per chain joint (after the chain root): (blend centre offset from the joint, half-width), m
#: at the design scale. The wrist blends well before the joint so the seam region is rigid.
BLENDS: dict[str, tuple[float, float]] = {
    "spine1": (0.0, 0.05), "spine2": (0.0, 0.03), "spine3": (0.0, 0.025), "neck": (0.0, 0.04),
    "head": (0.0, 0.035),
    "collar": (0.0, 0.05), "shoulder": (0.0, 0.05), "elbow": (0.0, 0.035), "wrist": (-0.04, 0.022),
    "left_hand": (-0.008, 0.012),
    "hip": (0.0, 0.07), "knee": (0.0, 0.05), "ankle": (0.0, 0.035), "foot": (0.0, 0.03),
}
#: The right forearm is rigid on the wrist joint this far (m, design scale) proximal of it.
WRIST_RIGID = -BLENDS["wrist"][0] - BLENDS["wrist"][1]
CHAIN_NAMES = tuple(CHAINS)


def _blend_key(joint: str) -> str:
    if joint in BLENDS:
        return joint
    return joint.split("_", 1)[1]


def joint_chain() -> np.ndarray:
    """(J,) index into :data:`CHAIN_NAMES` of the chain each joint's primitives belong to."""
    out = np.zeros(N_JOINTS, dtype=np.int64)
    for c, name in enumerate(CHAIN_NAMES):
        for jn in CHAINS[name][1:]:
            out[J[jn]] = c
    out[J["pelvis"]] = CHAIN_NAMES.index("spine")
    return out


def chain_coords(verts: np.ndarray, joints: np.ndarray, vertex_joint: np.ndarray,
                 scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(V,) chain index and (V,) arc length of every vertex; ``vertex_joint``: the joint of the
    primitive each vertex lies nearest."""
    chain = joint_chain()[vertex_joint]
    s = np.zeros(len(verts))
    for c, name in enumerate(CHAIN_NAMES):
        idx = np.flatnonzero(chain == c)
        if len(idx):
            _, s[idx] = project_polyline(verts[idx], *chain_polyline(name, joints, scale))
    return chain, s


def chain_weights(chain: np.ndarray, s: np.ndarray, joints: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """(V,J) unsmoothed weights from chain coordinates."""
    W = np.zeros((len(s), N_JOINTS))
    for c, name in enumerate(CHAIN_NAMES):
        idx = np.flatnonzero(chain == c)
        if not len(idx):
            continue
        names = CHAINS[name]
        _, arc = chain_polyline(name, joints, scale)
        steps = []
        for i, jn in enumerate(names[1:], start=1):
            off, w = BLENDS[_blend_key(jn)]
            steps.append(smoothstep((s[idx] - (arc[i] + scale * off)) / (scale * w)))
        steps.append(np.zeros(len(idx)))
        prev = np.ones(len(idx))
        for i, jn in enumerate(names):
            W[idx, J[jn]] += np.clip(prev - steps[i], 0.0, None)
            prev = steps[i]
    return W / W.sum(axis=1, keepdims=True)


def skinning_weights(verts: np.ndarray, faces: np.ndarray, joints: np.ndarray, vertex_joint: np.ndarray,
                     scale: float = 1.0, smooth_iters: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(V,J) weights (rows sum to 1), and the (V,) chain index and arc length used."""
    chain, s = chain_coords(verts, joints, vertex_joint, scale)
    W = smooth_weights(chain_weights(chain, s, joints, scale), faces, chain, iters=smooth_iters)
    return W, chain, s
