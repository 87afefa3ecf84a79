"""The paper's training losses (Hasson et al. 2019, Sec. 3) and their weighted sum.

Units: inputs in metres; :class:`HandObjectLoss` multiplies every length by 1000 so all
terms are in millimetres (squared where the term is squared), as obman_train (manopth
outputs mm), which is where the paper's weights (mu_E = 2, mu_L = 0.1, mu_C = 10, r = 20 mm,
a = 10 mm) were tuned.

Terms (per sample, then the batch mean):

* ``L_V``, ``L_J``: mean squared error (mm^2, averaged over vertices/joints and the 3
  coordinates, ``torch.nn.functional.mse_loss`` as obman_train) of root-relative hand
  vertices / 21 keypoints.
* ``L_beta = |beta|^2``.
* ``L_V_obj``: symmetric Chamfer (mm^2) between the predicted 642 object vertices and the
  ground-truth surface points, hand-relative (after scale and translation):
  ``mean_p min_q |p-q|^2 + mean_q min_p |p-q|^2`` (AtlasNet).
* ``L_V_obj^n``: the same in the normalised object frame (centroid-centred, inscribed in a
  sphere of radius R = 0.1 m, see :mod:`.atlasnet`).
* ``L_T = |T - T_hat|^2``, ``L_S = (S - S_hat)^2`` (mm^2): T is the ground-truth object
  centroid (mean of the surface points) relative to the wrist, S the maximum distance of a
  surface point from that centroid.
* ``L_E``: edge regulariser, mean over edges of ``|l^2 - mean(l^2)|`` (squared edge lengths,
  as obman_train) of the normalised mesh; 0 for a mesh with equal edges.
* ``L_L``: Laplacian regulariser on the normalised mesh, cotangent Laplacian of the
  template (Kanazawa et al. 2018 / obman_train): ``mean_v |(L x)_v|``  (mode 'cmr'), or
  ``mean_v |(L (x - template))_v|`` (mode 'sphere': exactly 0 on the template sphere).

Total (``object_mode``): 'joint' (default) ``L_V + L_J + L_beta + L_T + L_S + L_V_obj +
L_V_obj^n + mu_E L_E + mu_L L_L [+ mu_C L_contact]``; 'normalized' drops L_T, L_S,
L_V_obj (the paper's first object stage); 'hand_relative' drops L_V_obj^n.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from obman_gen.reference.atlasnet import NORMALIZED_RADIUS
from obman_gen.reference.contact_loss import ContactLoss

MM = 1000.0
MU_E = 2.0
MU_L = 0.1
MU_C = 10.0
OBJECT_MODES = ("joint", "normalized", "hand_relative")


# ---------------------------------------------------------------------------
# Targets in the hand-relative frame

def hand_relative_targets(joints3d: torch.Tensor, verts3d: torch.Tensor, obj_points: torch.Tensor,
                          root_index: int = 0, radius: float = NORMALIZED_RADIUS) -> dict[str, torch.Tensor]:
    """Ground truth in the frame the model predicts (metres, camera axes, wrist at the origin).

    Returns ``joints`` (B,21,3), ``verts`` (B,V,3), ``obj_points`` (B,N,3) hand-relative;
    ``obj_trans`` (B,3) centroid of the points; ``obj_scale`` (B,1) their max distance
    from it; ``obj_points_norm`` (B,N,3) centred and scaled to radius ``radius``; ``root`` (B,3).
    """
    root = joints3d[:, root_index]
    obj = obj_points - root[:, None]
    trans = obj.mean(1)
    centred = obj - trans[:, None]
    scale = centred.norm(dim=-1).max(dim=1).values.clamp_min(1e-6)[:, None]
    return {"joints": joints3d - root[:, None], "verts": verts3d - root[:, None], "obj_points": obj,
            "obj_trans": trans, "obj_scale": scale, "obj_points_norm": centred * (radius / scale[:, None]),
            "root": root}


# ---------------------------------------------------------------------------
# Individual terms

def vertex_loss(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Mean squared error over points and coordinates (L_V, L_J)."""
    return F.mse_loss(pred, gt)


def shape_regulariser(betas: torch.Tensor) -> torch.Tensor:
    """L_beta = |beta|^2, batch mean."""
    return (betas ** 2).sum(-1).mean()


