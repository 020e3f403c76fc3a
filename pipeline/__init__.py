"""The pipeline explorer's NumPy engine: the rasterization pipeline, stage by stage.

    vertex -> clip -> project -> rasterize -> depth -> interpolate -> lighting -> shade -> output

One module per stage (read them in that order); ``engine.render`` runs them and returns a
``Frame`` that keeps every intermediate buffer. ``view`` draws any buffer as a picture (with
``colormaps``), ``picture`` shows it in a notebook (``frame.show("depth")``; a Frame displays as
its final image). ``pipeline.fast`` holds the speed-only stand-ins of some stage functions.
Imports NumPy only (trimesh, optionally, to load mesh files).
"""
from .engine import MODES, render
from .frame import Frame, StageRecord
from .scene import (MAX_IMAGE_SIDE, Camera, DirectionalLight, Material, Mesh, PointLight,
                    Scene)
from .shader import ShadingSites, SiteLight, lecture_model
from .stages import StageError

__all__ = ["Mesh", "Material", "DirectionalLight", "PointLight", "Camera", "Scene", "render",
           "Frame", "StageRecord", "StageError", "MODES", "MAX_IMAGE_SIDE", "ShadingSites",
           "SiteLight", "lecture_model"]
