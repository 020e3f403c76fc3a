"""``render``: the pipeline, one line per stage, with the stage cache (``cache.py``).

    vertex -> clip -> project -> rasterize -> depth -> interpolate -> lighting -> shade -> output

Read the stages in that order, one module each. This module validates the options once
(``Options``), and is the one place that chooses, per stage, between the readable core function
and its fast stand-in in ``pipeline/fast/`` (same inputs, same outputs): the core runs when a
user substitutes a function of that stage (``overrides``), so that their function really decides
every pixel; otherwise the fast one — compiled (``pipeline/fast/compiled``, numba) or NumPy, as
the ``backend`` option chooses (each stage record says which ran: ``StageRecord.backend``).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from functools import partial

import numpy as np

from . import shade, stages
from .cache import StageCache, scene_cache
from .clip import run_clip
from .depth import depth_test_lequal, run_depth
from .fast import compiled
from .fast import lighting as fast_lighting
from .fast.interpolate import interpolate as fast_interpolate
from .fast.raster import rasterize_and_resolve
from .frame import Frame, StageRecord, scatter_image
from .interpolate import run_interpolate
from .lighting import SITES, SITES_VTK, run_lighting
from .project import run_project
from .rasterize import TIE_RULES, owns_edge, run_rasterize
from .scene import MAX_IMAGE_SIDE, Camera, Scene
from .shader import run_shader
from .vertex import run_vertex

MODES = ("minimal", "zbuffer", "flat", "gouraud", "phong")
CONVENTIONS = ("textbook", "vtk")
#: ``render(..., backend=)``: the fast path's implementation (see ``choose_backend``).
BACKENDS = ("auto", "numpy", "compiled")
#: The environment variable that chooses the backend when ``render`` is not told.
BACKEND_ENV = "PIPELINE_BACKEND"
#: ... and the compiled kernels' threads (``render(..., threads=)``), default 1.
THREADS_ENV = "PIPELINE_THREADS"


@dataclass(frozen=True)
class Options:
    """The render options, validated, with what follows from them (decided once)."""

    mode: str
    size: tuple
    specular: str            # "blinn" | "phong" (the user's choice)
    spec_model: str          # ... "vtk" for VTK's Phong with its 1e-5 floor
    conventions: str
    vtk: bool
    tie_rule: str
    cull: bool
    two_sided: bool
    precision: str
    dtype: type
    unlit: str
    fns: dict                # the stage table: defaults with the overrides applied
    user_raster: tuple       # names of substituted raster stages (-> the readable rasterizer)
    custom_shading: bool     # a shading stage substituted (-> shade_points evaluates them)
    custom_bary: bool        # perspective_barycentrics substituted (-> readable interpolate)
    sites: object            # lighting.SITES[mode] (None: an unlit mode)
    shader: object
    vertex_shader: object
    backend: str = "numpy"   # "numpy" | "compiled": the fast stand-ins that run
    forced: bool = False     # the backend was asked for by name (no fallback to NumPy)
    threads: int = 1         # threads of the compiled rasterizer and interpolation

    @property
    def z_test(self) -> bool:
        return self.mode != "minimal"

    @property
    def relative(self) -> bool:
        """float32 G-buffer positions relative to the eye (``GBuffer.origin``)."""
        return self.dtype == np.float32 and not self.custom_shading

    def record(self) -> dict:
        """``Frame.options``: the options as the user sees them."""
        return dict(mode=self.mode, specular=self.specular, conventions=self.conventions,
                    tie_rule=self.tie_rule, cull_backfaces=self.cull,
                    two_sided=self.two_sided, precision=self.precision, unlit=self.unlit,
                    flat_per_pixel=self.vtk, local_viewer=self.vtk,
                    shader=_name(self.shader), vertex_shader=_name(self.vertex_shader),
                    backend=self.backend, threads=self.threads)


def _name(fn):
    return None if fn is None else getattr(fn, "__name__", type(fn).__name__)


def _check_size(size):
    try:
        width, height = (int(s) for s in size)
    except Exception:
        raise ValueError(f"size must be (width, height), got {size!r}") from None
    if tuple(size) != (width, height) or width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive integers, got {size!r}")
    if width > MAX_IMAGE_SIDE or height > MAX_IMAGE_SIDE:
        raise ValueError(f"image size {width}x{height} exceeds the limit of {MAX_IMAGE_SIDE} "
                         f"pixels per side")
    return width, height


def _choose(name, value, allowed):
    if value not in allowed:
        raise ValueError(f"{name} must be one of {tuple(allowed)}, got {value!r}")
    return value


def choose_backend(backend=None) -> tuple[str, bool]:
    """(the backend that runs, whether it was asked for by name) for ``render``'s ``backend``:
    None reads ``$PIPELINE_BACKEND`` (default "auto"). "auto" is the compiled kernels when
    they can be used (numba installed and compiling), else NumPy — a warning says why, once;
    "numpy" the NumPy fast path; "compiled" the kernels, or a RuntimeError saying why not."""
    source = "backend"
    if backend is None:
        backend, source = os.environ.get(BACKEND_ENV) or "auto", f"${BACKEND_ENV}"
    if backend not in BACKENDS:
        raise ValueError(f"{source} must be one of {BACKENDS}, got {backend!r}")
    if backend == "numpy":
        return "numpy", True
    if compiled.load() is not None:
        return "compiled", backend == "compiled"
    if backend == "compiled":
        raise RuntimeError(f"{source}='compiled' cannot run here: {compiled.reason()}")
    return "numpy", False


def choose_threads(threads=None) -> int:
    """``render``'s ``threads``: None reads ``$PIPELINE_THREADS`` (default 1); 1..64."""
    source = "threads"
    if threads is None:
        threads, source = os.environ.get(THREADS_ENV) or 1, f"${THREADS_ENV}"
    try:
        n = int(threads)
    except (TypeError, ValueError):
        n = 0
    if isinstance(threads, bool) or str(n) != str(threads).strip() or not 1 <= n <= 64:
        raise ValueError(f"{source} must be a whole number of threads in 1..64, got {threads!r}")
    return n


