"""The two-encoder hand-object network (paper Fig. 2).

Two ResNet-18 encoders read the same image crop: the hand encoder feeds the hand branch
(MANO) and the object translation / scale heads, the object encoder feeds the AtlasNet
decoder. Every output is in metres in the hand-relative frame (camera axes, wrist at the
origin); see :mod:`.hand_branch` and :mod:`.object_branch`.

Input images are RGB in [0, 1] (B,3,H,W); the network normalises them with the ImageNet
mean/std. ``freeze_bn`` keeps every batch-norm layer of the encoders in eval mode
(running statistics frozen; affine parameters still train), as the paper's training; the
default (None) freezes only when ImageNet weights were supplied -- statistics of a random
initialisation are meaningless to freeze.
"""
from __future__ import annotations

import os
from typing import Any

import torch
from torch import nn

from obman_gen.hand.model import HandModel
from obman_gen.reference.hand_branch import HandBranch
from obman_gen.reference.object_branch import ObjectBranch
from obman_gen.reference.resnet import FEATURE_DIM, ResNet18, load_torchvision_weights

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class HandObjectNet(nn.Module):
    """``forward(images) -> dict`` (metres, hand-relative):

    hand: ``verts`` (B,V,3), ``joints`` (B,21,3), ``global_rot``, ``pca`` (B,30), ``betas`` (B,10), ``pose`` (B,48);
    object: ``obj_verts`` (B,642,3), ``obj_verts_norm`` (normalised frame), ``obj_trans`` (B,3),
    ``obj_scale`` (B,1); and ``hand_faces``, ``obj_faces``.

    Args:
        hand_model: the MANO-schema hand of the dataset (its side is the side predicted).
        n_pca, use_shape: hand branch options (paper: 30, True).
        pretrained: optional path to a torchvision ResNet-18 state dict, loaded into both encoders.
        freeze_bn: see module docstring.
        trans_scale_from: 'hand' (paper), 'object' or 'both': features of the T/S heads.
        init_trans, init_scale: the untrained T / S outputs (metres).
    """

    def __init__(self, hand_model: HandModel, n_pca: int = 30, use_shape: bool = True,
                 pretrained: str | os.PathLike | None = None, freeze_bn: bool | None = None,
                 trans_scale_from: str = "hand", init_trans=(0.0, 0.0, 0.0), init_scale: float = 0.08,
                 residual_decoder: bool = True):
        super().__init__()
        if trans_scale_from not in ("hand", "object", "both"):
            raise ValueError(f"trans_scale_from must be 'hand', 'object' or 'both', got {trans_scale_from!r}")
        self.config: dict[str, Any] = {
            "n_pca": n_pca, "use_shape": use_shape, "freeze_bn": freeze_bn, "trans_scale_from": trans_scale_from,
            "init_trans": [float(x) for x in init_trans], "init_scale": float(init_scale),
            "residual_decoder": residual_decoder, "side": hand_model.side,
        }
        self.hand_encoder = ResNet18()
        self.obj_encoder = ResNet18()
        if pretrained:
            load_torchvision_weights(self.hand_encoder, pretrained)
            load_torchvision_weights(self.obj_encoder, pretrained)
        self.freeze_bn = bool(pretrained) if freeze_bn is None else bool(freeze_bn)
        self.config["freeze_bn"] = self.freeze_bn
        self.hand_branch = HandBranch(hand_model, FEATURE_DIM, n_pca=n_pca, use_shape=use_shape)
        ts_dim = 2 * FEATURE_DIM if trans_scale_from == "both" else FEATURE_DIM
        self.object_branch = ObjectBranch(FEATURE_DIM, ts_dim, residual=residual_decoder,
                                          init_trans=init_trans, init_scale=init_scale)
        self.trans_scale_from = trans_scale_from
        self.register_buffer("img_mean", torch.tensor(IMAGENET_MEAN).reshape(1, 3, 1, 1))
        self.register_buffer("img_std", torch.tensor(IMAGENET_STD).reshape(1, 3, 1, 1))

    @property
    def hand_faces(self) -> torch.Tensor:
        return self.hand_branch.faces

    @property
    def obj_faces(self) -> torch.Tensor:
        return self.object_branch.faces

    def train(self, mode: bool = True) -> "HandObjectNet":
        super().train(mode)
        if mode and self.freeze_bn:
            for enc in (self.hand_encoder, self.obj_encoder):
                for m in enc.modules():
                    if isinstance(m, nn.BatchNorm2d):
                        m.eval()
        return self

    def forward(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        x = (images - self.img_mean) / self.img_std
        fh = self.hand_encoder(x)
        fo = self.obj_encoder(x)
        hand = self.hand_branch(fh)
        ts = {"hand": fh, "object": fo}.get(self.trans_scale_from)
        if ts is None:
            ts = torch.cat([fh, fo], dim=1)
        obj = self.object_branch(fo, ts)
        out = dict(hand)
        out.update({"obj_verts": obj["verts"], "obj_verts_norm": obj["verts_norm"], "obj_trans": obj["trans"],
                    "obj_scale": obj["scale"], "obj_faces": obj["faces"], "hand_faces": self.hand_faces})
        return out
