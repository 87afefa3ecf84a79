"""Object branch: AtlasNet decoder + translation and scale heads (paper Sec. 3.2).

The decoder reconstructs the object in a normalised frame (centroid at the origin,
inscribed in a sphere of the fixed radius R = 0.1 m). Two small heads predict, *relative
to the hand*, the translation T (3: the object centroid minus the wrist, camera axes) and
the scale S (the object's maximum radius about its centroid, metres). The final object is

    obj_verts = verts_norm * (S / R) + T

in the hand-relative frame, where it meets the root-relative hand for the contact loss.
As in the paper (and obman_train with a separate object encoder) the heads read the
*hand* encoder's features by default -- they carry "the information necessary to transfer
the object to the hand-relative coordinate system"; ``HandObjectNet(trans_scale_from=...)``
can switch them to the object features or both.
"""
from __future__ import annotations

import torch
from torch import nn

from obman_gen.reference.atlasnet import NORMALIZED_RADIUS, AtlasDecoder


def _head(cin: int, cout: int) -> nn.Sequential:
    last = nn.Linear(cin // 2, cout)
    nn.init.zeros_(last.weight)
    nn.init.zeros_(last.bias)
    return nn.Sequential(nn.Linear(cin, cin // 2), nn.ReLU(inplace=True), last)


class ObjectBranch(nn.Module):
    """``forward(obj_features (B,F), ts_features (B,F')) -> dict`` (metres):

    ``verts_norm`` (B,642,3) normalised frame; ``trans`` (B,3); ``scale`` (B,1);
    ``verts`` (B,642,3) hand-relative object; ``faces`` (1280,3).

    ``init_trans`` / ``init_scale`` are the untrained outputs (the scale is
    ``init_scale * exp(head)``, always positive); :func:`.train.train` sets them to the
    training-set means.
    """

    def __init__(self, in_features: int = 512, ts_features: int = 512, decoder_hidden=(512, 256, 128),
                 residual: bool = True, init_trans=(0.0, 0.0, 0.0), init_scale: float = 0.08,
                 radius: float = NORMALIZED_RADIUS):
        super().__init__()
        self.decoder = AtlasDecoder(in_features, tuple(decoder_hidden), residual=residual, radius=radius)
        self.trans_head = _head(ts_features, 3)
        self.scale_head = _head(ts_features, 1)
        self.register_buffer("init_trans", torch.as_tensor(init_trans, dtype=torch.float32).reshape(3))
        self.register_buffer("init_scale", torch.as_tensor(float(init_scale), dtype=torch.float32))

    @property
    def faces(self) -> torch.Tensor:
        return self.decoder.faces

    @property
    def radius(self) -> float:
        return self.decoder.radius

    def set_init(self, trans=None, scale: float | None = None) -> None:
        if trans is not None:
            self.init_trans.copy_(torch.as_tensor(trans, dtype=torch.float32).reshape(3))
        if scale is not None:
            self.init_scale.fill_(float(scale))

    def forward(self, obj_features: torch.Tensor, ts_features: torch.Tensor) -> dict[str, torch.Tensor]:
        verts_norm = self.decoder(obj_features)
        trans = self.init_trans + self.trans_head(ts_features)
        scale = self.init_scale * torch.exp(self.scale_head(ts_features))
        verts = verts_norm * (scale[:, None] / self.radius) + trans[:, None]
        return {"verts_norm": verts_norm, "trans": trans, "scale": scale, "verts": verts, "faces": self.faces}
