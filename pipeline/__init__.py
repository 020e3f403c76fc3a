"""The pipeline explorer's NumPy engine: the rasterization pipeline, stage by stage.

    vertex -> clip -> project -> rasterize -> depth -> shade -> output

One module per stage (read them in that order); ``render`` wires them together and returns a
``Frame`` that keeps every intermediate buffer. Imports NumPy only (trimesh, optionally, to load
mesh files).
"""
from .frame import Frame, StageRecord
from .render import MODES, render
from .scene import (MAX_IMAGE_SIDE, Camera, DirectionalLight, Material, Mesh, PointLight,
                    Scene)
from .stages import StageError

__all__ = ["Mesh", "Material", "DirectionalLight", "PointLight", "Camera", "Scene", "render",
           "Frame", "StageRecord", "StageError", "MODES", "MAX_IMAGE_SIDE"]
