"""``explorer bench``: how fast the engine is, how accurate, and what each skip is worth.

    explorer bench --quick            # CI-sized (a few minutes on 2 cores)
    explorer bench --full             # the whole sweep (much longer)
    explorer bench --smoke            # seconds: checks the machinery (used by the tests)

Parts (``--parts``, default all):

- ``sweep``: mode (flat, gouraud, phong) x tessellation x image size x precision (float32,
  float64) x supersampling (k x k) on a UV sphere lit by one point light. Each configuration is
  timed (median of ``repeats`` full frames, ``cache=False``, after ``warmup`` frames) and compared
  with the ANALYTIC ground truth (``explorer.reference.analytic``: a true sphere, ray-cast, shaded exactly
  with the same lights, material and specular model). The PyVista reference of the same scene
  (``explorer.reference.reference_render``) is timed in the same run and compared the same way.
- ``headline``: the engine issue's figures: a ~100k-triangle sphere at 512x512, one point light,
  full Phong frame — engine vs a PyVista offscreen frame (render + screenshot, mesh already
  uploaded) measured interleaved in the same run, back-face culling off on both and on on both;
  the shading-only update after a material change (and after a light move) vs the engine's own
  full frame; a ~1M-triangle sphere at 1024x768: time and per-frame working set (tracemalloc
  peak during ``render``, beyond the scene).
- ``scaling``: time against triangles (512x512) and against pixels (~32k triangles), engine and
  PyVista.
- ``skips``: the price of every skip on catalog scenes: the stage cache on material and on light
  changes, zero-term skipping, back-face culling, off-screen rejection, shading only visible
  pixels (see ``_skips`` for how each counterfactual is obtained).
- ``depth``: depth precision as near/far grows: distinct depth levels on a slanted plane and the
  z-fighting share of two nearly coincident planes, with the engine's depth (float64, packed
  > 40-bit keys) and with float32 and 24-bit depth buffers (the engine's depths rounded).
- ``backends``: the NumPy and the compiled fast path side by side (``explorer.bench.backends``).

Supersampling: the engine has no supersampling option, so the benchmark renders at k x k the size
and box-filters the colour down (``explorer.reference.analytic.box_filter``); the analytic truth is sampled on
the same k x k grid. The headline "error" of a configuration (``err``) is the mean absolute error
in 8-bit levels over every pixel either image covers, against the truth box-filtered from 6 x 6
samples per pixel (an anti-aliased ideal), so that silhouette aliasing counts and supersampling can
reduce it. ``interior_*`` errors compare only pixels fully covered in both, against the truth at
the same sample positions: pure tessellation + interpolation error.

The specular model is Phong's v·r for everything (``--specular``), because that is what VTK runs:
engine, truth and reference then compute the same model. Times are medians; the machine is shared
and noisy, so compare ratios measured in the same run (the JSON keeps every repeat).

Outputs in ``--out`` (default docs/benchmarks): ``bench-<preset>.json`` (everything, with the date,
core count, command and versions), ``bench-<preset>.md`` (tables), and PNG plots
``<preset>-pareto.png``, ``<preset>-convergence.png``, ``<preset>-scaling.png``,
``<preset>-depth.png``.
"""
from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
import tracemalloc
from dataclasses import replace
from pathlib import Path

import numpy as np

from pipeline import Camera, DirectionalLight, Material, Mesh, PointLight, Scene, render

from explorer.reference.analytic import box_filter, true_sphere
from .backends import compare_backends
from .backends import markdown as backends_markdown
from explorer.metrics import compare_images, to_levels
from .timing import interleaved, median_ms

#: Presets. ``sizes`` are (W, H); ``tessellations`` are UV-sphere latitude bands (about 8 t^2
#: triangles); ``ss`` supersampling factors k.
PRESETS = {
    "smoke": dict(
        modes=("flat", "phong"), tessellations=(4, 8), sizes=((48, 48),),
        precisions=("float32", "float64"), ss=(1, 2), warmup=0, repeats=1, truth_samples=2,
        reference=True, ref_repeats=1,
        headline=dict(tess=8, size=(64, 64), repeats=1, big_tess=8, big_size=(64, 48)),
        scaling=dict(tess=(4, 8), size=(64, 64), tess_px=8, sizes=((32, 32), (64, 64)),
                     repeats=1),
        skips=dict(scenes=("sphere",), size=(64, 64), repeats=1),
        depth=dict(ratios=(1e1, 1e4), size=(48, 48)),
    ),
    "quick": dict(
        modes=("flat", "gouraud", "phong"), tessellations=(8, 16, 32, 64, 112),
        sizes=((128, 128), (256, 256)), precisions=("float32", "float64"), ss=(1, 2),
        warmup=1, repeats=3, truth_samples=6, reference=True, ref_repeats=3,
        # (15 interleaved rounds of the 8 headline frames, ~6 s: the same-run ratio of a
        # median of 5 moved by +-6 % between runs on this machine)
        headline=dict(tess=112, size=(512, 512), repeats=15, big_tess=354,
                      big_size=(1024, 768)),
        scaling=dict(tess=(16, 32, 64, 112, 160, 224), size=(512, 512), tess_px=64,
                     sizes=((128, 128), (256, 256), (512, 512), (1024, 768)), repeats=3),
        skips=dict(scenes=("sphere", "torus", "overlap", "ant"), size=(512, 512), repeats=5),
        depth=dict(ratios=(1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7), size=(128, 128)),
    ),
    "full": dict(
        modes=("flat", "gouraud", "phong"), tessellations=(4, 8, 16, 32, 64, 112, 160, 224),
        sizes=((128, 128), (256, 256), (512, 512)), precisions=("float32", "float64"),
        ss=(1, 2, 3), warmup=1, repeats=5, truth_samples=6, reference=True, ref_repeats=5,
        headline=dict(tess=112, size=(512, 512), repeats=25, big_tess=354,
                      big_size=(1024, 768)),
        scaling=dict(tess=(8, 16, 32, 64, 112, 160, 224, 354), size=(512, 512), tess_px=64,
                     sizes=((64, 64), (128, 128), (256, 256), (512, 512), (1024, 768),
                            (1024, 1024), (2048, 1536)), repeats=5),
        skips=dict(scenes=("sphere", "torus", "overlap", "ant", "airplane", "nut", "cube"),
                   size=(512, 512), repeats=5),
        depth=dict(ratios=(1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7), size=(256, 256)),
    ),
}
PARTS = ("sweep", "headline", "scaling", "skips", "depth", "backends")

#: The benchmark's light and material: one point light up and to the right of the eye, the
#: catalog's default material (k_s = 0.4, n = 32: a visible highlight).
LIGHT = PointLight(position=(2.0, 2.5, 4.0))
EYE = (0.0, 0.0, 4.0)


