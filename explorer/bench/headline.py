"""``explorer bench`` part ``headline``: the engine's figures on a ~100k-triangle sphere at
512x512 against PyVista's frame, the shading-only updates against the engine's own full frame,
and a ~1M-triangle sphere's time and working set."""
from __future__ import annotations

import tracemalloc
from dataclasses import replace

from pipeline import PointLight, render

from explorer.metrics import compare_images

from .scene import PyVistaFrame, sphere_scene
from .timing import interleaved, median_ms

def headline(cfg, specular, log, use_pyvista=True):
    """The part's results: full frames of engine and PyVista (``ms``, ``ratios``, the same-image
    check, ``stages_ms``), the shading-only updates (``update``) and the big mesh (``big``)."""
    hc = cfg["headline"]
    size, reps = tuple(hc["size"]), hc["repeats"]
    scene, cam = sphere_scene(hc["tess"])
    ntri = len(scene.meshes[0].faces)
    out = {"triangles": ntri, "size": f"{size[0]}x{size[1]}", "light": "one point light",
           "mode": "phong", "specular": specular, "conventions": "vtk (same image as PyVista)"}
    full = _full_frames(out, scene, cam, size, reps, specular, log, use_pyvista)
    out["update"] = _updates(full, scene.meshes[0].material, cam, hc["tess"], size, reps,
                             specular)
    out["big"] = _big_mesh(hc, reps, specular)
    return out


def _full_frames(out, scene, cam, size, reps, specular, log, use_pyvista):
    """Engine (culling off and on, float32 and float64) and PyVista frames, interleaved, into
    ``out``; returns the engine's frame function (culling off, float32)."""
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
    return fns["engine cull=False float32"]


def _updates(full, mat0, cam, tess, size, reps, specular) -> dict:
    """Shading-only updates vs the engine's own full frame ``full`` (float32, culling off),
    interleaved. Every update is a value not seen before (the stage cache keeps the last two
    keys: an A/B alternation would find both cached and time nothing)."""
    state = {"i": 0}
    upd_scene, _ = sphere_scene(tess)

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

    t = interleaved({"full": full, "material": material_update, "light": light_update}, reps, 1)
    fm = material_update()
    return {
        "full_ms": t["full"][0], "material_ms": t["material"][0], "light_ms": t["light"][0],
        "material_ratio": t["material"][0] / t["full"][0],
        "light_ratio": t["light"][0] / t["full"][0],
        "ms_all": {k: v[1] for k, v in t.items()},
        "material_update_stages": {r.name: (r.skipped and "skipped") or round(r.ms, 2)
                                   for r in fm.stages}}


def _big_mesh(hc, reps, specular) -> dict:
    """~1M triangles at 1024x768: time and working set."""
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
    return {"triangles": nbig, "size": f"{bsize[0]}x{bsize[1]}", "ms": ms,
                  "ms_all": all_ms, "peak_mb": peak / 2**20, "frame_kept_mb": kept / 2**20,
                  "scene_mb": sum(a.nbytes for a in (big_scene.meshes[0].vertices,
                                                     big_scene.meshes[0].faces,
                                                     big_scene.meshes[0].vertex_normals)) / 2**20}
