"""Differentiable MANO layer in torch, numerically matching :mod:`obman_gen.hand.lbs` (the same
forward kinematics and skinning, :mod:`obman_gen.geometry.kinematics`)."""
from __future__ import annotations

import torch
from torch import nn

from obman_gen.geometry.kinematics import forward_kinematics, linear_blend_skinning
from obman_gen.hand.model import HandModel
from obman_gen.hand.schema import keypoint_joint_index


def rodrigues_torch(rotvec: torch.Tensor) -> torch.Tensor:
    """(...,3) axis-angle -> (...,3,3); smooth at 0 (gradient defined via a tiny epsilon)."""
    theta = torch.sqrt((rotvec * rotvec).sum(-1, keepdim=True) + 1e-16)
    axis = rotvec / theta
    x, y, z = axis.unbind(-1)
    zeros = torch.zeros_like(x)
    K = torch.stack([zeros, -z, y, z, zeros, -x, -y, x, zeros], dim=-1).reshape(rotvec.shape[:-1] + (3, 3))
    s = torch.sin(theta)[..., None]
    c = torch.cos(theta)[..., None]
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device).expand(K.shape)
    return eye + s * K + (1 - c) * (K @ K)


class ManoLayer(nn.Module):
    """Batched MANO forward pass as a torch module.

    ``forward(pose=(B,48))`` or ``forward(global_rot=(B,3), pca=(B,k))``, plus
    ``betas`` (B,10) and ``trans`` (B,3); returns ``(verts (B,V,3), keypoints (B,21,3))``
    in metres, keypoints in ObMan's order. Model arrays are buffers (they follow
    ``.to(device, dtype)``).
    """

    def __init__(self, model: HandModel, dtype: torch.dtype = torch.float32):
        super().__init__()
        t = lambda a: torch.as_tensor(a, dtype=dtype)  # noqa: E731
        self.register_buffer("v_template", t(model.v_template))
        self.register_buffer("shapedirs", t(model.shapedirs))
        self.register_buffer("posedirs", t(model.posedirs))
        self.register_buffer("J_regressor", t(model.J_regressor))
        self.register_buffer("weights", t(model.weights))
        self.register_buffer("hands_components", t(model.hands_components))
        self.register_buffer("hands_mean", t(model.hands_mean))
        self.register_buffer("faces", torch.as_tensor(model.faces, dtype=torch.long))
        self.parents = [int(p) for p in model.parents]
        kp = keypoint_joint_index(model.joint_names)
        self._kp_is_joint = [isinstance(i, int) for i in kp]
        self._kp_index = [i if isinstance(i, int) else model.tip_vertex_ids[i] for i in kp]

    def pca_to_pose(self, global_rot: torch.Tensor, pca: torch.Tensor) -> torch.Tensor:
        k = pca.shape[1]
        return torch.cat([global_rot, self.hands_mean + pca @ self.hands_components[:k]], dim=1)

    def forward(
        self,
        pose: torch.Tensor | None = None,
        betas: torch.Tensor | None = None,
        trans: torch.Tensor | None = None,
        global_rot: torch.Tensor | None = None,
        pca: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        if pose is None:
            if pca is None:
                raise ValueError("give either pose (B,48) or global_rot (B,3) + pca (B,k)")
            if global_rot is None:
                global_rot = pca.new_zeros(pca.shape[0], 3)
            pose = self.pca_to_pose(global_rot, pca)
        B = pose.shape[0]
        n_j = len(self.parents)
        if betas is None:
            betas = pose.new_zeros(B, self.shapedirs.shape[-1])
        n_v = self.v_template.shape[0]
        v_shaped = self.v_template + (betas @ self.shapedirs.reshape(n_v * 3, -1).T).reshape(B, n_v, 3)
        J = torch.matmul(self.J_regressor, v_shaped)
        R = rodrigues_torch(pose.reshape(B, n_j, 3))
        eye = torch.eye(3, dtype=pose.dtype, device=pose.device)
        pose_feature = (R[:, 1:] - eye).reshape(B, -1)
        v_posed = v_shaped + (pose_feature @ self.posedirs.reshape(n_v * 3, -1).T).reshape(B, n_v, 3)

        rot, joints = forward_kinematics(R, J, self.parents)
        verts = linear_blend_skinning(v_posed, self.weights, J, rot, joints)
        if trans is not None:
            verts = verts + trans[:, None]
            joints = joints + trans[:, None]
        kps = [joints[:, i] if is_j else verts[:, i] for is_j, i in zip(self._kp_is_joint, self._kp_index)]
        return verts, torch.stack(kps, dim=1)