# ---------------------------------------------------------------------------------------------
# Small tools

def sphere_scene(tessellation: int, material: Material | None = None, lights=None):
    """(Scene, Camera): the UV sphere (radius 1 at the origin, ``scenes.uv_sphere``: poles on z,
    seen pole-on from ``EYE``) lit by ``LIGHT``. Kept as it is so that figures stay comparable
    across runs; the catalog's "sphere" is the same mesh turned to be seen from the side."""
    from explorer.scenes import lit_scene, uv_sphere

    mesh = uv_sphere(tessellation=tessellation)
    if material is not None:
        mesh.material = material
    return lit_scene([mesh], list(lights) if lights is not None else [LIGHT], eye=EYE)


def _progress(total, desc, enabled):
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency of the benchmark
        tqdm = None
    if tqdm is None or not enabled:
        class _Null:
            def update(self, n=1):
                pass

            def set_postfix_str(self, s):
                pass

            def close(self):
                pass
        return _Null()
    return tqdm(total=total, desc=desc, unit="cfg", file=sys.stderr, dynamic_ncols=True,
                mininterval=1.0)


def _levels_diff(a, b):
    return np.abs(to_levels(a) - to_levels(b))


def _ss_render(scene, cam, mode, size, k, **opts):
    """Render at k x the size (cache off); returns (frame, colour (H, W, 3), coverage (H, W) share
    of covered samples), the images box-filtered back to ``size``."""
    w, h = size
    frame = render(scene, cam, mode=mode, size=(w * k, h * k), cache=False, **opts)
    return frame, box_filter(frame.color, k), box_filter((frame.depth < 1).astype(float), k)


def image_errors(color, cover, truth_k, truth_aa):
    """Errors of an image against the analytic truth, in 8-bit levels (see module docstring)."""
    union = (cover > 0) | (truth_aa.coverage > 0)
    d = _levels_diff(color, truth_aa.color)
    err = float(d[union].mean()) if union.any() else 0.0
    m = compare_images(color, truth_k.color, cover >= 1, truth_k.mask)
    spec = truth_k.terms["specular"].sum(axis=2)
    hl = (spec > 0.25 * spec.max()) & (cover >= 1) if spec.max() > 0 else np.zeros_like(union)
    dk = _levels_diff(color, truth_k.color).max(axis=2)
    return {"err": err, "interior_mean": m.mean_abs, "interior_max": m.max_abs,
            "interior_psnr": None if math.isinf(m.psnr) or math.isnan(m.psnr) else m.psnr,
            "interior_share_over_2": m.share_over_2,
            "highlight_mean": float(dk[hl].mean()) if hl.any() else None,
            "highlight_max": int(dk[hl].max()) if hl.any() else None,
            "coverage_mismatch_share": m.coverage_mismatch_share}


# ---------------------------------------------------------------------------------------------
# Part 1: the sweep

def _sweep(cfg, specular, progress, log):
    modes, tess, sizes = cfg["modes"], cfg["tessellations"], cfg["sizes"]
    precs, sss = cfg["precisions"], cfg["ss"]
    total = len(sizes) * len(tess) * len(modes) * len(sss) + (
        len(sizes) * len(tess) * len(modes) if cfg["reference"] else 0)
    bar = _progress(total, "sweep", progress)
    rows, ref_rows = [], []
    truth_ms = {}
    for size in sizes:
        truths = {k: true_sphere((0, 0, 0), 1.0, *sphere_scene(8), size, samples=k,
                                 specular=specular) for k in sorted(set(sss) | {1})}
        truth_aa = true_sphere((0, 0, 0), 1.0, *sphere_scene(8), size,
                               samples=cfg["truth_samples"], specular=specular)
        truth_ms[f"{size[0]}x{size[1]}"] = {f"k={k}": t.ms for k, t in truths.items()} | {
            f"k={cfg['truth_samples']} (anti-aliased)": truth_aa.ms}
        for t in tess:
            scene, cam = sphere_scene(t)
            ntri = len(scene.meshes[0].faces)
            for mode in modes:
                for k in sss:
                    bar.set_postfix_str(f"{mode} t={t} {size[0]}x{size[1]} k={k}")
                    fns = {p: (lambda p=p: _ss_render(scene, cam, mode, size, k, precision=p,
                                                      specular=specular)) for p in precs}
                    times = interleaved(fns, cfg["repeats"], cfg["warmup"])
                    images = {}
                    for p in precs:
                        frame, color, cover = fns[p]()
                        images[p] = color
                        row = {"renderer": "engine", "mode": mode, "tessellation": t,
                               "triangles": ntri, "size": f"{size[0]}x{size[1]}",
                               "pixels": size[0] * size[1], "precision": p, "ss": k,
                               "ms": times[p][0], "ms_all": times[p][1],
                               "stages_ms": {r.name: r.ms for r in frame.stages}}
                        row.update(image_errors(color, cover, truths[k], truth_aa))
                        rows.append(row)
                    if "float32" in images and "float64" in images:
                        d = _levels_diff(images["float32"], images["float64"])
                        for row in rows[-len(precs):]:
                            row["f32_vs_f64_max"] = int(d.max())
                            row["f32_vs_f64_share_differs"] = float((d.max(axis=2) > 0).mean())
                    bar.update()
                if cfg["reference"]:
                    bar.set_postfix_str(f"pyvista {mode} t={t} {size[0]}x{size[1]}")
                    ref_rows.append(_reference_row(scene, cam, mode, size, t, ntri, cfg,
                                                   truths[1], truth_aa, log))
                    bar.update()
    bar.close()
    return rows, [r for r in ref_rows if r is not None], truth_ms


def _reference_row(scene, cam, mode, size, t, ntri, cfg, truth_1, truth_aa, log):
    try:
        from explorer.reference import reference_render
    except Exception as exc:  # pragma: no cover - reference needs VTK
        log(f"reference unavailable: {exc}")
        return None
    try:
        out = {}
        ms, all_ms = median_ms(lambda: out.__setitem__("r", reference_render(
            scene, cam, mode=mode, size=size)), cfg["ref_repeats"], 1)
    except Exception as exc:
        log(f"reference {mode} t={t} failed: {exc}")
        return None
    ref = out["r"]
    row = {"renderer": "pyvista", "mode": mode, "tessellation": t, "triangles": ntri,
           "size": f"{size[0]}x{size[1]}", "pixels": size[0] * size[1], "precision": "float32",
           "ss": 1, "ms": ms, "ms_all": all_ms, "label": ref.label,
           "timed": "reference_render: scene upload + render + colour and depth read-back"}
    row.update(image_errors(ref.color.astype(np.float64) / 255.0,
                            ref.coverage.astype(np.float64), truth_1, truth_aa))
    return row


