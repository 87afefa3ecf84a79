"""Everything that touches bpy: the Blender/Cycles engine that realises a SceneDescription.

``import render`` does not import bpy; ``render.BlenderEngine`` / ``render.RenderedView``
(or ``import render.engine``) do.
"""
from __future__ import annotations

__all__ = ["BlenderEngine", "RenderedView"]


def __getattr__(name):
    if name in __all__:
        from . import engine

        return getattr(engine, name)
    raise AttributeError(f"module 'render' has no attribute {name!r}")
