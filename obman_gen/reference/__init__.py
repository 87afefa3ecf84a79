"""A thin torch reference model that validates an ObMan-style dataset (Hasson et al., CVPR 2019).

Two ResNet-18 encoders; a hand branch (30 MANO PCA coefficients + shape + global rotation
through the differentiable MANO layer) and an object branch (AtlasNet decoder deforming an
icosphere of subdivision 3, plus translation and scale heads placing it relative to the hand);
the paper's losses, contact loss and metrics. One concept per module:

* :mod:`.resnet` -- ResNet-18 in plain torch, torchvision state-dict layout.
* :mod:`.hand_branch` -- features -> MANO parameters -> root-relative vertices and 21 joints.
* :mod:`.atlasnet` -- the AtlasNet-style icosphere decoder.
* :mod:`.object_branch` -- decoder + translation / scale heads (hand-relative object).
* :mod:`.losses` -- L_V, L_J, L_beta, Chamfer, L_E, L_L, L_T, L_S and their weighted sum.
* :mod:`.contact_loss` -- ray-parity inside test, repulsion, attraction.
* :mod:`.metrics` -- hand error, object Chamfer, penetration, intersection, simulation.
* :mod:`.model` -- the two-encoder network.
* :mod:`.train` / :mod:`.evaluate` -- training loop and the metrics table.

Conventions: every tensor the model takes or returns is in metres; losses convert to
millimetres internally (see :mod:`.losses`). Predictions live in the *hand-relative* frame:
the Blender camera axes (x right, y up, -z forward) translated so that the ground-truth wrist
(keypoint 0) is the origin.
"""
from __future__ import annotations

__all__ = ["HandObjectNet"]


def __getattr__(name: str):
    # Lazy: the CLI's parser imports .cli_args, which must not pull torch and trimesh in.
    if name == "HandObjectNet":
        from obman_gen.reference.model import HandObjectNet

        return HandObjectNet
    raise AttributeError(f"module 'obman_gen.reference' has no attribute {name!r}")