# ---------------------------------------------------------------------------------------------
# PyVista steady-state frame: mesh uploaded once, then render() + screenshot() per frame.

class PyVistaFrame:
    """A PyVista off-screen plotter showing one engine ``Scene`` (one actor per mesh, world-space
    vertices and normals, exact material, the scene's lights as VTK scene lights, point lights
    with a 90 deg cone = not a spotlight), no anti-aliasing, the engine's camera. ``frame()``
    renders and reads the colour back (``render()`` + ``screenshot()``): one PyVista frame."""

    def __init__(self, scene: Scene, camera: Camera, size, cull_backfaces=False):
        import pyvista as pv
        import vtk

        w, h = size
        from explorer.reference import environment, polydata

        # headless EGL unless the user chose a window class
        with environment("VTK_DEFAULT_OPENGL_WINDOW",
                  os.environ.get("VTK_DEFAULT_OPENGL_WINDOW") or "vtkEGLRenderWindow"):
            self.pl = pl = pv.Plotter(off_screen=True, window_size=(w, h), lighting="none")
        pl.ren_win.SetMultiSamples(0)
        pl.renderer.SetUseFXAA(False)
        pl.renderer.RemoveAllLights()
        pl.renderer.SetAutomaticLightCreation(False)
        pl.renderer.SetBackground(*scene.background)
        self._keep = []
        for mesh in scene.meshes:
            T = mesh.transform
            pts = mesh.vertices @ T[:3, :3].T + T[:3, 3]
            nrm = mesh.vertex_normals @ np.linalg.inv(T[:3, :3])
            nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
            poly = polydata(pts, mesh.faces, point_normals=nrm)    # (the reference's own)
            mapper = vtk.vtkPolyDataMapper()
            mapper.SetInputData(poly)
            mapper.ScalarVisibilityOff()
            actor = vtk.vtkActor()
            actor.SetMapper(mapper)
            prop = actor.GetProperty()
            m = mesh.material
            prop.SetInterpolationToPhong()
            prop.SetAmbient(m.ka)
            prop.SetAmbientColor(*(np.asarray(scene.ambient) * m.color))
            prop.SetDiffuse(m.kd)
            prop.SetDiffuseColor(*m.color)
            prop.SetSpecular(m.ks)
            prop.SetSpecularColor(*m.specular_color)
            prop.SetSpecularPower(m.n)
            prop.SetBackfaceCulling(bool(cull_backfaces))
            pl.renderer.AddActor(actor)
            self._keep += [poly, mapper, actor]
        for light in scene.lights:
            L = vtk.vtkLight()
            L.SetLightTypeToSceneLight()
            L.SetColor(*light.color)
            L.SetIntensity(light.intensity)
            if isinstance(light, PointLight):
                L.SetPositional(True)
                L.SetConeAngle(90.0)
                L.SetPosition(*light.position)
                L.SetFocalPoint(*(np.asarray(light.position) + (0, 0, -1)))
                L.SetAttenuationValues(*light.attenuation)
            else:
                L.SetPositional(False)
                L.SetPosition(*(-np.asarray(light.direction)))
                L.SetFocalPoint(0, 0, 0)
            pl.renderer.AddLight(L)
            self._keep.append(L)
        c = pl.renderer.GetActiveCamera()
        c.SetPosition(*camera.eye)
        c.SetFocalPoint(*camera.target)
        c.SetViewUp(*camera.up)
        c.SetViewAngle(camera.fov)
        c.SetClippingRange(camera.near, camera.far)
        pl.renderer.camera_set = True
        pl.show(auto_close=False)  # first frame: shader compile

    def frame(self):
        self.pl.render()
        return self.pl.screenshot(return_img=True)

    def close(self):
        with contextlib.suppress(Exception):
            self.pl.close()


# ---------------------------------------------------------------------------------------------
# Part 2: the engine issue's headline figures

def _headline(cfg, specular, log, use_pyvista=True):
    hc = cfg["headline"]
    size, reps = tuple(hc["size"]), hc["repeats"]
    scene, cam = sphere_scene(hc["tess"])
    ntri = len(scene.meshes[0].faces)
    out = {"triangles": ntri, "size": f"{size[0]}x{size[1]}", "light": "one point light",
           "mode": "phong", "specular": specular, "conventions": "vtk (same image as PyVista)"}
    fns = {}
    for cull in (False, True):
        for prec in ("float32", "float64"):
            fns[f"engine cull={cull} {prec}"] = (lambda c=cull, p=prec: render(
                scene, cam, "phong", size, cache=False, conventions="vtk", specular=specular,
                cull_backfaces=c, precision=p).rgb8())
    pvs = {}
    if use_pyvista:
        try:
            for cull in (False, True):
                pvs[cull] = PyVistaFrame(scene, cam, size, cull_backfaces=cull)
                fns[f"pyvista cull={cull}"] = pvs[cull].frame
        except Exception as exc:
            log(f"PyVista unavailable for the headline: {exc}")
    times = interleaved(fns, reps, warmup=1)
    out["ms"] = {k: v[0] for k, v in times.items()}
    out["ms_all"] = {k: v[1] for k, v in times.items()}
    ratios = {}
    for cull in (False, True):
        pv_ms = out["ms"].get(f"pyvista cull={cull}")
        for prec in ("float32", "float64"):
            if pv_ms:
                ratios[f"engine/pyvista cull={cull} {prec}"] = (
                    out["ms"][f"engine cull={cull} {prec}"] / pv_ms)
    out["ratios"] = ratios
    # Same image? engine (vtk conventions) vs the PyVista frame, culling off.
    if False in pvs:
        img = pvs[False].frame()[:, :, :3]
        f = render(scene, cam, "phong", size, conventions="vtk", specular=specular)
        m = compare_images(f.rgb8(), img, f.depth < 1, f.depth < 1)
        out["engine_vs_pyvista_image"] = {"max_abs": m.max_abs, "mean_abs": m.mean_abs,
                                          "compared": m.compared}
    for p in pvs.values():
        p.close()
    # A full frame's stage breakdown (engine, culling off, float32).
    f = render(scene, cam, "phong", size, cache=False, conventions="vtk", specular=specular,
               precision="float32")
    out["stages_ms"] = {r.name: r.ms for r in f.stages}

    # Shading-only updates vs the engine's own full frame (float32, culling off), interleaved.
    # Every update is a value not seen before (the stage cache keeps the last two keys: an
    # A/B alternation would find both cached and time nothing).
    mat0 = scene.meshes[0].material
    state = {"i": 0}
    upd_scene, _ = sphere_scene(hc["tess"])

    def material_update():
        state["i"] += 1
        upd_scene.meshes[0].material = replace(mat0, ks=0.2 + 1e-4 * state["i"])
        return render(upd_scene, cam, "phong", size, conventions="vtk", specular=specular,
                      precision="float32")

    def light_update():
        state["i"] += 1
        upd_scene.lights[0] = PointLight(position=(2.0, 2.5, 4.0 + 1e-4 * state["i"]))
        return render(upd_scene, cam, "phong", size, conventions="vtk", specular=specular,
                      precision="float32")

    full = fns["engine cull=False float32"]
    t = interleaved({"full": full, "material": material_update, "light": light_update}, reps, 1)
    fm = material_update()
    out["update"] = {
        "full_ms": t["full"][0], "material_ms": t["material"][0], "light_ms": t["light"][0],
        "material_ratio": t["material"][0] / t["full"][0],
        "light_ratio": t["light"][0] / t["full"][0],
        "ms_all": {k: v[1] for k, v in t.items()},
        "material_update_stages": {r.name: (r.skipped and "skipped") or round(r.ms, 2)
                                   for r in fm.stages}}

    # ~1M triangles at 1024x768: time and working set.
    big_scene, big_cam = sphere_scene(hc["big_tess"])
    bsize = tuple(hc["big_size"])
    nbig = len(big_scene.meshes[0].faces)
    run = lambda: render(big_scene, big_cam, "phong", bsize, cache=False, conventions="vtk",  # noqa
                         specular=specular, precision="float32")
    ms, all_ms = median_ms(run, max(1, min(3, reps)), warmup=1)
    import gc
    gc.collect()
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    frame = run()
    peak = tracemalloc.get_traced_memory()[1] - base
    kept = tracemalloc.get_traced_memory()[0] - base
    tracemalloc.stop()
    del frame
    out["big"] = {"triangles": nbig, "size": f"{bsize[0]}x{bsize[1]}", "ms": ms,
                  "ms_all": all_ms, "peak_mb": peak / 2**20, "frame_kept_mb": kept / 2**20,
                  "scene_mb": sum(a.nbytes for a in (big_scene.meshes[0].vertices,
                                                     big_scene.meshes[0].faces,
                                                     big_scene.meshes[0].vertex_normals)) / 2**20}
    return out


