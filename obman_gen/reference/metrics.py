"""The paper's evaluation metrics (Hasson et al. 2019, Sec. 5.1), exactly as reported here.

All inputs in metres, in the hand-relative frame (camera axes, ground-truth wrist at the
origin; predictions are root-relative by construction, so the wrist error is 0 and enters
the 21-joint mean as in obman_train).

* ``hand_error_mm`` -- mean end-point error over the 21 keypoints (mm) of root-relative joints.
* ``object_chamfer_mm2`` -- the paper's "object error": symmetric Chamfer between the 642
  predicted object vertices and the 600 ground-truth surface points, hand-relative,
  ``mean_p min_q |p-q|^2 + mean_q min_p |p-q|^2`` (AtlasNet's definition, squared distances,
  sum of both directions). The paper labels it "mm" but the number is in **mm^2** (its 637.9
  corresponds to an RMS nearest-point distance of about 18 mm); we label it mm^2.
* ``object_chamfer_mm`` -- for readability, the unsquared variant
  ``(mean_p min_q |p-q| + mean_q min_p |p-q|) / 2`` in mm.
* ``penetration_mm`` -- max distance to the object surface over hand vertices inside the
  predicted object (0 if none), :func:`grasp_planner.physics.penetration_depth`.
* ``intersection_cm3`` -- object voxels (0.5 cm) inside the hand,
  :func:`grasp_planner.physics.intersection_volume`.
* ``displacement_mm`` -- pybullet: static hand, 1 kg object, gravity along -y of the camera
  (image down), :func:`grasp_planner.physics.simulation_displacement`.

The physics metrics use the predicted hand mesh and the predicted object mesh (icosphere
faces). Every metric is averaged over the evaluated samples.
"""
from __future__ import annotations

import math
from typing import Iterable, Mapping

import numpy as np
import torch


#: Gravity in the hand-relative (Blender camera) frame: image down is -y.
GRAVITY = (0.0, -9.81, 0.0)

METRICS = {
    "hand_error_mm": "Hand error: mean 3-D end-point error over 21 root-relative joints (mm)",
    "object_chamfer_mm2": "Object error: symmetric Chamfer, squared distances, sum of both directions "
                          "(mm^2; the paper's 'mm' column)",
    "object_chamfer_mm": "Object error, unsquared: mean of the two directed mean nearest distances (mm)",
    "penetration_mm": "Maximum penetration depth of hand vertices into the object (mm)",
    "intersection_cm3": "Hand-object intersection volume, 0.5 cm voxels (cm^3)",
    "displacement_mm": "Simulation displacement of the object under gravity, hand fixed (mm)",
}

#: The paper's Table 3, ObMan test set, lambda_R = 0.5 (context only: different hand model / data).
PAPER_OBMAN = {"hand_error_mm": 11.6, "object_chamfer_mm2": 637.9, "penetration_mm": 9.2,
               "displacement_mm": 30.9, "intersection_cm3": 12.2}


def hand_error_mm(pred_joints: torch.Tensor, gt_joints: torch.Tensor) -> torch.Tensor:
    """(B,) mean over joints of the Euclidean distance, mm (inputs root-relative, metres)."""
    return (pred_joints - gt_joints).norm(dim=-1).mean(-1) * 1000.0


def object_chamfer(pred_verts: torch.Tensor, gt_points: torch.Tensor) -> dict[str, torch.Tensor]:
    """``object_chamfer_mm2`` and ``object_chamfer_mm``, each (B,), see the module docstring."""
    d = torch.cdist(pred_verts * 1000.0, gt_points * 1000.0, compute_mode="donot_use_mm_for_euclid_dist")
    d12, d21 = d.min(dim=2).values, d.min(dim=1).values
    return {"object_chamfer_mm2": (d12 ** 2).mean(1) + (d21 ** 2).mean(1),
            "object_chamfer_mm": 0.5 * (d12.mean(1) + d21.mean(1))}


def physics_metrics(hand_verts, hand_faces, obj_verts, obj_faces, simulate: bool = True,
                    gravity=GRAVITY, vhacd_cache_dir=None) -> dict[str, float]:
    """Penetration (mm), intersection (cm^3) and, if ``simulate``, displacement (mm) of one sample."""
    from grasp_planner.physics import intersection_volume, penetration_depth, simulation_displacement

    hv, hf = np.asarray(hand_verts, dtype=np.float64), np.asarray(hand_faces, dtype=np.int64)
    ov, of = np.asarray(obj_verts, dtype=np.float64), np.asarray(obj_faces, dtype=np.int64)
    out = {"penetration_mm": penetration_depth(hv, hf, ov, of) * 1e3,
           "intersection_cm3": intersection_volume(hv, hf, ov, of) * 1e6}
    if simulate:
        try:
            out["displacement_mm"] = simulation_displacement(hv, hf, ov, of, gravity=gravity,
                                                             vhacd_cache_dir=vhacd_cache_dir) * 1e3
        except Exception:  # a degenerate predicted mesh V-HACD cannot decompose
            out["displacement_mm"] = math.nan
    return out


class MetricAccumulator:
    """Collects per-sample metric values; :meth:`summary` gives mean, count and NaN count per metric."""

    def __init__(self):
        self.values: dict[str, list[float]] = {}

    def add(self, name: str, values: Iterable[float] | float) -> None:
        if isinstance(values, torch.Tensor):
            values = values.detach().cpu().reshape(-1).tolist()
        elif np.isscalar(values):
            values = [float(values)]
        self.values.setdefault(name, []).extend(float(v) for v in values)

    def add_all(self, metrics: Mapping[str, Iterable[float] | float]) -> None:
        for k, v in metrics.items():
            self.add(k, v)

    def summary(self) -> dict[str, dict[str, float]]:
        out = {}
        for k, vals in self.values.items():
            a = np.asarray(vals, dtype=np.float64)
            ok = a[np.isfinite(a)]
            out[k] = {"mean": float(ok.mean()) if len(ok) else math.nan,
                      "median": float(np.median(ok)) if len(ok) else math.nan,
                      "n": int(len(ok)), "n_failed": int(len(a) - len(ok))}
        return out
