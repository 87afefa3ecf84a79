"""The embedded default hand: a procedurally generated right hand in the MANO schema.

``build_embedded_hand(seed)`` returns a model dict that any MANO-schema consumer
(the loader, :func:`obman_gen.hand.lbs.lbs`) uses like the real release; see
:mod:`.build` for the keys, :mod:`.kinematics` for the joint-angle convention
(``pose_from_dofs``), and :mod:`.uv` for the texture layout.
"""
from typing import Any

from .kinematics import dofs_from_pose, pose_from_dofs

__all__ = ["build_embedded_hand", "pose_from_dofs", "dofs_from_pose"]


def __getattr__(name: str) -> Any:
    # The builder (marching cubes, trimesh, networkx) loads on first use: modules that only read
    # the hand's geometry helpers (the body's wrist field, a render worker) never pay its imports.
    if name == "build_embedded_hand":
        from .build import build_embedded_hand

        return build_embedded_hand
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