# ---------------------------------------------------------------------------------------------
# Part 3: scaling

def _scaling(cfg, specular, progress, log, use_pyvista=True):
    sc = cfg["scaling"]
    size = tuple(sc["size"])
    rows = []
    bar = _progress(len(sc["tess"]) + len(sc["sizes"]), "scaling", progress)

    def measure(t, sz, axis):
        scene, cam = sphere_scene(t)
        fns = {"engine": lambda: render(scene, cam, "phong", sz, cache=False, specular=specular,
                                        precision="float32")}
        pv = None
        if use_pyvista:
            try:
                pv = PyVistaFrame(scene, cam, sz)
                fns["pyvista"] = pv.frame
            except Exception as exc:
                log(f"PyVista unavailable for scaling: {exc}")
        times = interleaved(fns, sc["repeats"], 1)
        if pv is not None:
            pv.close()
        for k, (ms, all_ms) in times.items():
            rows.append({"axis": axis, "renderer": k, "tessellation": t,
                         "triangles": len(scene.meshes[0].faces), "size": f"{sz[0]}x{sz[1]}",
                         "pixels": sz[0] * sz[1], "ms": ms, "ms_all": all_ms})
        bar.update()

    for t in sc["tess"]:
        measure(t, size, "triangles")
    for sz in sc["sizes"]:
        measure(sc["tess_px"], tuple(sz), "pixels")
    bar.close()
    fits = {}
    for axis, key in (("triangles", "triangles"), ("pixels", "pixels")):
        for r in ("engine", "pyvista"):
            pts = [(x[key], x["ms"]) for x in rows if x["axis"] == axis and x["renderer"] == r]
            if len(pts) >= 2:
                x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
                slope = float(np.polyfit(x, y, 1)[0])
                big = pts[-2:]
                marginal = (big[1][1] - big[0][1]) / (big[1][0] - big[0][0]) * 1e6  # ns per unit
                fits[f"{r} vs {axis}"] = {"loglog_slope": slope,
                                          "marginal_ns_per_unit": marginal}
    return rows, fits


# ---------------------------------------------------------------------------------------------
# Part 4: the price of every skip

def _raster_stage(frame, clip_out=None, hierarchical_z=True):
    """A function timing stages 4 + 5 (rasterize + depth, the fast path ``render`` uses) on a
    frame's own vertex, clip and projection outputs — with ``clip_out`` instead of the frame's,
    or hierarchical z off: what a skip saves, measured on the stage it lives in."""
    from pipeline.fast.raster import rasterize_and_resolve

    o = frame.options
    return lambda: rasterize_and_resolve(
        frame.vertex_out, frame.clip_out if clip_out is None else clip_out, frame.projected,
        frame.size, o["tie_rule"], frame.mode != "minimal", o["cull_backfaces"],
        o["conventions"] == "vtk", hierarchical_z=hierarchical_z)


def _without_frustum_rejection(frame):
    """The frame's clip output with its frustum rejection undone: faces entirely off-screen but
    inside the guard band go on to the rasterizer's set-up like any other face."""
    from pipeline.clip import CLIP_PLANES

    out, clip, faces = frame.clip_out, frame.vertex_out.clip, frame.vertex_out.faces
    inside_clip = (clip @ CLIP_PLANES.T >= 0).all(axis=1)
    movable = out.offscreen & inside_clip[faces].all(axis=1)
    return replace(out, simple=np.sort(np.concatenate([out.simple, np.flatnonzero(movable)])),
                   offscreen=out.offscreen & ~movable)


def _saved(t, with_key, without_key, **extra):
    """{with_ms, without_ms (medians), saved_ms = median of the PAIRED differences (repeat i of
    both, measured back to back: slow drifts of a shared machine cancel)}."""
    w, wo = t[with_key][1], t[without_key][1]
    return {"with_ms": statistics.median(w), "without_ms": statistics.median(wo),
            "saved_ms": statistics.median([b - a for a, b in zip(w, wo)])} | extra


