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
from __future__ import annotations

import atexit
import contextlib
import os
import threading
import time
from dataclasses import dataclass

import numpy as np

from pipeline.scene import DirectionalLight, PointLight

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


# --------------------------------------------------------------------------------------------
# Render windows, one per size, reused.

_LOCK = threading.RLock()
_WINDOWS: dict = {}   # (W, H) -> _Window, least recently used first
#: Render windows kept at once; an app that resizes should not keep one GL context per size.
MAX_WINDOWS = 4


class _Window:
    """A PyVista off-screen plotter of one size and whether it has shown its first frame."""

    def __init__(self, size):
        import pyvista as pv

        w, h = size
        backend = None
        errors = []
        # Headless EGL first; OSMesa as a fallback; an explicit user choice wins over both.
        choices = ([os.environ["VTK_DEFAULT_OPENGL_WINDOW"]]
                   if os.environ.get("VTK_DEFAULT_OPENGL_WINDOW")
                   else ["vtkEGLRenderWindow", "vtkOSOpenGLRenderWindow"])
        for choice in choices:
            with environment("VTK_DEFAULT_OPENGL_WINDOW", choice):
                pl = pv.Plotter(off_screen=True, window_size=(w, h), lighting="none",
                                notebook=False)  # (in Jupyter too: no picture of its own)
            if pl.ren_win.SupportsOpenGL():
                backend = pl.ren_win.GetClassName()
                break
            errors.append(choice)
            pl.close()
        if backend is None:
            raise RuntimeError(
                f"VTK could not create an off-screen OpenGL context (tried {', '.join(errors)}). "
                "On Debian/Ubuntu install: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri "
                "(or libosmesa6 and set VTK_DEFAULT_OPENGL_WINDOW=vtkOSOpenGLRenderWindow).")
        # Anti-aliasing off: exact coverage needs single-sampled rasterisation.
        pl.ren_win.SetMultiSamples(0)
        pl.renderer.SetUseFXAA(False)
        pl.renderer.SetUseDepthPeeling(False)
        pl.renderer.RemoveAllLights()
        pl.renderer.SetAutomaticLightCreation(False)
        self.plotter = pl
        self.backend = backend
        self.size = (w, h)
        self.shown = False

    def render(self):
        if not self.shown:
            # The first frame must go through show(): reading the z-buffer of a fresh plotter
            # after only render() returned garbage here.
            self.plotter.show(auto_close=False)
            self.shown = True
        else:
            self.plotter.render()

    def close(self):
        with contextlib.suppress(Exception):
            self.plotter.close()


@contextlib.contextmanager
def environment(name, value):
    """Context manager: the environment variable ``name`` set to ``value`` (restored after), e.g.
    ``VTK_DEFAULT_OPENGL_WINDOW`` to choose VTK's off-screen window class."""
    old = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = old


def _window(size) -> _Window:
    win = _WINDOWS.pop(size, None)
    if win is None:
        while len(_WINDOWS) >= MAX_WINDOWS:  # close the least recently used one
            _WINDOWS.pop(next(iter(_WINDOWS))).close()
        win = _Window(size)
    _WINDOWS[size] = win  # (re)insert as most recently used
    return win


def close_all() -> None:
    """Close every cached render window (also done automatically at interpreter exit)."""
    with _LOCK:
        for win in _WINDOWS.values():
            win.close()
        _WINDOWS.clear()


atexit.register(close_all)


def backend_name(size=(64, 64)) -> str:
    """The VTK render-window class used for ``size`` (e.g. ``"vtkEGLRenderWindow"``)."""
    with _LOCK:
        return _window(_check_size(size)).backend


# --------------------------------------------------------------------------------------------
# Scene -> VTK objects.

def _world_geometry(mesh):
    """World-space geometry of one mesh, computed in float64 before VTK sees it (VTK would do the
    model transform in float32). Returns points (V, 3), unit vertex normals (V, 3) and unit face
    normals (F, 3) (counter-clockwise winding = front; 0 for a degenerate face), all float64."""
    m = np.asarray(mesh.transform, dtype=np.float64)
    pts = mesh.vertices @ m[:3, :3].T + m[:3, 3]
    normal_matrix = np.linalg.inv(m[:3, :3]).T  # inverse-transpose keeps normals perpendicular
    vn = _normalize(mesh.vertex_normals @ normal_matrix.T)
    f = mesh.faces
    fn = _normalize(np.cross(pts[f[:, 1]] - pts[f[:, 0]], pts[f[:, 2]] - pts[f[:, 0]]))
    return pts, vn, fn


