"""Plain-data description of one rendered sample, independent of any engine.

A :class:`SceneDescription` holds everything needed to render a sample again:
meshes already posed in the camera frame, materials, lighting, background and
camera. The Blender engine under ``render/`` realises it; nothing here imports bpy.

Frames and units: metres, Blender camera frame (x right, y up, the camera at the
origin looking down -z). ObMan consumers convert with extrinsic diag(1,-1,-1).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from obman_gen.dataset.layout import LABEL_OBJECT


# Roles decide which view hides a mesh: HO shows all, H hides "object", O hides "hand" and "body".
ROLES = ("hand", "object", "body")
VIEWS = ("HO", "H", "O")
HIDDEN_IN_VIEW = {"HO": (), "H": ("object",), "O": ("hand", "body")}


@dataclass
class Camera:
    """Pinhole camera at the origin looking down -z. Intrinsics in pixels."""

    width: int = 256
    height: int = 256
    focal: float = 480.0
    cx: float = 128.0
    cy: float = 128.0

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.focal, 0, self.cx], [0, self.focal, self.cy], [0, 0, 1.0]])

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """(N,3) Blender-camera-frame points -> (N,2) pixel coordinates (x right, y down)."""
        p = points_cam * np.array([1.0, -1.0, -1.0])  # to the computer-vision camera frame
        uv = p @ self.K.T
        return uv[:, :2] / uv[:, 2:3]


@dataclass
class MaterialSpec:
    """A principled material: a base colour or an image texture (RGB uint8 array), plus BSDF knobs."""

    name: str
    base_color: tuple[float, float, float] = (0.8, 0.8, 0.8)
    texture: np.ndarray | None = None  # (H,W,3) uint8, sampled with the mesh UVs
    roughness: float = 0.5
    metallic: float = 0.0
    specular: float = 0.5
    transmission: float = 0.0
    subsurface: float = 0.0  # skin
    label: int = LABEL_OBJECT  # segmentation label of faces using this material


@dataclass
class MeshSpec:
    """A triangle mesh in the camera frame with per-face materials."""

    name: str
    role: str  # one of ROLES
    vertices: np.ndarray  # (V,3) metres, camera frame
    faces: np.ndarray  # (F,3) int, counter-clockwise seen from outside
    materials: list[MaterialSpec]
    face_material: np.ndarray | None = None  # (F,) index into materials (default all 0)
    uv: np.ndarray | None = None  # (T,2) in [0,1]
    face_uv: np.ndarray | None = None  # (F,3) indices into uv
    smooth: bool = True

    def face_labels(self) -> np.ndarray:
        fm = np.zeros(len(self.faces), dtype=np.int64) if self.face_material is None else self.face_material
        return np.array([m.label for m in self.materials])[fm]


@dataclass
class LightingSpec:
    """Environment lighting as 2nd-order spherical harmonics (9 RGB coefficients, as ObMan's
    random SH lighting), optionally plus point lights (position (3,) camera frame, watts, RGB)."""

    sh_coeffs: np.ndarray = field(default_factory=lambda: np.r_[[[1.0, 1.0, 1.0]], np.zeros((8, 3))])
    strength: float = 1.0
    point_lights: list[tuple[np.ndarray, float, tuple[float, float, float]]] = field(default_factory=list)


@dataclass
class SceneDescription:
    """Everything one sample's three renders need."""

    meshes: list[MeshSpec]
    camera: Camera = field(default_factory=Camera)
    lighting: LightingSpec = field(default_factory=LightingSpec)
    background: np.ndarray | None = None  # (H,W,3) uint8 composited behind the render; None = black
    seed: int = 0  # Cycles' sampling seed
    meta: dict = field(default_factory=dict)  # free-form provenance (sample index, ids...)
