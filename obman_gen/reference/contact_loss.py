"""Contact loss (paper Sec. 3.3): repulsion of hand vertices inside the object, attraction
of the hand's contact zones onto the object.

With ``l_alpha(x) = alpha * tanh(x / alpha)`` and ``d(v, O) = min_w |v - w|`` over the
predicted object *vertices* (the paper's definition; 642 of them):

* repulsion  ``L_R = sum_{v in hand, v inside O} l_r(d(v, O))``, r = 2 cm;
* attraction ``L_A = sum_{i=1..Z} l_a(d(C_i minus Int(O), O))``, a = 1 cm, where C_i are the
  contact zones (hand vertex sets; ObMan finds 6) and a zone with every vertex inside
  contributes 0;
* ``L_contact = lambda_R * L_R + (1 - lambda_R) * L_A``, lambda_R = 0.5, weighted by
  mu_C = 10 in the total loss.

Inside/outside is a ray-parity test against the predicted closed icosphere mesh
(:func:`points_inside_mesh`: vectorised torch, two matrix products per ray; one ray per
vertex as the paper, or a majority vote over 3 or 5 fixed directions); the mask carries no gradient, the distances do (to both hand and
object, as obman_train's ``contact_target='all'``). Sums are per sample, averaged over
the batch (``reduction='sum'``, the paper's formulas); ``reduction='mean'`` averages over
the penetrating vertices / valid zones instead (obman_train's masked means).
Lengths are in whatever unit the inputs use; :class:`.losses.HandObjectLoss` passes mm.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from torch import nn

#: Generic (irrational-ish) ray directions: a ray through a mesh edge or vertex is improbable.
RAY_DIRECTIONS = torch.tensor([
    [0.5377, 0.8253, 0.1723],
    [-0.7071, 0.1231, 0.6962],
    [0.2013, -0.6143, -0.7629],
    [-0.3318, -0.8452, 0.4190],
    [0.8890, -0.2210, -0.4010],
], dtype=torch.float64)
RAY_DIRECTIONS = RAY_DIRECTIONS / RAY_DIRECTIONS.norm(dim=1, keepdim=True)


def l_alpha(x: torch.Tensor, alpha: float) -> torch.Tensor:
    """``alpha * tanh(x / alpha)``: linear (slope 1) near 0, saturating at ``alpha``."""
    return alpha * torch.tanh(x / alpha)


def ray_hit_counts(points: torch.Tensor, tris: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
    """Number of triangles each ray ``points[i] + t * direction`` (t > 0) crosses.

    points (N,3), tris (F,3,3), direction (3,). With the ray direction fixed, both tests are
    linear in the point, so all N x F pairs come from two matrix products: the three edge
    functions of each triangle projected on the plane orthogonal to the ray (the point is
    inside the projected triangle iff all three have the same strict sign -- degenerate
    projections never pass) and the signed ray parameter of the triangle's plane. Returns (N,) int64.
    """
    d = direction.to(points)
    helper = torch.tensor([1.0, 0.0, 0.0], dtype=points.dtype, device=points.device)
    if abs(float(d[0])) > 0.9:
        helper = torch.tensor([0.0, 1.0, 0.0], dtype=points.dtype, device=points.device)
    u = torch.linalg.cross(d, helper)
    u = u / u.norm()
    w = torch.linalg.cross(d, u)
    a2 = torch.stack([tris @ u, tris @ w], dim=-1)  # (F,3,2) projected corners
    coef, const = [], []
    for k in range(3):  # edge k: corner k -> corner k+1; f(q) = ex*(qy-ay) - ey*(qx-ax)
        a, b = a2[:, k], a2[:, (k + 1) % 3]
        ex, ey = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
        coef.append(-ey[:, None] * u + ex[:, None] * w)  # (F,3): f(p) = p . coef + const
        const.append(ey * a[:, 0] - ex * a[:, 1])
    n = torch.linalg.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])  # (F,3)
    sgn = torch.sign(n @ d)
    # 4 linear forms per triangle: 3 edge functions, and (t > 0) <=> sgn * (n.v0 - n.p) > 0
    A = torch.cat(coef + [-(n * sgn[:, None])], 0).T  # (3,4F)
    b = torch.cat(const + [sgn * (n * tris[:, 0]).sum(-1)], 0)
    e = torch.addmm(b, points, A).reshape(points.shape[0], 4, -1)  # (N,4,F)
    edges = e[:, :3]
    hit = (edges.amin(1) > 0) | (edges.amax(1) < 0)
    return (hit & (e[:, 3] > 0)).sum(-1)


@torch.no_grad()
def points_inside_mesh(points: torch.Tensor, verts: torch.Tensor, faces: torch.Tensor,
                       n_rays: int = 1, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Which points lie inside the closed triangle mesh (ray parity, majority of ``n_rays``).

    points (B,N,3) or (N,3); verts (B,M,3) or (M,3); faces (F,3) shared. Points outside the
    mesh's bounding box are outside without a ray test. No gradient.
    Returns a bool tensor shaped like ``points[..., 0]``.
    ``dtype``: precision of the test (float32 is ample at hand/object scales).
    """
    if n_rays < 1 or n_rays > len(RAY_DIRECTIONS) or n_rays % 2 == 0:
        raise ValueError(f"n_rays must be odd and in [1, {len(RAY_DIRECTIONS)}], got {n_rays}")
    squeeze = points.dim() == 2
    if squeeze:
        points, verts = points[None], verts[None]
    P, V = points.detach().to(dtype), verts.detach().to(dtype)
    faces = faces.to(device=V.device, dtype=torch.long)
    inside = torch.zeros(P.shape[:2], dtype=torch.bool, device=P.device)
    for b in range(P.shape[0]):
        lo, hi = V[b].min(0).values, V[b].max(0).values
        idx = torch.nonzero(((P[b] >= lo) & (P[b] <= hi)).all(-1)).flatten()
        if idx.numel() == 0:
            continue
        tris = V[b][faces]
        votes = torch.zeros(idx.numel(), dtype=torch.long, device=P.device)
        for k in range(n_rays):
            votes += ray_hit_counts(P[b, idx], tris, RAY_DIRECTIONS[k]) % 2
        inside[b, idx] = votes * 2 > n_rays
    return inside[0] if squeeze else inside


