"""``reference_render``: one frame of a ``pipeline.Scene`` drawn by VTK, read back as 8-bit colour
and raw window depth (``RefResult``). What VTK runs in each mode: the package's docstring."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pipeline.scene import DirectionalLight

from .vtk_scene import mesh_actor, set_camera, vtk_light
from .windows import LOCK, check_size, window

MODES = ("minimal", "zbuffer", "flat", "gouraud", "phong")

#: What VTK really does in each mode; copied into ``RefResult.label``.
LABELS = {
    "phong": "VTK phong: smooth normals, per-pixel lighting, two-sided, Phong r·v specular, "
             "local viewer",
    "flat": "VTK flat: one face normal per triangle but lit PER PIXEL (per-pixel position), "
            "two-sided, Phong r·v specular, local viewer",
    "gouraud": "VTK + vertex-shader replacement: true per-vertex Gouraud (VTK's light formula per "
               "vertex, front/back colour by screen winding, perspective-correct interpolation), "
               "Phong r·v specular, local viewer",
    "zbuffer": "VTK unlit: material colour C_d, no lighting, depth test GL_LEQUAL",
    "minimal": "VTK unlit: material colour C_d, no lighting, NO depth test (GL_ALWAYS: last drawn "
               "wins)",
}

_GL_LEQUAL = 0x0203  # OpenGL enums (glDepthFunc)
_GL_ALWAYS = 0x0207


@dataclass
class RefResult:
    """One reference frame. All images are top-down (row 0 is the top row), pixel (x, y) = column
    x, row y, shape (H, W, ...).

    - ``color``    (H, W, 3) uint8 RGB as VTK wrote it (linear, no gamma); background = the scene's
      background colour quantised by the GPU.
    - ``depth``    (H, W) float64 window depth in [0, 1] (OpenGL: 0 = near plane, 1 = far plane),
      from a 24-bit depth buffer (steps of about 2**-24); background exactly 1.0.
    - ``coverage`` (H, W) bool, ``depth < 1``: True where a triangle was drawn.
    - ``ms``       float, wall time of this call in milliseconds (scene upload, render, read-back).
    - ``label``    str, what VTK actually did (see ``LABELS``).
    - ``mode``     str, the requested mode.
    """

    color: np.ndarray
    depth: np.ndarray
    coverage: np.ndarray
    ms: float
    label: str
    mode: str = "phong"

    def __repr__(self):
        h, w = self.coverage.shape
        return (f"RefResult({self.mode}, {w}x{h}, {int(self.coverage.sum())} covered pixels, "
                f"{self.ms:.1f} ms: {self.label})")

    def _repr_png_(self) -> bytes:  # Jupyter shows the reference's picture
        from pipeline.picture import png_bytes

        return png_bytes(self.color)


def reference_render(scene, camera, mode: str = "phong", size=(256, 256), *,
                     cull_backfaces: bool = False) -> RefResult:
    """Render ``scene`` seen by ``camera`` with VTK offscreen, exactly as the package's
    docstring (``explorer.reference``) describes.

    Parameters
    ----------
    scene : pipeline.Scene
        Meshes (drawn in list order, each with its ``transform`` and ``material``), lights,
        ``ambient`` (I_a, RGB) and ``background`` (linear RGB).
    camera : pipeline.Camera
        Perspective (vertical ``fov``) or orthographic (``height``); ``near``/``far`` become VTK's
        clipping range unchanged.
    mode : "minimal" | "zbuffer" | "flat" | "gouraud" | "phong"
        See the package's docstring; ``RefResult.label`` says what VTK did.
    size : (W, H)
        Image width and height in pixels.
    cull_backfaces : bool
        Discard triangles that are clockwise on screen (VTK back-face culling), like the engine's
        ``cull_backfaces=True``. Off by default: both windings are drawn, lit two-sided.

    Returns
    -------
    RefResult with ``color`` (H, W, 3) uint8, ``depth`` (H, W) float64 window depth (1.0 =
    background), ``coverage`` (H, W) bool, top-down.
    """
    import vtk  # noqa: F401  (before the clock starts: ``ms`` is the frame, not VTK's import)
    from vtkmodules.util.numpy_support import vtk_to_numpy

    t0 = time.perf_counter()
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    size = check_size(size)
    scene.validate()
    w, h = size
    lights = list(scene.lights)
    if not lights and mode in ("flat", "gouraud", "phong"):
        # With no light at all VTK draws ka*Ca + kd*Cd (lighting complexity 0). One light of
        # intensity 0 keeps VTK's normal lighting path, whose result is then just ka*Ca.
        lights = [DirectionalLight(direction=(0.0, 0.0, -1.0), intensity=0.0)]

    with LOCK:
        color, zbuf = _draw(window(size), scene, camera, mode, lights, cull_backfaces)

    depth = vtk_to_numpy(zbuf).astype(np.float64).reshape(h, w)[::-1].copy()  # rows bottom-up
    color = np.ascontiguousarray(np.asarray(color, dtype=np.uint8)[:, :, :3])
    if color.shape != (h, w, 3):
        raise RuntimeError(f"VTK returned a {color.shape} image for size {size}")
    ms = (time.perf_counter() - t0) * 1e3
    return RefResult(color=color, depth=depth, coverage=depth < 1.0, ms=ms, label=LABELS[mode],
                     mode=mode)


def _draw(win, scene, camera, mode: str, lights, cull_backfaces: bool):
    """Draw ``scene`` in the render window ``win`` (the caller holds ``LOCK``); returns the
    screenshot (H, W, 3+) and VTK's z-buffer (a ``vtkFloatArray``, rows bottom-up). The window
    is left empty (no actors, no lights) for the next frame."""
    import vtk

    w, h = win.size
    pl = win.plotter
    ren = pl.renderer
    ren.RemoveAllViewProps()
    ren.RemoveAllLights()
    ren.SetBackground(*scene.background)
    ren.SetBackgroundAlpha(1.0)
    ren.GradientBackgroundOff()
    if mode in ("flat", "gouraud", "phong"):
        for light in lights:
            ren.AddLight(vtk_light(light))
    errors: list = []
    keep = []  # keep Python references alive until the frame is read back
    state = pl.ren_win.GetState()
    for mesh in scene.meshes:
        actor, mapper = mesh_actor(mesh, mode, scene.ambient, lights, cull_backfaces)
        if mode == "minimal":
            # No z test: VTK has no switch for it, so set glDepthFunc(GL_ALWAYS) through
            # VTK's state tracker right before this actor draws (depth writes stay on).
            tag = mapper.AddObserver(vtk.vtkCommand.UpdateShaderEvent,
                                     lambda *a, st=state: st.vtkglDepthFunc(_GL_ALWAYS))
            keep.append(tag)
        # VTK reports shader compile/link failures as errors on the mapper and then draws
        # nothing; turn that into an exception instead of a silently empty image.
        keep.append(mapper.AddObserver(vtk.vtkCommand.ErrorEvent,
                                       lambda obj, ev, data=None: errors.append(str(data)),
                                       1.0))
        ren.AddActor(actor)
        keep.append((actor, mapper))
    set_camera(ren, camera)
    pl.renderer.camera_set = True  # keep PyVista from resetting the camera
    try:
        win.render()
    finally:
        state.vtkglDepthFunc(_GL_LEQUAL)  # back to VTK's default for later frames
    if errors:
        ren.RemoveAllViewProps()
        raise RuntimeError(f"VTK failed to draw the {mode} reference: {errors[0]}")
    color = pl.screenshot(return_img=True)
    zbuf = vtk.vtkFloatArray()
    pl.ren_win.GetZbufferData(0, 0, w - 1, h - 1, zbuf)
    ren.RemoveAllViewProps()
    ren.RemoveAllLights()
    return color, zbuf