def options(scene, camera, mode, size, specular, conventions, tie_rule, cull_backfaces,
            two_sided, precision, unlit, overrides, shader, vertex_shader=None,
            backend=None, threads=None) -> Options:
    """Validate ``render``'s arguments (a one-line ValueError naming the problem)."""
    _choose("mode", mode, MODES)
    _choose("conventions", conventions, CONVENTIONS)
    vtk = conventions == "vtk"
    specular = _choose("specular", specular or ("phong" if vtk else "blinn"),
                       shade.SPECULAR_MODELS)
    tie_rule = _choose("tie_rule", tie_rule or ("bottom-left" if vtk else "top-left"), TIE_RULES)
    _choose("precision", precision, ("float64", "float32"))
    _choose("unlit", unlit, ("material", "face"))
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a Scene, got {type(scene).__name__}")
    if not isinstance(camera, Camera):
        raise ValueError(f"camera must be a Camera, got {type(camera).__name__}")
    if shader is not None and not callable(shader):
        raise ValueError(f"shader must be a function of the shading sites, got "
                         f"{type(shader).__name__}")
    if vertex_shader is not None and not callable(vertex_shader):
        raise ValueError(f"vertex_shader must be a function (P, N) -> (P, N), got "
                         f"{type(vertex_shader).__name__}")
    if shader is not None and mode in ("minimal", "zbuffer"):
        raise ValueError(f"shader needs a lit mode (flat, gouraud or phong): {mode} is unlit")
    size = _check_size(size)
    scene.validate()
    given = overrides or {}
    fns = stages.resolve(overrides)
    if fns["owns_edge"] is None:
        fns["owns_edge"] = partial(owns_edge, rule=tie_rule)
    if vtk and "specular_phong" not in given:
        fns["specular_phong"] = shade.specular_vtk  # VTK's max(1e-5, v·r) floor
    if vtk and "depth_test" not in given:
        fns["depth_test"] = depth_test_lequal      # VTK: GL_LEQUAL, later wins equal depth
    backend, forced = choose_backend(backend)
    return Options(
        mode, size, specular, "vtk" if (vtk and specular == "phong") else specular,
        conventions, vtk, tie_rule, bool(cull_backfaces),
        vtk if two_sided is None else bool(two_sided), precision,
        np.float32 if precision == "float32" else np.float64, unlit, fns,
        tuple(sorted(k for k in stages.RASTER_STAGES if k in given)),
        any(k in given for k in stages.SHADING_STAGES),
        "perspective_barycentrics" in given, (SITES_VTK if vtk else SITES).get(mode), shader,
        vertex_shader, backend, forced, choose_threads(threads))


