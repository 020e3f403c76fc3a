"""The reference side: the same scene rendered by PyVista/VTK offscreen, for like-for-like comparison.

``reference_render(scene, camera, mode, size)`` draws a ``pipeline.Scene`` with VTK's OpenGL2
renderer (Mesa llvmpipe through EGL on a machine without a GPU or display) and reads back the
8-bit colour buffer and the raw window-depth buffer. Everything that VTK would otherwise choose for
us is pinned down, so that the engine's ``conventions="vtk"`` can agree with it to 1 level of 255:

- no anti-aliasing (no multisampling, no FXAA);
- no light kit: exactly the scene's lights, as VTK "scene lights" (world space). A directional light
  is placed so that it TRAVELS along ``DirectionalLight.direction`` (position = -direction, focal
  point = origin); a point light is positional with cone angle 90 deg (not a spotlight) and VTK's
  attenuation 1 / (a0 + a1 d + a2 d^2) from ``PointLight.attenuation``;
- materials through the raw ``vtkProperty`` setters (PyVista would round colours to k/255);
- the camera set field by field, the clipping range (near, far) last, and never reset.

Ambient light: VTK ignores the renderer's ambient colour and draws ``ka * Ca`` (the property's
ambient coefficient times its ambient colour). The engine computes ``ka * I_a * C_d``. So the
actor's ambient colour is set to ``I_a * C_d`` component-wise (``scene.ambient`` times
``material.color``): the same product, no change to VTK's formula.

What VTK runs per mode (see /work/shared/reference-facts.md, every statement re-measured):

- ``"phong"``: smooth per-vertex normals interpolated, lighting evaluated PER PIXEL, two-sided
  (the normal is flipped on back-facing triangles, by screen winding), Phong ``r.v`` specular with a
  local viewer ``V = normalize(eye - P)`` per fragment.
- ``"flat"``: VTK's flat: one normal per triangle (we upload the geometric face normals as cell
  normals, so VTK does not derive them from ``dFdx``/``dFdy``), but lighting is STILL evaluated per
  pixel with the per-pixel position (point lights and the specular term vary inside a facet). This is
  not the textbook "one colour per face".
- ``"gouraud"``: a true per-vertex Gouraud. VTK's own ``interpolation='gouraud'`` compiles the same
  per-pixel shader as Phong, so instead VTK's light loop is moved into the vertex shader with
  ``vtkShaderProperty`` replacements: each vertex computes a front colour (normal n) and a back
  colour (-n); the colours are interpolated perspective-correctly (GLSL's default ``smooth``, as the
  engine does) and the fragment shader picks one with ``gl_FrontFacing``, adding no lighting. The
  interpolated colour is NOT clamped per vertex, only when written to the 8-bit buffer.
- ``"zbuffer"``: unlit: the material colour ``C_d`` (VTK lighting off, ambient 1 with colour ``C_d``,
  diffuse 0), depth test on (VTK's ``GL_LEQUAL``: of two fragments at exactly equal depth the later
  one wins).
- ``"minimal"``: unlit ``C_d`` with NO depth test: the depth function is switched to ``GL_ALWAYS``
  just before each actor draws (through VTK's own ``vtkOpenGLState``, from the mapper's
  ``UpdateShaderEvent``), so the last-drawn fragment wins and its depth is written. Draw order is
  scene order: meshes in list order, triangles in face order (OpenGL keeps primitive order).

Offscreen without a display: the render windows are created as ``vtkEGLRenderWindow`` (headless
EGL, Mesa llvmpipe) unless ``VTK_DEFAULT_OPENGL_WINDOW`` is already set in the environment; that
avoids VTK trying X first ("bad X server connection"). On Debian bookworm this needs the packages
``libegl1 libegl-mesa0 libgl1-mesa-dri`` (their dependencies come along); ``libosmesa6`` makes
``VTK_DEFAULT_OPENGL_WINDOW=vtkOSOpenGLRenderWindow`` (OSMesa) possible as well, which is tried when
EGL gives no OpenGL context.

Render windows (one per image size, at most ``MAX_WINDOWS``, least recently used closed first) are
kept and reused between calls: the first frame of a window costs a shader compile (~50 ms); VTK
caches compiled shader programs per window. They are closed at interpreter exit, or by
``close_all()``. Calls are serialised by a lock (VTK's OpenGL context is
not thread-safe).
"""
from .render import LABELS, MODES, RefResult, reference_render
from .vtk_scene import polydata
from .windows import MAX_WINDOWS, backend_name, close_all, environment

__all__ = ["LABELS", "MAX_WINDOWS", "MODES", "RefResult", "backend_name", "close_all",
           "environment", "polydata", "reference_render"]