def _zone_matrix(zones: Sequence[Sequence[int]]) -> tuple[torch.Tensor, torch.Tensor]:
    """Padded (Z,L) vertex ids and (Z,L) validity mask."""
    if len(zones) == 0:
        return torch.zeros(0, 1, dtype=torch.long), torch.zeros(0, 1, dtype=torch.bool)
    L = max(len(z) for z in zones)
    ids = np.zeros((len(zones), L), dtype=np.int64)
    mask = np.zeros((len(zones), L), dtype=bool)
    for i, z in enumerate(zones):
        ids[i, :len(z)] = z
        mask[i, :len(z)] = True
    return torch.as_tensor(ids), torch.as_tensor(mask)


class ContactLoss(nn.Module):
    """``forward(hand_verts (B,V,3), obj_verts (B,M,3)) -> dict`` of per-batch scalars:
    ``repulsion`` (L_R), ``attraction`` (L_A), ``contact`` (lambda_R L_R + (1-lambda_R) L_A),
    plus diagnostics ``n_inside`` (mean penetrating vertices per sample) and ``inside`` (B,V) mask.

    Args:
        obj_faces: (F,3) faces of the predicted object mesh (the icosphere's).
        zones: contact zones, lists of hand vertex ids (``read_contact_zones(...)['zones']``
            entries' ``vertex_ids``); empty means no attraction.
        r, a: characteristic distances in the inputs' unit (defaults: mm, 2 cm and 1 cm).
        lambda_r: repulsion weight lambda_R in [0, 1].
        n_rays: rays of the parity test (odd).
        reduction: 'sum' (paper) or 'mean' (masked means, obman_train).
    """

    def __init__(self, obj_faces: torch.Tensor, zones: Sequence[Sequence[int]] = (), r: float = 20.0,
                 a: float = 10.0, lambda_r: float = 0.5, n_rays: int = 1, reduction: str = "sum"):
        super().__init__()
        if not 0.0 <= lambda_r <= 1.0:
            raise ValueError(f"lambda_r must be in [0, 1], got {lambda_r}")
        if reduction not in ("sum", "mean"):
            raise ValueError(f"reduction must be 'sum' or 'mean', got {reduction!r}")
        self.register_buffer("obj_faces", torch.as_tensor(obj_faces, dtype=torch.long).clone())
        ids, mask = _zone_matrix([list(map(int, z)) for z in zones])
        self.register_buffer("zone_ids", ids)
        self.register_buffer("zone_mask", mask)
        self.r, self.a, self.lambda_r, self.n_rays, self.reduction = float(r), float(a), float(lambda_r), n_rays, reduction

    @property
    def n_zones(self) -> int:
        return int(self.zone_ids.shape[0])

    def forward(self, hand_verts: torch.Tensor, obj_verts: torch.Tensor) -> dict[str, torch.Tensor]:
        if self.n_zones and int(self.zone_ids.max()) >= hand_verts.shape[1]:
            raise ValueError(f"contact zone vertex id {int(self.zone_ids.max())} >= hand vertex count {hand_verts.shape[1]}")
        dists = torch.cdist(hand_verts, obj_verts, compute_mode="donot_use_mm_for_euclid_dist")
        d = dists.min(dim=2).values  # (B,V): distance to the nearest object vertex
        inside = points_inside_mesh(hand_verts, obj_verts, self.obj_faces, self.n_rays)
        ins = inside.to(d.dtype)
        rep_terms = ins * l_alpha(d, self.r)
        if self.reduction == "sum":
            repulsion = rep_terms.sum(1).mean()
        else:
            repulsion = rep_terms.sum() / ins.sum().clamp_min(1.0)
        if self.n_zones:
            dz = d[:, self.zone_ids]  # (B,Z,L)
            usable = self.zone_mask[None] & ~inside[:, self.zone_ids]
            big = torch.full_like(dz, float("inf"))
            dmin = torch.where(usable, dz, big).min(dim=2).values  # (B,Z)
            valid = torch.isfinite(dmin)
            att = torch.where(valid, l_alpha(torch.where(valid, dmin, torch.zeros_like(dmin)), self.a),
                              torch.zeros_like(dmin))
            if self.reduction == "sum":
                attraction = att.sum(1).mean()
            else:
                attraction = att.sum() / valid.sum().clamp_min(1)
        else:
            attraction = d.new_zeros(())
        contact = self.lambda_r * repulsion + (1.0 - self.lambda_r) * attraction
        return {"repulsion": repulsion, "attraction": attraction, "contact": contact,
                "n_inside": ins.sum(1).mean().detach(), "inside": inside}