def chamfer_terms(x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-sample (B,) ``mean_x min_y |x-y|^2`` and ``mean_y min_x |x-y|^2``."""
    d2 = torch.cdist(x, y, compute_mode="donot_use_mm_for_euclid_dist") ** 2
    return d2.min(dim=2).values.mean(1), d2.min(dim=1).values.mean(1)


def chamfer_distance(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Symmetric Chamfer per sample (B,): sum of the two directed mean squared distances."""
    a, b = chamfer_terms(x, y)
    return a + b


def edge_regulariser(verts: torch.Tensor, edges: torch.Tensor) -> torch.Tensor:
    """L_E: batch mean of ``mean_e |l_e^2 - mean(l^2)|`` over the unique edges (E,2)."""
    l2 = ((verts[:, edges[:, 0]] - verts[:, edges[:, 1]]) ** 2).sum(-1)  # (B,E)
    return (l2 - l2.mean(1, keepdim=True)).abs().mean()


def cotangent_laplacian(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Dense (V,V) cotangent Laplacian ``L = W - diag(W 1)``, ``W_ij = (cot a_ij + cot b_ij)/2``.

    ``(L x)_i = sum_j W_ij (x_j - x_i)`` (the mean-curvature normal times the local area).
    Cotangent weights are scale-invariant, so the template's matrix serves any scaled copy.
    """
    v = np.asarray(verts, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = len(v)
    W = np.zeros((n, n))
    for k in range(3):
        i, j, o = f[:, (k + 1) % 3], f[:, (k + 2) % 3], f[:, k]  # edge (i,j) opposite vertex o
        a, b = v[i] - v[o], v[j] - v[o]
        cot = (a * b).sum(1) / np.maximum(np.linalg.norm(np.cross(a, b), axis=1), 1e-15)
        np.add.at(W, (i, j), 0.5 * cot)
        np.add.at(W, (j, i), 0.5 * cot)
    return W - np.diag(W.sum(1))


def laplacian_regulariser(verts: torch.Tensor, L: torch.Tensor, reference: torch.Tensor | None = None) -> torch.Tensor:
    """L_L: batch mean of ``mean_v |(L (x - reference))_v|`` (reference None: 'cmr' mode)."""
    x = verts if reference is None else verts - reference
    return torch.matmul(L, x).norm(dim=-1).mean()


# ---------------------------------------------------------------------------
# The weighted sum

class HandObjectLoss(nn.Module):
    """``forward(pred, target) -> (total, terms)``; ``terms`` maps names to detached scalars.

    ``pred``: :class:`.model.HandObjectNet` output (metres, hand-relative);
    ``target``: :func:`hand_relative_targets` output (metres).

    Args:
        template: (642,3) unit-sphere template, faces (1280,3), edges (E,2) of the object mesh.
        weights: overrides of ``verts``, ``joints``, ``shape``, ``trans``, ``scale``,
            ``chamfer``, ``chamfer_norm`` (all 1), ``edge`` (mu_E = 2), ``laplacian`` (mu_L = 0.1),
            ``contact`` (mu_C; default 0 = no contact term).
        contact: a :class:`.contact_loss.ContactLoss` (in mm) used when ``weights['contact'] > 0``.
    """

    DEFAULT_WEIGHTS = {"verts": 1.0, "joints": 1.0, "shape": 1.0, "trans": 1.0, "scale": 1.0, "chamfer": 1.0,
                       "chamfer_norm": 1.0, "edge": MU_E, "laplacian": MU_L, "contact": 0.0}

    def __init__(self, template: torch.Tensor, faces: torch.Tensor, edges: torch.Tensor,
                 weights: Mapping[str, float] | None = None, object_mode: str = "joint",
                 laplacian_mode: str = "cmr", radius: float = NORMALIZED_RADIUS,
                 contact: ContactLoss | None = None):
        super().__init__()
        if object_mode not in OBJECT_MODES:
            raise ValueError(f"object_mode must be one of {OBJECT_MODES}, got {object_mode!r}")
        if laplacian_mode not in ("cmr", "sphere"):
            raise ValueError(f"laplacian_mode must be 'cmr' or 'sphere', got {laplacian_mode!r}")
        unknown = set(weights or {}) - set(self.DEFAULT_WEIGHTS)
        if unknown:
            raise ValueError(f"unknown loss weights {sorted(unknown)}")
        self.weights = {**self.DEFAULT_WEIGHTS, **(weights or {})}
        self.object_mode, self.laplacian_mode, self.radius = object_mode, laplacian_mode, float(radius)
        t = torch.as_tensor(template).detach().cpu().float()
        self.register_buffer("template_mm", t * (radius * MM))
        self.register_buffer("edges", torch.as_tensor(edges).detach().cpu().long())
        L = cotangent_laplacian(t.numpy().astype(np.float64), torch.as_tensor(faces).detach().cpu().numpy())
        self.register_buffer("laplacian", torch.as_tensor(L, dtype=torch.float32))
        self.contact = contact
        if self.weights["contact"] > 0 and contact is None:
            raise ValueError("a contact weight > 0 needs a ContactLoss")

    def forward(self, pred: Mapping[str, torch.Tensor], target: Mapping[str, torch.Tensor]):
        w = self.weights
        terms: dict[str, torch.Tensor] = {}
        terms["verts"] = vertex_loss(pred["verts"] * MM, target["verts"] * MM)
        terms["joints"] = vertex_loss(pred["joints"] * MM, target["joints"] * MM)
        terms["shape"] = shape_regulariser(pred["betas"])
        vn = pred["obj_verts_norm"] * MM
        if self.object_mode in ("joint", "hand_relative"):
            terms["trans"] = vertex_loss(pred["obj_trans"] * MM, target["obj_trans"] * MM) * 3  # |.|^2
            terms["scale"] = vertex_loss(pred["obj_scale"] * MM, target["obj_scale"] * MM)
            terms["chamfer"] = chamfer_distance(pred["obj_verts"] * MM, target["obj_points"] * MM).mean()
        if self.object_mode in ("joint", "normalized"):
            terms["chamfer_norm"] = chamfer_distance(vn, target["obj_points_norm"] * MM).mean()
        terms["edge"] = edge_regulariser(vn, self.edges)
        ref = self.template_mm if self.laplacian_mode == "sphere" else None
        terms["laplacian"] = laplacian_regulariser(vn, self.laplacian, ref)
        if w["contact"] > 0:
            c = self.contact(pred["verts"] * MM, pred["obj_verts"] * MM)
            terms["contact"] = c["contact"]
            terms["repulsion"] = c["repulsion"].detach()
            terms["attraction"] = c["attraction"].detach()
            terms["n_inside"] = c["n_inside"]
        total = sum(w[k] * v for k, v in terms.items() if k in w)
        out = {k: v.detach() for k, v in terms.items()}
        out["total"] = total.detach()
        return total, out