def _normalize(v):
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def polydata(points, faces, point_normals=None, cell_normals=None):
    """A ``vtkPolyData`` of triangles: ``points`` (V, 3) float, ``faces`` (F, 3) int, optional
    ``point_normals`` (V, 3) or ``cell_normals`` (F, 3) — how the reference hands a mesh to VTK."""
    import vtk
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray

    poly = vtk.vtkPolyData()
    vpts = vtk.vtkPoints()
    vpts.SetData(numpy_to_vtk(np.ascontiguousarray(points, dtype=np.float64), deep=True))
    poly.SetPoints(vpts)
    conn = np.ascontiguousarray(faces, dtype=np.int64).reshape(-1)
    offsets = np.arange(0, len(conn) + 1, 3, dtype=np.int64)
    cells = vtk.vtkCellArray()
    cells.SetData(numpy_to_vtkIdTypeArray(offsets, deep=True),
                  numpy_to_vtkIdTypeArray(conn, deep=True))
    poly.SetPolys(cells)
    if point_normals is not None:
        arr = numpy_to_vtk(np.ascontiguousarray(point_normals, dtype=np.float64), deep=True)
        arr.SetName("Normals")
        poly.GetPointData().SetNormals(arr)
    if cell_normals is not None:
        arr = numpy_to_vtk(np.ascontiguousarray(cell_normals, dtype=np.float64), deep=True)
        arr.SetName("Normals")
        poly.GetCellData().SetNormals(arr)
    return poly


def _vtk_light(light):
    import vtk

    lt = vtk.vtkLight()
    # Scene light: world-space position/focal point (a headlight would take VTK's special
    # infinite-viewer branch, see reference-facts.md).
    lt.SetLightTypeToSceneLight()
    lt.SetSwitch(True)
    if isinstance(light, DirectionalLight):
        d = np.asarray(light.direction)
        lt.SetPositional(False)
        lt.SetFocalPoint(0.0, 0.0, 0.0)
        lt.SetPosition(*(-d))  # VTK's light travels position -> focal point
        lt.SetAttenuationValues(1.0, 0.0, 0.0)
    elif isinstance(light, PointLight):
        p = np.asarray(light.position)
        lt.SetPositional(True)
        lt.SetPosition(*p)
        lt.SetFocalPoint(*(p - np.array([0.0, 0.0, 1.0])))  # only a spotlight's axis uses it
        lt.SetConeAngle(90.0)  # >= 90: not a spotlight (the default 30 is a hard-edged spot)
        lt.SetAttenuationValues(*light.attenuation)
    else:
        raise ValueError(f"unsupported light type {type(light).__name__}")
    lt.SetColor(*light.color)  # VTK's lightColor = intensity * diffuse colour
    lt.SetIntensity(float(light.intensity))
    return lt


def _set_material(prop, material, ambient, lit: bool):
    if lit:
        prop.LightingOn()
        prop.SetAmbient(material.ka)
        prop.SetDiffuse(material.kd)
        prop.SetSpecular(material.ks)
        prop.SetSpecularPower(material.n)
        # VTK draws ka * Ca and ignores the renderer ambient; Ca = I_a * C_d gives ka I_a C_d.
        prop.SetAmbientColor(*(np.asarray(ambient) * np.asarray(material.color)))
        prop.SetDiffuseColor(*material.color)
        prop.SetSpecularColor(*material.specular_color)
    else:
        # Lighting off: VTK writes ambient*Ca + diffuse*Cd; choose exactly C_d.
        prop.LightingOff()
        prop.SetAmbient(1.0)
        prop.SetAmbientColor(*material.color)
        prop.SetDiffuse(0.0)
        prop.SetDiffuseColor(*material.color)
        prop.SetSpecular(0.0)
    prop.SetOpacity(1.0)