def _skips(cfg, specular, progress, log):
    from explorer.scenes import build_scene

    sk = cfg["skips"]
    size, reps = tuple(sk["size"]), sk["repeats"]
    rows = []
    bar = _progress(len(sk["scenes"]), "skips", progress)
    for name in sk["scenes"]:
        bar.set_postfix_str(name)
        try:
            scene, cam = build_scene(name)
        except Exception as exc:
            log(f"skips: scene {name} unavailable: {exc}")
            bar.update()
            continue
        opts = dict(specular=specular, precision="float32")
        nf = sum(len(m.faces) for m in scene.meshes)
        r = {"scene": name, "triangles": nf, "size": f"{size[0]}x{size[1]}"}
        full = lambda s=scene, c=cam, **kw: render(s, c, "phong", size, cache=False,  # noqa
                                                   **(opts | kw))

        # 1. the stage cache: material change and light change vs a full frame (each update a
        # value not seen before: the cache keeps the last two keys)
        mats = [[m.material for m in scene.meshes]]
        lights = [list(scene.lights)]
        st = {"i": 0}

        def mat_update():
            st["i"] += 1
            for m, mat in zip(scene.meshes, mats[0]):
                m.material = replace(mat, ks=mat.ks * 0.5 + 1e-4 * st["i"])
            return render(scene, cam, "phong", size, **opts)

        def light_update():
            st["i"] += 1
            scene.lights[:] = [DirectionalLight(direction=(-1.0, -1.0, -1.0 - 1e-4 * st["i"]))]
            return render(scene, cam, "phong", size, **opts)

        t = interleaved({"full": full, "mat": mat_update, "light": light_update}, reps, 1)
        r["full_ms"] = t["full"][0]
        r["cache_material"] = _saved(t, "mat", "full")
        r["cache_light"] = _saved(t, "light", "full")
        scene.lights[:] = lights[0]
        for m, mat in zip(scene.meshes, mats[0]):
            m.material = mat

        # 2. zero-term skipping: k_s = 0 (specular skipped) vs k_s = 1e-12 (computed, the same
        # image to the last bit of 8); a second light of intensity 0 vs 1e-12.
        def with_ks(ks):
            def f():
                for m, mat in zip(scene.meshes, mats[0]):
                    m.material = replace(mat, ks=ks)
                return full()
            return f

        extra0 = DirectionalLight(direction=(-1.0, 0.5, -1.0), intensity=0.0)
        extra_tiny = DirectionalLight(direction=(-1.0, 0.5, -1.0), intensity=1e-12)

        def with_extra(light):
            def f():
                scene.lights[:] = lights[0] + [light]
                return full()
            return f

        t = interleaved({"ks0": with_ks(0.0), "ks_tiny": with_ks(1e-12)}, reps, 1)
        r["zero_specular"] = _saved(t, "ks0", "ks_tiny")
        for m, mat in zip(scene.meshes, mats[0]):
            m.material = mat
        t = interleaved({"l0": with_extra(extra0), "l_tiny": with_extra(extra_tiny)}, reps, 1)
        r["zero_light"] = _saved(t, "l0", "l_tiny")
        scene.lights[:] = lights[0]

        # 3. back-face culling (on vs off; the image of a closed mesh is unchanged)
        t = interleaved({"cull": lambda: full(cull_backfaces=True), "nocull": full}, reps, 1)
        a, b = full(cull_backfaces=True), full()
        r["backface_culling"] = _saved(
            t, "cull", "nocull", culled=a.stage("rasterize").counts.get("culled", 0),
            pixels_changed=int((a.rgb8() != b.rgb8()).any(axis=2).sum()))

        # 3b. hierarchical z (on vs off, rasterize + depth; exact: the same frame either way)
        f = full()
        t = interleaved({"hz": _raster_stage(f), "no_hz": _raster_stage(f, hierarchical_z=False)},
                        reps, 1)
        r["hierarchical_z"] = _saved(
            t, "hz", "no_hz", rejected=full(backend="numpy").stage("rasterize").counts.get(
                "hidden_z_rejected", 0))

        # 4. off-screen rejection: zoomed-in camera (fov 8 deg: most faces off-screen), frustum
        # rejection on vs off (then only the rasterizer's bounding-box test rejects them).
        zoom = Camera.look_at(cam.eye, cam.target, cam.up, fov=8.0, near=cam.near, far=cam.far)
        zf = lambda: render(scene, zoom, "phong", size, cache=False, **opts)  # noqa

        fr = zf()
        t = interleaved({"on": _raster_stage(fr),
                         "off": _raster_stage(fr, _without_frustum_rejection(fr))}, reps, 1)
        r["offscreen_rejection"] = _saved(
            t, "on", "off", rejected=fr.stage("clip").counts.get("offscreen", 0),
            camera="fov 8 deg (zoomed in)")

        # 5. shading only visible pixels (deferred): the counterfactual (shading every fragment,
        # forward shading) is estimated from this frame: per-pixel cost of interpolate + lighting
        # + shade, times the fragments that lost the depth test.
        f = full()
        frags = int(f.coverage.sum())   # every fragment, hierarchical-z rejected ones included
        vis = f.stage("interpolate").counts.get("visible_pixels", 0)
        per_px = sum(f.stage(s).ms for s in ("interpolate", "lighting", "shade")) / max(vis, 1)
        r["deferred_shading"] = {"with_ms": f_ms(f), "fragments": frags, "visible_pixels": vis,
                                 "saved_ms": per_px * max(frags - vis, 0),
                                 "without_ms": f_ms(f) + per_px * max(frags - vis, 0),
                                 "estimated": True}
        rows.append(r)
        bar.update()
    bar.close()
    return rows


def f_ms(frame) -> float:
    """Sum of a frame's stage times (ms)."""
    return float(sum(r.ms for r in frame.stages))


# ---------------------------------------------------------------------------------------------
# Part 5: depth precision

def _plane(z, half=3.0, tilt=0.0, yaw=0.0, name="plane"):
    """A square facing +z at depth z (world), optionally tilted about x by ``tilt`` degrees and
    then turned about y by ``yaw`` degrees (both: depth varies along rows and columns)."""
    from explorer.scenes import rotation, translation

    h = half
    m = Mesh([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], [[0, 1, 2], [0, 2, 3]],
             normals=[[0, 0, 1]] * 4, name=name)
    m.transform = translation((0, 0, z)) @ rotation("y", yaw) @ rotation("x", tilt)
    return m


