"""Hand branch: image features -> MANO parameters -> hand mesh and 21 keypoints (paper Sec. 3.1).

A fully connected network regresses the global rotation (axis-angle, 3), ``n_pca`` = 30
pose PCA coefficients and the shape beta (10); the differentiable MANO layer turns them
into vertices and keypoints. Outputs are *root-relative* (keypoint 0, the MANO wrist, at
the origin) in metres, in the camera axes of the image the features came from -- the
supervision the paper uses for L_V and L_J.
"""
from __future__ import annotations

import torch
from torch import nn

from obman_gen.hand.model import HandModel
from obman_gen.hand.torch_layer import ManoLayer

N_SHAPE = 10


class HandBranch(nn.Module):
    """``forward(features (B,F)) -> dict`` with root-relative ``verts`` (B,V,3), ``joints`` (B,21,3),
    ``global_rot`` (B,3), ``pca`` (B,n_pca), ``betas`` (B,10), ``pose`` (B,48); metres.

    Args:
        hand_model: the MANO-schema model (real MANO or the embedded hand) of the dataset.
        in_features: encoder feature size (512 for ResNet-18).
        hidden: sizes of the hidden layers of the regressor.
        n_pca: number of pose PCA components (paper: 30).
        use_shape: regress beta (paper: yes); otherwise beta = 0.
        use_global_rot: regress the global rotation; otherwise the MANO rest orientation.
        root_index: keypoint used as the root (0 = wrist, the paper's default).

    The last layer is zero-initialised, so the untrained branch outputs the mean MANO hand
    (``hands_mean`` pose, beta = 0) in the rest orientation.
    """

    def __init__(self, hand_model: HandModel, in_features: int = 512, hidden: tuple[int, ...] = (512,),
                 n_pca: int = 30, use_shape: bool = True, use_global_rot: bool = True, root_index: int = 0):
        super().__init__()
        if not 1 <= n_pca <= 45:
            raise ValueError(f"n_pca must be in [1, 45], got {n_pca}")
        self.n_pca, self.use_shape, self.use_global_rot, self.root_index = n_pca, use_shape, use_global_rot, root_index
        self.mano = ManoLayer(hand_model)
        n_out = 3 + n_pca + N_SHAPE
        layers: list[nn.Module] = []
        cin = in_features
        for h in hidden:
            layers += [nn.Linear(cin, h), nn.ReLU(inplace=True)]
            cin = h
        self.mlp = nn.Sequential(*layers)
        self.out = nn.Linear(cin, n_out)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    @property
    def faces(self) -> torch.Tensor:
        return self.mano.faces

    def forward(self, features: torch.Tensor) -> dict[str, torch.Tensor]:
        y = self.out(self.mlp(features))
        global_rot = y[:, :3] if self.use_global_rot else torch.zeros_like(y[:, :3])
        pca = y[:, 3:3 + self.n_pca]
        betas = y[:, 3 + self.n_pca:] if self.use_shape else torch.zeros_like(y[:, 3 + self.n_pca:])
        pose = self.mano.pca_to_pose(global_rot, pca)
        verts, joints = self.mano(pose=pose, betas=betas)
        root = joints[:, self.root_index:self.root_index + 1]
        return {"verts": verts - root, "joints": joints - root, "global_rot": global_rot,
                "pca": pca, "betas": betas, "pose": pose}