# -- the dispatcher: core or fast, per stage -------------------------------------------------------
def fast(o: Options, ran: dict, stage: str, module: str, numpy_fn, *args, threaded=False,
         **kwargs):
    """The fast stand-in of ``stage``: ``pipeline.fast.compiled.<module>``'s function of the
    same name as ``numpy_fn`` when the compiled backend runs (if compiling it fails: NumPy from
    now on, warned once — or a RuntimeError when "compiled" was asked for by name), else
    ``numpy_fn``. ``ran[stage]`` says which ran. ``threaded``: the compiled function takes
    ``threads`` (the NumPy one runs in one thread)."""
    if o.backend == "compiled":
        more = {"threads": o.threads} if threaded and o.threads > 1 else {}
        out = compiled.run(module, numpy_fn.__name__, *args, **kwargs, **more)
        if out is not compiled.FAILED:
            ran[stage] = "compiled"
            return out
        if o.forced:
            raise RuntimeError(f"backend='compiled' cannot run here: {compiled.reason()}")
    ran[stage] = "numpy"
    return numpy_fn(*args, **kwargs)


def rasterize_depth(vert, clip_out, proj, o: Options, ran: dict):
    """Stages 4 and 5 (a ``depth.DepthOut``): the readable rasterizer and z-test when a raster
    stage is substituted, else the fast ones interleaved (``fast/raster.py``, compiled or
    NumPy)."""
    if o.user_raster:
        ran["rasterize"] = "core"
        raster = run_rasterize(vert, clip_out, proj, o.size, o.tie_rule, o.cull,
                               o.fns["edge_function"], o.fns["owns_edge"])
        return run_depth(raster, o.size, o.z_test, o.fns["depth_test"])
    return fast(o, ran, "rasterize", "raster", rasterize_and_resolve, vert, clip_out, proj,
                o.size, o.tie_rule, o.z_test, o.cull, o.vtk, threaded=True)


def interpolate(raster, vert, proj, camera, o: Options, ran: dict):
    """The G-buffer: readable when ``perspective_barycentrics`` is substituted, else fast."""
    if o.custom_bary:
        ran["interpolate"] = "core"
        return run_interpolate(raster, vert, proj, o.size, o.fns["perspective_barycentrics"])
    # float32: positions relative to the eye (lighting.py says why) — except for substituted
    # shading stages, which get world positions and the scene's lights as documented
    origin = np.asarray(camera.eye, dtype=np.float64) if o.relative else None
    return fast(o, ran, "interpolate", "interpolate", fast_interpolate, raster, vert, proj,
                o.size, o.dtype, weights=o.mode == "gouraud", origin=origin, threaded=True)


def lighting(g, vert, lights, camera, o: Options, ran: dict):
    """The shading sites, with the fast light factors for the built-in model (none when shading
    stages are substituted: ``shade_points`` evaluates them) or the vectors for a shader."""
    factors = None
    ran["lighting"] = "core"
    if o.shader is None and not o.custom_shading:
        ran["lighting"] = o.backend

        def factors(P, n, eye, forward, lights, dtype):
            return fast(o, ran, "lighting", "lighting", fast_lighting.light_factors, P, n, eye,
                        forward, lights, o.spec_model, dtype)
    return run_lighting(o.sites, g, vert, lights, camera, o.two_sided, o.dtype, o.vtk,
                        factors, vectors=o.shader is not None,
                        light_vector=o.fns["light_vector"])