def _depth_precision(cfg, log):
    dc = cfg["depth"]
    size = tuple(dc["size"])
    far = 20.0        # fixed; near = far / ratio (the surfaces stay between near and far)
    D = 10.0          # distance of the surfaces from the eye
    sep = 1e-4        # relative separation of the two planes of the z-fighting test
    rows = []
    for ratio in dc["ratios"]:
        near = far / ratio
        cam = Camera.look_at((0, 0, 0), (0, 0, -1), fov=20.0, near=near, far=far)
        # distinct depth levels on a plane slanted 60 deg and turned 35 deg (depth varies along
        # rows and columns, so every pixel has its own exact depth), spanning ~D +- 1
        slant = Scene(meshes=[_plane(-D, half=1.5, tilt=-60.0, yaw=35.0)], lights=[])
        f = render(slant, cam, "zbuffer", size)
        d = f.depth[f.depth < 1]
        q24 = np.round(d * (2**24 - 1))
        levels = {"float64": int(len(np.unique(d))),
                  "float32": int(len(np.unique(d.astype(np.float32)))),
                  "24-bit": int(len(np.unique(q24)))}
        # z-fighting: two copies of the slanted plane, the far one drawn FIRST and 1e-4 * D
        # behind the near one; ties go to the first drawn, so a pixel where the far plane shows
        # is a z-fighting pixel. float32 / 24-bit: the two planes' exact depths rounded, a pixel
        # fights when the rounded far depth is not larger than the near one.
        def pl(z, name="plane"):
            return _plane(z, half=1.5, tilt=-60.0, yaw=35.0, name=name)
        two = Scene(meshes=[pl(-D * (1 + sep), "far"), pl(-D, "near")], lights=[])
        f2 = render(two, cam, "zbuffer", size)
        covered = f2.depth < 1
        engine_share = float((f2.mesh[covered] == 0).mean())
        fa = render(Scene(meshes=[pl(-D * (1 + sep))], lights=[]), cam, "zbuffer", size)
        fb = render(Scene(meshes=[pl(-D)], lights=[]), cam, "zbuffer", size)
        both = (fa.depth < 1) & (fb.depth < 1)
        za, zb = fa.depth[both], fb.depth[both]
        f32 = float((za.astype(np.float32) <= zb.astype(np.float32)).mean())
        b24 = float((np.round(za * (2**24 - 1)) <= np.round(zb * (2**24 - 1))).mean())
        rows.append({"near_far_ratio": ratio, "near": near, "far": far,
                     "distinct_levels": levels, "slant_pixels": int(len(d)),
                     "zfight_share": {"engine": engine_share, "float32": f32, "24-bit": b24},
                     "separation": f"{sep:g} x distance ({D:g})"})
    return rows


# ---------------------------------------------------------------------------------------------
# Plots

def plot_all(result, out_dir: Path, preset: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    sweep = result.get("sweep", {})
    rows = sweep.get("engine", [])
    refs = sweep.get("pyvista", [])
    stamp = f"explorer bench --{preset} · {result['meta']['date']} · {result['meta']['cores']} cores"
    colors = {"flat": "tab:blue", "gouraud": "tab:orange", "phong": "tab:green"}
    if rows:
        sizes = sorted({r["size"] for r in rows}, key=lambda s: int(s.split("x")[0]))
        # Pareto: time against error per mode, largest size.
        fig, axes = plt.subplots(1, len(sizes), figsize=(6 * len(sizes), 4.8), squeeze=False)
        for ax, size in zip(axes[0], sizes):
            for mode, col in colors.items():
                pts = [r for r in rows if r["mode"] == mode and r["size"] == size]
                if not pts:
                    continue
                for k, marker in zip(sorted({r["ss"] for r in pts}), "os^D"):
                    for prec, fill in (("float64", col), ("float32", "none")):
                        sel = [r for r in pts if r["ss"] == k and r["precision"] == prec]
                        ax.scatter([r["ms"] for r in sel], [r["err"] for r in sel],
                                   marker=marker, facecolors=fill, edgecolors=col, s=28,
                                   label=f"{mode} k={k} {prec}")
                front = _pareto([(r["ms"], r["err"]) for r in pts])
                ax.plot(*zip(*front), color=col, lw=1, alpha=0.7)
            for r in refs:
                if r["size"] == size:
                    ax.scatter(r["ms"], r["err"], marker="x", color=colors.get(r["mode"], "k"),
                               s=30)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("median frame time (ms)")
            ax.set_ylabel("mean |error| vs true sphere (8-bit levels)")
            ax.set_title(f"time vs error, {size} (x = PyVista reference)")
            ax.grid(True, which="both", alpha=0.3)
        axes[0][-1].legend(fontsize=6, ncol=2)
        fig.suptitle(f"Pareto front per mode (lines) · {stamp}", fontsize=9)
        fig.tight_layout()
        written.append(_save(fig, out_dir / f"{preset}-pareto.png"))

        # Convergence: error against tessellation (k = 1, float64), per size; interior error and
        # highlight error.
        fig, axes = plt.subplots(1, 3, figsize=(16, 4.6))
        for size, ls in zip(sizes, ("-", "--", ":", "-.")):
            for mode, col in colors.items():
                sel = sorted([r for r in rows if r["mode"] == mode and r["size"] == size and
                              r["ss"] == 1 and r["precision"] == "float64"],
                             key=lambda r: r["triangles"])
                if not sel:
                    continue
                tr = [r["triangles"] for r in sel]
                axes[0].plot(tr, [max(r["err"], 0.01) for r in sel], ls, color=col, marker="o", ms=3,
                             label=f"{mode} {size}")
                axes[1].plot(tr, [max(r["interior_mean"], 0.01) for r in sel], ls, color=col, marker="o",
                             ms=3, label=f"{mode} {size}")
                axes[2].plot(tr, [max(r["highlight_max"] or 0, 0.01) for r in sel], ls, color=col,
                             marker="o", ms=3, label=f"{mode} {size}")
            for r_mode, col in colors.items():
                sel = sorted([r for r in refs if r["mode"] == r_mode and r["size"] == size],
                             key=lambda r: r["triangles"])
                if sel:
                    axes[1].plot([r["triangles"] for r in sel],
                                 [max(r["interior_mean"], 0.01) for r in sel], ls, color=col,
                                 marker="x",
                                 alpha=0.4, lw=0.8)
        for ax, title in zip(axes, ("mean |error|, all covered pixels",
                                    "mean |error|, interior (x = PyVista)",
                                    "max |error| inside the highlight")):
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_ylim(bottom=0.005)
            ax.set_xlabel("triangles")
            ax.set_ylabel("8-bit levels")
            ax.set_title(title)
            ax.axhline(1.0, color="grey", lw=0.8, ls=":")
            ax.grid(True, which="both", alpha=0.3)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"convergence to the true sphere (k=1, float64) · {stamp}", fontsize=9)
        fig.tight_layout()
        written.append(_save(fig, out_dir / f"{preset}-convergence.png"))

    scal = result.get("scaling", {}).get("rows", [])
    if scal:
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
        for ax, axis, key in ((axes[0], "triangles", "triangles"), (axes[1], "pixels", "pixels")):
            for r, col in (("engine", "tab:green"), ("pyvista", "tab:purple")):
                sel = [x for x in scal if x["axis"] == axis and x["renderer"] == r]
                if sel:
                    ax.plot([x[key] for x in sel], [x["ms"] for x in sel], "o-", color=col,
                            label=r)
            big = result.get("headline", {}).get("big")
            if axis == "triangles" and big:
                ax.scatter([big["triangles"]], [big["ms"]], marker="*", s=80, color="tab:red",
                           label=f"engine {big['size']}")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel(key)
            ax.set_ylabel("median frame time (ms)")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
        axes[0].set_title("time vs triangles (phong, 512x512, float32)")
        axes[1].set_title("time vs pixels (phong, ~32k triangles, float32)")
        fig.suptitle(stamp, fontsize=9)
        fig.tight_layout()
        written.append(_save(fig, out_dir / f"{preset}-scaling.png"))

    dp = result.get("depth", [])
    if dp:
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
        ratios = [r["near_far_ratio"] for r in dp]
        for key, col in (("float64", "tab:green"), ("float32", "tab:orange"),
                         ("24-bit", "tab:purple")):
            axes[0].plot(ratios, [r["distinct_levels"][key] for r in dp], "o-", color=col,
                         label=key)
        axes[0].axhline(dp[0]["slant_pixels"], color="grey", ls=":", lw=0.8,
                        label="pixels on the plane")
        for key, col in (("engine", "tab:green"), ("float32", "tab:orange"),
                         ("24-bit", "tab:purple")):
            axes[1].plot(ratios, [r["zfight_share"][key] for r in dp], "o-", color=col,
                         label=key)
        axes[0].set_title("distinct depth values on a slanted plane")
        axes[1].set_title(f"z-fighting share, planes {dp[0]['separation']} apart")
        for ax in axes:
            ax.set_xscale("log")
            ax.set_xlabel("far / near")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
        axes[0].set_yscale("log")
        fig.suptitle(stamp, fontsize=9)
        fig.tight_layout()
        written.append(_save(fig, out_dir / f"{preset}-depth.png"))
    return written


