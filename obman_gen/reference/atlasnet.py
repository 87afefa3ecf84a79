"""AtlasNet-style decoder (Groueix et al. 2018) deforming an icosphere (paper Sec. 3.2).

Each template vertex p (on the unit sphere) is concatenated with the image feature f and
mapped by a shared per-point MLP to a new position. As the paper, the template is the
icosphere of subdivision 3 (642 vertices, 1280 faces, ``trimesh.creation.icosphere``), so
the output is a closed genus-0 mesh whose inside the contact loss can test.

Choices beyond the paper (documented, all switchable):

* ``residual=True``: the MLP predicts an offset added to the template and its last layer
  is zero-initialised, so the untrained decoder outputs the template sphere itself.
* No batch norm in the per-point MLP (AtlasNet has it): the decoder then behaves the same
  at batch size 1 and under frozen batch norm.
* Output in the *normalised* object frame of radius ``radius`` (metres): the paper
  normalises ground truth "so that the object is inscribed in a sphere of fixed radius";
  this project fixes that radius at 0.1 m so normalised losses share units (mm) with the
  metric ones (see :mod:`.losses`).
"""
from __future__ import annotations

import numpy as np
import torch
import trimesh
from torch import nn

ICO_SUBDIVISIONS = 3
NORMALIZED_RADIUS = 0.1  # metres: the fixed radius of the normalised object frame


def icosphere(subdivisions: int = ICO_SUBDIVISIONS) -> tuple[np.ndarray, np.ndarray]:
    """(verts (V,3) on the unit sphere, faces (F,3) int64, outward winding)."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def unique_edges(faces: np.ndarray) -> np.ndarray:
    """(E,2) sorted vertex pairs of the mesh edges, each once."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


class AtlasDecoder(nn.Module):
    """``forward(features (B,F)) -> verts (B,642,3)`` in the normalised frame (metres, radius ``radius``).

    Buffers: ``template`` (642,3) unit sphere, ``faces`` (1280,3), ``edges`` (1920,2).
    """

    def __init__(self, in_features: int = 512, hidden: tuple[int, ...] = (512, 256, 128),
                 subdivisions: int = ICO_SUBDIVISIONS, residual: bool = True,
                 radius: float = NORMALIZED_RADIUS):
        super().__init__()
        v, f = icosphere(subdivisions)
        self.register_buffer("template", torch.as_tensor(v, dtype=torch.float32))
        self.register_buffer("faces", torch.as_tensor(f, dtype=torch.long))
        self.register_buffer("edges", torch.as_tensor(unique_edges(f), dtype=torch.long))
        self.residual, self.radius = residual, float(radius)
        # first layer on concat([p, f]) split as W_p p + W_f f: W_f f is computed once per sample
        self.point_in = nn.Linear(3, hidden[0])
        self.feat_in = nn.Linear(in_features, hidden[0], bias=False)
        layers: list[nn.Module] = []
        for a, b in zip(hidden[:-1], hidden[1:]):
            layers += [nn.ReLU(inplace=True), nn.Linear(a, b)]
        layers.append(nn.ReLU(inplace=True))
        self.mlp = nn.Sequential(*layers)
        self.out = nn.Linear(hidden[-1], 3)
        if residual:
            nn.init.zeros_(self.out.weight)
            nn.init.zeros_(self.out.bias)

    @property
    def n_verts(self) -> int:
        return int(self.template.shape[0])

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        h = self.point_in(self.template)[None] + self.feat_in(features)[:, None]  # (B,V,H)
        y = self.out(self.mlp(h))
        if self.residual:
            y = self.template[None] + y
        return self.radius * y