def image_builder(o: Options, ran: dict):
    """The function the Frame builds its full images with: the compiled scatter (``fast/
    compiled/output.py``) when that backend runs, else None (``frame.scatter_image``)."""
    mods = compiled.load() if o.backend == "compiled" else None
    ran["output"] = "numpy" if mods is None else "compiled"
    return None if mods is None else _compiled_scatter


def _compiled_scatter(*args):
    """``compiled.output.scatter``, or the Frame's NumPy one if compiling it failed."""
    out = compiled.run("output", "scatter", *args)
    return scatter_image(*args) if out is compiled.FAILED else out


def shading(groups, g, vert, lights, materials, Ia, o: Options):
    """The terms at the pixels: the user's shader, or the built-in model."""
    if o.shader is not None:
        return run_shader(o.shader, groups, g, vert, lights, materials, Ia)
    return shade.run_shade(o.mode, groups, g, vert, lights, materials, Ia, o.fns,
                           shade.SPECULAR_MODELS[o.specular], o.dtype, o.unlit,
                           fast_lighting.combine)


# -- the pipeline ---------------------------------------------------------------------------------
def render(scene: Scene, camera: Camera, mode: str = "phong", size=(256, 256), *,
           specular: str | None = None, conventions: str = "textbook", tie_rule: str | None = None,
           cull_backfaces: bool = False, two_sided: bool | None = None,
           precision: str = "float64", unlit: str = "material", overrides: dict | None = None,
           cache: bool = True, shader=None, vertex_shader=None, backend: str | None = None,
           threads: int | None = None) -> Frame:
    """Render ``scene`` through ``camera``; returns a Frame holding every buffer.

    - ``mode``: ``minimal`` (no z test, last drawn wins, unlit) | ``zbuffer`` (nearest wins,
      unlit) | ``flat`` (one colour per face) | ``gouraud`` (lit per vertex, interpolated) |
      ``phong`` (normal and position interpolated, lit per pixel).
    - ``size``: (width, height) in pixels, each in 1..MAX_IMAGE_SIDE.
    - ``specular``: ``blinn`` (n·h, the lecture's combined model; textbook default) | ``phong``
      (v·r; the default with ``conventions="vtk"``, the only model VTK's shader has).
    - ``conventions``: ``textbook`` (default) | ``vtk``: what VTK/PyVista does, for like-for-like
      comparison with ``explorer.reference`` — Phong specular with VTK's max(1e-5, v·r) floor,
      two-sided lighting, flat = face normal lit per pixel, bottom-left tie rule, GL_LEQUAL
      depth test (later wins equal depth), a local viewer even for orthographic cameras.
    - ``tie_rule``: ``top-left`` (Direct3D; textbook default) | ``bottom-left`` (OpenGL/Mesa; vtk
      default): which triangle owns a pixel centre exactly on a shared edge.
    - ``cull_backfaces``: drop clockwise (on screen) triangles before rasterization.
    - ``two_sided``: light back faces with the flipped normal (default: False textbook, True vtk).
    - ``precision``: ``float64`` | ``float32`` shading arithmetic (rasterization is always exact
      integer arithmetic; depth and barycentrics float64).
    - ``unlit``: colour of the unlit modes: ``material`` or ``face`` (a distinct colour per face,
      which makes the draw order visible in the minimal pipeline).
    - ``overrides``: {stage name: function} substitutes pipeline stages (see ``pipeline.stages``).
    - ``cache``: reuse the outputs of stages whose inputs did not change since the last render of
      this scene (default True); False computes everything afresh and stores nothing.
    - ``shader``: ``fragment(s) -> (K, 3)`` run at the mode's shading sites instead of the
      built-in model (lit modes only; see ``pipeline.shader``).
    - ``vertex_shader``: ``fn(P, N) -> (P, N)`` on the world positions and normals (V, 3) of
      the scene's vertices before clipping, e.g. a displacement (``vertex.shaded_vertices``;
      ``frame.vertices`` then has its inputs as "world_in", "normal_in" and its output as
      "world", "normal").
    - ``backend``: the fast path's implementation (the same pixels, bit for bit, either way):
      ``auto`` (the compiled kernels when numba is installed and compiles, else NumPy, warned
      once), ``numpy``, or ``compiled`` (a RuntimeError if it cannot run here); None (default)
      reads the environment variable ``PIPELINE_BACKEND``, else ``auto``. Substituted stages
      (``overrides``) run the readable core whatever the backend. Each stage record says which
      implementation ran (``StageRecord.backend``: core, numpy or compiled).
    - ``threads``: threads of the compiled rasterizer and interpolation (1..64; the same pixels
      with any number); None (default) reads ``PIPELINE_THREADS``, else 1. Two win on an idle
      2-core machine and lose on a busy one (a class's server spends its cores on sessions):
      ``docs/performance.md``. The NumPy path runs in one thread.
    """
    o = options(scene, camera, mode, size, specular, conventions, tie_rule, cull_backfaces,
                two_sided, precision, unlit, overrides, shader, vertex_shader, backend, threads)
    store = scene_cache(scene) if cache else StageCache()
    meshes, lights = list(scene.meshes), tuple(scene.lights)
    materials, Ia = tuple(m.material for m in meshes), tuple(scene.ambient)
    geo = (tuple((m, m.version) for m in meshes), camera, o.size, vertex_shader)
    raster_key = geo + (o.tie_rule, o.z_test, o.cull, o.vtk, o.backend,
                        tuple((k, o.fns[k]) for k in o.user_raster))
    light_key = (raster_key, mode, o.spec_model, o.two_sided, precision, o.vtk, lights,
                 tuple(o.fns[k] for k in stages.SHADING_STAGES), shader is not None)
    shade_key = (light_key, materials, Ia, unlit, shader)
    records: list[StageRecord] = []
    ran: dict = {}                          # stage name -> the implementation that ran
    run = partial(_run, store, records, o, ran)

    vert = run("vertex", geo, lambda: run_vertex(meshes, camera.view_matrix(),
                                                  camera.projection_matrix(o.size[0] / o.size[1]),
                                                  vertex_shader))
    clip_out = run("clip", geo, lambda: run_clip(vert.clip, vert.faces))
    proj = run("project", geo, lambda: run_project(vert.clip, o.size))
    raster = run("rasterize", raster_key, lambda: rasterize_depth(vert, clip_out, proj, o, ran))
    g = run("interpolate", raster_key + (precision, o.relative),
            lambda: interpolate(raster, vert, proj, camera, o, ran))
    groups = run("lighting", light_key, lambda: lighting(g, vert, lights, camera, o, ran),
                 lambda gr: {"sites": sum(len(x.P) for x in gr), "lights": len(lights)})
    terms, notes = run("shade", shade_key, lambda: shading(groups, g, vert, lights, materials,
                                                           Ia, o),
                       lambda tn: {"pixels": len(g.pix), "lights": len(lights)})
    records[-1].notes = list(notes)

    t0 = time.perf_counter()
    frame = Frame(o.size, scene, camera, mode, g, raster, vert, proj, clip_out, terms,
                  (lights, materials, Ia), o.record(), o.fns, shade.SPECULAR_MODELS[o.specular],
                  records, scatter=image_builder(o, ran))
    records.append(StageRecord("output", (time.perf_counter() - t0) * 1e3,
                               {"pixels": o.size[0] * o.size[1]}, None, backend=ran["output"]))
    _annotate(records, o)
    return frame