def _gouraud_shaders(lights):
    """GLSL for the per-vertex light loop: (vertex Light::Dec, vertex Light::Impl, fragment
    Light::Dec, fragment Light::Impl). The loop is VTK's own per-fragment code (vtkOpenGLPoly-
    DataMapper, OpenGL2, non-PBR), unrolled over ``lights`` with each light's type known. The
    uniform names are VTK's: VTK sets them for the program, in whichever stage they are used."""
    dec = [
        "//VTK::Light::Dec",
        "uniform float ambientIntensity;", "uniform float diffuseIntensity;",
        "uniform float opacityUniform;", "uniform vec3 ambientColorUniform;",
        "uniform vec3 diffuseColorUniform;", "uniform float specularIntensity;",
        "uniform vec3 specularColorUniform;", "uniform float specularPowerUniform;",
    ]
    body = []
    for i, light in enumerate(lights):
        dec.append(f"uniform vec3 lightColor{i};")
        dec.append(f"uniform vec3 lightDirectionVC{i};")
        if isinstance(light, PointLight):
            dec.append(f"uniform vec3 lightPositionVC{i};")
            dec.append(f"uniform vec3 lightAttenuation{i};")
            body.append(f"""
  L = P - lightPositionVC{i};
  dist = length(L);
  L = normalize(L);
  att = 1.0 / (lightAttenuation{i}.x + lightAttenuation{i}.y * dist
               + lightAttenuation{i}.z * dist * dist);""")
        else:
            body.append(f"""
  L = lightDirectionVC{i};
  att = 1.0;""")
        body.append(f"""
  df = max(0.0, att * dot(n, -L));
  diffuse += df * lightColor{i};
  sf = sign(df) * att * pow(max(1e-5, dot(reflect(L, n), V)), specularPowerUniform);
  specular += sf * lightColor{i};""")
    dec.append("smooth out vec4 gouraudFrontVSOutput;")
    dec.append("smooth out vec4 gouraudBackVSOutput;")
    dec.append(f"""
vec3 gouraudShade(vec3 n, vec3 P)
{{
  vec3 V = normalize(-P);  // local viewer: the eye is the origin of view coordinates
  vec3 diffuse = vec3(0.0);
  vec3 specular = vec3(0.0);
  vec3 L;
  float dist, att, df, sf;
  {''.join(body)}
  return ambientIntensity * ambientColorUniform
       + diffuse * (diffuseIntensity * diffuseColorUniform)
       + specular * (specularIntensity * specularColorUniform);
}}""")
    vs_impl = """//VTK::Light::Impl
  {
    vec3 nG = normalize(normalMatrix * normalMC);
    gouraudFrontVSOutput = vec4(gouraudShade(nG, vertexVCVSOutput.xyz), opacityUniform);
    gouraudBackVSOutput = vec4(gouraudShade(-nG, vertexVCVSOutput.xyz), opacityUniform);
  }"""
    # Fragment: keep VTK's declarations, drop its lighting; `smooth` (perspective-correct) is
    # GLSL's default interpolation qualifier.
    fs_dec = "//VTK::Light::Dec\nsmooth in vec4 gouraudFrontVSOutput;\nsmooth in vec4 gouraudBackVSOutput;"
    fs_impl = "fragOutput0 = gl_FrontFacing ? gouraudFrontVSOutput : gouraudBackVSOutput;"
    return "\n".join(dec), vs_impl, fs_dec, fs_impl


def _actor(mesh, mode, ambient, lights, cull_backfaces):
    import vtk

    pts, vn, fn = _world_geometry(mesh)
    if mode == "flat":
        poly = polydata(pts, mesh.faces, cell_normals=fn)
    elif mode in ("phong", "gouraud"):
        poly = polydata(pts, mesh.faces, point_normals=vn)
    else:
        poly = polydata(pts, mesh.faces)
    mapper = vtk.vtkPolyDataMapper()
    mapper.SetInputData(poly)
    mapper.ScalarVisibilityOff()
    actor = vtk.vtkActor()
    actor.SetMapper(mapper)
    prop = actor.GetProperty()
    _set_material(prop, mesh.material, ambient, lit=mode in ("flat", "gouraud", "phong"))
    if mode == "flat":
        prop.SetInterpolationToFlat()
    elif mode in ("phong", "gouraud"):
        prop.SetInterpolationToPhong()
    prop.SetBackfaceCulling(bool(cull_backfaces))
    if mode == "gouraud":
        vs_dec, vs_impl, fs_dec, fs_impl = _gouraud_shaders(lights)
        sp = actor.GetShaderProperty()
        # first=True: our text replaces the tag before VTK fills it in; a kept tag lets VTK add
        # its own code after ours, a dropped tag (fragment Light::Impl) removes VTK's lighting.
        sp.AddVertexShaderReplacement("//VTK::Light::Dec", True, vs_dec, False)
        sp.AddVertexShaderReplacement("//VTK::Light::Impl", True, vs_impl, False)
        sp.AddFragmentShaderReplacement("//VTK::Light::Dec", True, fs_dec, False)
        sp.AddFragmentShaderReplacement("//VTK::Light::Impl", True, fs_impl, False)
    return actor, mapper