def _pareto(points):
    """The lower-left front of (time, error) points, sorted by time."""
    front, best = [], math.inf
    for t, e in sorted(points):
        if e < best:
            front.append((t, e))
            best = e
    return front


def _save(fig, path: Path) -> str:
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


# ---------------------------------------------------------------------------------------------
# Markdown

def _f(x, nd=1):
    if x is None:
        return "–"
    if isinstance(x, float) and (math.isnan(x) or math.isinf(x)):
        return "–"
    return f"{x:.{nd}f}"


def markdown(result) -> str:
    meta = result["meta"]
    lines = [f"# Benchmark results: `{meta['command']}`", "",
             f"- date: {meta['date']}", f"- cores: {meta['cores']} (`nproc`); {meta['machine']}",
             f"- python {meta['python']}, numpy {meta['numpy']}, vtk {meta.get('vtk', '–')}",
             f"- git: {meta.get('git', '–')}", f"- wall time of the run: {meta['wall_s']:.0f} s",
             f"- load average (1, 5, 15 min) before / after the run: "
             f"{meta.get('load_before', '–')} / {meta.get('load_after', '–')}",
             "- the machine is shared and noisy (other jobs were running): compare the ratios "
             "measured in the same run, not lone absolute times; every repeat is in the JSON.", ""]
    h = result.get("headline")
    if h:
        lines += ["## Headline (engine issue)", "",
                  f"Full Phong frame, one point light, {h['triangles']} triangles, {h['size']}, "
                  f"conventions=vtk (the same image as PyVista), median of the interleaved "
                  "repeats. Engine frame = `render(...)` + `frame.rgb8()` (the 8-bit image); "
                  "PyVista frame = `plotter.render()` + `screenshot()` with the mesh "
                  "already uploaded (back-face culling through `prop.SetBackfaceCulling`).", "",
                  "| configuration | median ms |", "|---|---|"]
        lines += [f"| {k} | {_f(v)} |" for k, v in h["ms"].items()]
        lines += ["", "| same-run ratio | value | target |", "|---|---|---|"]
        lines += [f"| {k} | {_f(v, 2)} | <= 0.8 |" for k, v in h["ratios"].items()]
        u = h["update"]
        lines += [f"| material-only update / engine full frame ({_f(u['material_ms'])} / "
                  f"{_f(u['full_ms'])} ms) | {_f(u['material_ratio'], 3)} | <= 0.1 |",
                  f"| light-move update / engine full frame ({_f(u['light_ms'])} / "
                  f"{_f(u['full_ms'])} ms) | {_f(u['light_ratio'], 3)} | – |"]
        b = h["big"]
        lines += ["", f"Big mesh: {b['triangles']} triangles at {b['size']}: median "
                  f"{_f(b['ms'])} ms per full frame; per-frame working set (tracemalloc peak "
                  f"during `render`, beyond the scene's {_f(b['scene_mb'])} MB) "
                  f"**{_f(b['peak_mb'])} MB** (target < 200 MB); the returned Frame keeps "
                  f"{_f(b['frame_kept_mb'])} MB.", ""]
        if "engine_vs_pyvista_image" in h:
            e = h["engine_vs_pyvista_image"]
            lines += [f"Same image check (engine vtk conventions vs the PyVista frame): max "
                      f"{e['max_abs']} levels, mean {_f(e['mean_abs'], 3)} over "
                      f"{e['compared']} pixels.", ""]
        lines += ["Stage breakdown of one engine frame (ms): " + ", ".join(
            f"{k} {_f(v)}" for k, v in h["stages_ms"].items()), ""]
    sc = result.get("scaling")
    if sc:
        lines += ["## Scaling", "", "| renderer | axis | triangles | size | median ms |",
                  "|---|---|---|---|---|"]
        lines += [f"| {r['renderer']} | {r['axis']} | {r['triangles']} | {r['size']} | "
                  f"{_f(r['ms'])} |" for r in sc["rows"]]
        lines += ["", "| fit | log-log slope | marginal cost |", "|---|---|---|"]
        lines += [f"| {k} | {_f(v['loglog_slope'], 2)} | {_f(v['marginal_ns_per_unit'], 0)} ns "
                  f"per {'triangle' if 'triangles' in k else 'pixel'} |"
                  for k, v in sc["fits"].items()]
        lines.append("")
    sk = result.get("skips")
    if sk:
        lines += ["## The price of every skip (phong, float32, ms; saved = median of the paired "
                  "differences without − with)", "",
                  "| scene | triangles | full frame | cache: material | cache: light | k_s = 0 "
                  "| light of intensity 0 | back-face culling | hierarchical z | "
                  "off-screen rejection (fov 8°) | deferred shading (est.) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in sk:
            def cell(key):
                x = r[key]
                return f"{_f(x['saved_ms'])} ({_f(x['with_ms'])} vs {_f(x['without_ms'])})"
            lines.append(f"| {r['scene']} | {r['triangles']} | {_f(r['full_ms'])} | "
                         + " | ".join(cell(k) for k in (
                             "cache_material", "cache_light", "zero_specular", "zero_light",
                             "backface_culling", "hierarchical_z", "offscreen_rejection",
                             "deferred_shading"))
                         + " |")
        lines += ["", "Each cell: time saved (with the skip vs without it). Counterfactuals: "
                  "cache = `cache=False` full frame; zero terms = k_s or the light's intensity "
                  "1e-12 instead of 0 (computed, same image); culling = `cull_backfaces` off; "
                  "hierarchical z = the rasterize + depth stage (`pipeline.fast.raster`) with "
                  "`hierarchical_z=False` (same frame); off-screen = the same stage given the "
                  "clip output with its frustum rejection undone (the rasterizer's bounding-box "
                  "test then rejects them); hierarchical z and off-screen time that stage only, "
                  "the others the whole frame; deferred = estimated from "
                  "the frame's per-visible-pixel cost of interpolate + lighting + shade times the "
                  "fragments that lost the depth test (hierarchical-z rejected ones included).", ""]
    lines += backends_markdown(result.get("backends"))
    dp = result.get("depth")
    if dp:
        lines += ["## Depth precision", "",
                  "| far/near | distinct levels float64 / float32 / 24-bit (of pixels) | "
                  "z-fighting share engine / float32 / 24-bit |", "|---|---|---|"]
        for r in dp:
            lv, zf = r["distinct_levels"], r["zfight_share"]
            lines.append(f"| {r['near_far_ratio']:.0e} | {lv['float64']} / {lv['float32']} / "
                         f"{lv['24-bit']} ({r['slant_pixels']}) | {_f(zf['engine'], 3)} / "
                         f"{_f(zf['float32'], 3)} / {_f(zf['24-bit'], 3)} |")
        lines.append("")
    sw = result.get("sweep")
    if sw:
        lines += ["## Sweep (sphere, one point light, Phong v·r specular)", "",
                  "err = mean |error| vs the true sphere (anti-aliased, all covered pixels); "
                  "interior = fully covered pixels vs the truth at the same samples; levels of "
                  "255.", "",
                  "| renderer | mode | triangles | size | precision | ss | median ms | err | "
                  "interior mean / max | highlight max | f32 vs f64 max |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in sw["engine"] + sw["pyvista"]:
            lines.append(f"| {r['renderer']} | {r['mode']} | {r['triangles']} | {r['size']} | "
                         f"{r['precision']} | {r['ss']} | {_f(r['ms'])} | {_f(r['err'], 2)} | "
                         f"{_f(r['interior_mean'], 2)} / {r['interior_max']} | "
                         f"{r['highlight_max'] if r['highlight_max'] is not None else '–'} | "
                         f"{r.get('f32_vs_f64_max', '–')} |")
        lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
def _meta(preset, command):
    def run(*cmd):
        try:
            return subprocess.run(cmd, capture_output=True, text=True, timeout=10).stdout.strip()
        except Exception:
            return None
    meta = {"preset": preset, "command": command,
            "date": run("date") or _dt.datetime.now().isoformat(),
            "cores": int(run("nproc") or os.cpu_count() or 0),
            "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
            "python": platform.python_version(), "numpy": np.__version__,
            "git": run("git", "rev-parse", "--short", "HEAD"),
            "load_before": [round(x, 2) for x in os.getloadavg()]}
    try:
        import vtk
        meta["vtk"] = vtk.vtkVersion.GetVTKVersion()
    except Exception:
        pass
    return meta


def run_bench(preset="quick", parts=PARTS, out_dir="docs/benchmarks", specular="phong",
              reference=True, plots=True, progress=True, command=None, log=None):
    """Run the benchmark; write JSON, Markdown and plots into ``out_dir``; return the result."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}: choose one of {', '.join(PRESETS)}")
    cfg = dict(PRESETS[preset])
    cfg["reference"] = cfg["reference"] and reference
    log = log or (lambda msg: print(f"bench: {msg}", file=sys.stderr))
    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    result = {"meta": _meta(preset, command or f"explorer bench --{preset}"),
              "config": {k: v for k, v in cfg.items()}, "specular": specular}
    for part in parts:
        if part not in PARTS:
            raise ValueError(f"unknown part {part!r}: choose from {', '.join(PARTS)}")
    if "sweep" in parts:
        eng, ref, truth_ms = _sweep(cfg, specular, progress, log)
        result["sweep"] = {"engine": eng, "pyvista": ref, "truth_ms": truth_ms}
    if "headline" in parts:
        log("headline figures ...")
        result["headline"] = _headline(cfg, specular, log, use_pyvista=reference)
    if "scaling" in parts:
        rows, fits = _scaling(cfg, specular, progress, log, use_pyvista=reference)
        result["scaling"] = {"rows": rows, "fits": fits}
    if "skips" in parts:
        result["skips"] = _skips(cfg, specular, progress, log)
    if "depth" in parts:
        log("depth precision ...")
        result["depth"] = _depth_precision(cfg, log)
    if "backends" in parts:
        result["backends"] = compare_backends(preset, sphere_scene, PyVistaFrame if reference
                                              else None, specular, log)
    result["meta"]["wall_s"] = time.perf_counter() - t0
    result["meta"]["load_after"] = [round(x, 2) for x in os.getloadavg()]
    files = []
    if plots:
        files += plot_all(result, out_dir, preset)
    result["meta"]["files"] = files + [str(out_dir / f"bench-{preset}.json"),
                                       str(out_dir / f"bench-{preset}.md")]
    (out_dir / f"bench-{preset}.json").write_text(json.dumps(result, indent=1, default=_jsonable))
    (out_dir / f"bench-{preset}.md").write_text(markdown(result))
    return result


def _jsonable(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (tuple, set)):
        return list(x)
    return str(x)


def cmd_bench(args) -> int:
    preset = args.preset
    parts = tuple(p.strip() for p in args.parts.split(",")) if args.parts else PARTS
    command = "explorer " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["bench"] else \
        f"explorer bench --{preset}"
    res = run_bench(preset, parts, args.out, specular=args.specular,
                    reference=not args.no_reference, plots=not args.no_plots,
                    progress=not args.no_progress, command=command)
    print(markdown(res).split("## Sweep")[0])
    print("wrote " + ", ".join(res["meta"]["files"]))
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="benchmark: time and error sweep, headline figures, "
                                            "scaling, price of skips, depth precision")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", dest="preset", action="store_const", const="quick",
                   help="CI-sized preset (default)")
    g.add_argument("--full", dest="preset", action="store_const", const="full",
                   help="the whole sweep (long)")
    g.add_argument("--smoke", dest="preset", action="store_const", const="smoke",
                   help="tiny preset that checks the machinery in seconds")
    p.set_defaults(preset="quick", func=cmd_bench)
    p.add_argument("--parts", help=f"comma-separated subset of {','.join(PARTS)}")
    p.add_argument("--out", default="docs/benchmarks", help="output directory")
    p.add_argument("--specular", choices=("phong", "blinn"), default="phong",
                   help="specular model of engine and truth (phong = VTK's)")
    p.add_argument("--no-reference", action="store_true", help="skip PyVista")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