# -- warming the compiled kernels -------------------------------------------------------------------
def warm_up(backend=None) -> dict:
    """Compile (or load from their disk cache) the compiled kernels every frame uses, so that
    no user's first frame waits for them: renders a small scene with a triangle cut by the near
    plane in each lit mode and precision, and reads its images. Returns {"backend": what ran,
    "seconds": the time it took, "cache": the kernels' cache folder or None}. Does nothing but
    report "numpy" when the compiled backend is off (``backend``: as ``render``'s)."""
    from .scene import Material, Mesh, PointLight

    t0 = time.perf_counter()
    which, _ = choose_backend(backend)
    if which == "compiled":
        v = np.array([[-1, -1, -3], [1, -1, -3], [0, 1, -3], [-1, -1, -3], [1, 0, 2], [0, 1, 1.]])
        still = Mesh(v, np.array([[0, 1, 2], [3, 4, 5]]), material=Material())
        moved = Mesh(v, still.faces, material=Material(), transform=np.diag([1, 1, 0.9, 1.]))
        camera = Camera.look_at((0, 0, 0.5), (0, 0, -1), fov=60, near=0.1)
        # (read-only arrays — a static mesh's, the G-buffer's — and writable ones are kernels
        # of their own: every mode's sites in both precisions, a static and a moved mesh)
        for mesh in (still, moved):
            for precision in ("float64", "float32"):
                for mode, conventions in (("phong", "textbook"), ("gouraud", "textbook"),
                                          ("flat", "vtk")):
                    f = render(Scene([mesh], [PointLight(position=(1, 2, 3))]), camera, mode,
                               (16, 12), precision=precision, conventions=conventions,
                               cache=False, backend="compiled" if backend is None else backend)
                    f.coverage, f.rgb8(), f.color, f.depth, f.normal, f.position
                    f.terms["specular"]
        which = f.stage("rasterize").backend
    return {"backend": which, "seconds": time.perf_counter() - t0,
            "cache": compiled.cache_dir() if which == "compiled" else None}