def _set_camera(renderer, camera):
    cam = renderer.GetActiveCamera()
    cam.SetPosition(*camera.eye)
    cam.SetFocalPoint(*camera.target)
    cam.SetViewUp(*camera.up)
    if camera.projection == "orthographic":
        cam.ParallelProjectionOn()
        cam.SetParallelScale(camera.height / 2.0)  # VTK's parallel scale is half the height
    else:
        cam.ParallelProjectionOff()
        cam.SetViewAngle(camera.fov)  # vertical field of view, degrees
    cam.SetClippingRange(camera.near, camera.far)  # LAST: other setters may reset it
    return cam


def _check_size(size):
    try:
        w, h = (int(s) for s in size)
    except (TypeError, ValueError):
        raise ValueError(f"size must be (width, height), got {size!r}") from None
    if w < 1 or h < 1 or w > 8192 or h > 8192:
        raise ValueError(f"size must be between 1 and 8192 pixels per side, got {size!r}")
    return (w, h)


# --------------------------------------------------------------------------------------------
def reference_render(scene, camera, mode: str = "phong", size=(256, 256), *,
                     cull_backfaces: bool = False) -> RefResult:
    """Render ``scene`` seen by ``camera`` with VTK offscreen, exactly as described above.

    Parameters
    ----------
    scene : pipeline.Scene
        Meshes (drawn in list order, each with its ``transform`` and ``material``), lights,
        ``ambient`` (I_a, RGB) and ``background`` (linear RGB).
    camera : pipeline.Camera
        Perspective (vertical ``fov``) or orthographic (``height``); ``near``/``far`` become VTK's
        clipping range unchanged.
    mode : "minimal" | "zbuffer" | "flat" | "gouraud" | "phong"
        See the module docstring; ``RefResult.label`` says what VTK did.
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
    import vtk
    from vtkmodules.util.numpy_support import vtk_to_numpy

    t0 = time.perf_counter()
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    size = _check_size(size)
    scene.validate()
    w, h = size
    lights = list(scene.lights)
    if not lights and mode in ("flat", "gouraud", "phong"):
        # With no light at all VTK draws ka*Ca + kd*Cd (lighting complexity 0). One light of
        # intensity 0 keeps VTK's normal lighting path, whose result is then just ka*Ca.
        lights = [DirectionalLight(direction=(0.0, 0.0, -1.0), intensity=0.0)]

    with _LOCK:
        win = _window(size)
        pl = win.plotter
        ren = pl.renderer
        ren.RemoveAllViewProps()
        ren.RemoveAllLights()
        ren.SetBackground(*scene.background)
        ren.SetBackgroundAlpha(1.0)
        ren.GradientBackgroundOff()
        if mode in ("flat", "gouraud", "phong"):
            for light in lights:
                ren.AddLight(_vtk_light(light))
        errors: list = []
        keep = []  # keep Python references alive until the frame is read back
        state = pl.ren_win.GetState()
        for mesh in scene.meshes:
            actor, mapper = _actor(mesh, mode, scene.ambient, lights, cull_backfaces)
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
        _set_camera(ren, camera)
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

    depth = vtk_to_numpy(zbuf).astype(np.float64).reshape(h, w)[::-1].copy()  # rows bottom-up
    color = np.ascontiguousarray(np.asarray(color, dtype=np.uint8)[:, :, :3])
    if color.shape != (h, w, 3):
        raise RuntimeError(f"VTK returned a {color.shape} image for size {size}")
    ms = (time.perf_counter() - t0) * 1e3
    return RefResult(color=color, depth=depth, coverage=depth < 1.0, ms=ms, label=LABELS[mode],
                     mode=mode)