# -- the stage records ------------------------------------------------------------------------------
COUNTS = {
    "vertex": lambda v: {"vertices": len(v.world), "faces": len(v.faces)},
    "clip": lambda c: {"kept": len(c.simple), "clipped": int(np.count_nonzero(c.clipped)),
                       "offscreen": int(np.count_nonzero(c.offscreen)),
                       "sub_triangles": len(c.sub_parent)},
    "project": lambda p: {"vertices": len(p.X)},
    "rasterize": lambda r: {k: r.counts[k] for k in (
        "rasterized", "fragments", "culled", "degenerate", "no_pixel_centre",
        "hidden_z_rejected", "chunks", "readable_path")},
    "interpolate": lambda g: {"visible_pixels": len(g.pix)},
}


def _run(store, records, o: Options, ran, name, key, compute, counts=None):
    """One stage through the cache, its record saying which implementation ran (``ran``); the
    rasterize stage's record is followed by depth's (they run interleaved on the fast path:
    the time is split between them)."""
    value = store.run(name, key, compute, records, counts or COUNTS.get(name))
    rec = records[-1]
    if rec.skipped is None:
        rec.backend = ran.get(name)
    if name == "rasterize":
        depth_counts = {"covered_pixels": value.counts["covered_pixels"],
                        "test": "nearest wins" if o.z_test else "none: last drawn wins"}
        if rec.skipped is None:
            rec.ms = value.ms["rasterize"]
            hidden = value.counts["hidden_z_rejected"]
            if hidden:
                rec.notes = [f"hierarchical z: {hidden} back faces not rasterized, each behind "
                             f"the depth already in its screen tiles (coverage counts their "
                             f"fragments when read)"]
        records.append(StageRecord("depth", value.ms["depth"] if rec.skipped is None else 0.0,
                                   depth_counts, rec.skipped, backend=rec.backend))
    return value


def _annotate(records, o: Options) -> None:
    """What the records of the lighting and shade stages say about the options."""
    lit = next(r for r in records if r.name == "lighting")
    if o.sites is None:
        lit.skipped, lit.backend = f"{o.mode} mode is unlit", None
    elif o.shader is not None:
        lit.notes = ["a shader: the vectors l, h, r and I at the sites, no built-in factors"]
    elif o.custom_shading:
        lit.notes = ["substituted shading stages: all terms evaluated in 'shade'"]
