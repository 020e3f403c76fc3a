"""``explorer bench`` part ``skips``: the price of every skip on catalog scenes — the stage cache
on material and on light changes, zero-term skipping, back-face culling, hierarchical z,
off-screen rejection, shading only visible pixels — each measured against its counterfactual
(how each is obtained: ``skips``)."""
from __future__ import annotations

import statistics
from dataclasses import replace

import numpy as np

from pipeline import Camera, DirectionalLight, render

from .timing import interleaved, progress_bar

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


def skips(cfg, specular, progress, log):
    """One row per catalog scene of the preset (phong, float32): each skip's time with it and
    without it (``_saved``), the counts that explain it."""
    from explorer.scenes import build_scene

    sk = cfg["skips"]
    size, reps = tuple(sk["size"]), sk["repeats"]
    rows = []
    bar = progress_bar(len(sk["scenes"]), "skips", progress)
    for name in sk["scenes"]:
        bar.set_postfix_str(name)
        try:
            scene, cam = build_scene(name)
        except Exception as exc:
            log(f"skips: scene {name} unavailable: {exc}")
            bar.update()
            continue
        rows.append(_scene_row(name, scene, cam, size, reps, specular))
        bar.update()
    bar.close()
    return rows


def _scene_row(name, scene, cam, size, reps, specular) -> dict:
    opts = dict(specular=specular, precision="float32")
    nf = sum(len(m.faces) for m in scene.meshes)
    r = {"scene": name, "triangles": nf, "size": f"{size[0]}x{size[1]}"}
    full = lambda s=scene, c=cam, **kw: render(s, c, "phong", size, cache=False,  # noqa
                                               **(opts | kw))
    mats, lights = [m.material for m in scene.meshes], list(scene.lights)
    r.update(_stage_cache(scene, cam, size, reps, opts, full, mats, lights))
    r.update(_zero_terms(scene, reps, full, mats, lights))
    r.update(_culling(reps, full))
    r.update(_offscreen(scene, cam, size, reps, opts))
    r["deferred_shading"] = _deferred(full())
    return r


def _stage_cache(scene, cam, size, reps, opts, full, mats, lights) -> dict:
    """1. the stage cache: material change and light change vs a full frame (each update a
    value not seen before: the cache keeps the last two keys)."""
    st = {"i": 0}

    def mat_update():
        st["i"] += 1
        for m, mat in zip(scene.meshes, mats):
            m.material = replace(mat, ks=mat.ks * 0.5 + 1e-4 * st["i"])
        return render(scene, cam, "phong", size, **opts)

    def light_update():
        st["i"] += 1
        scene.lights[:] = [DirectionalLight(direction=(-1.0, -1.0, -1.0 - 1e-4 * st["i"]))]
        return render(scene, cam, "phong", size, **opts)

    t = interleaved({"full": full, "mat": mat_update, "light": light_update}, reps, 1)
    r = {"full_ms": t["full"][0], "cache_material": _saved(t, "mat", "full"),
         "cache_light": _saved(t, "light", "full")}
    scene.lights[:] = lights
    for m, mat in zip(scene.meshes, mats):
        m.material = mat
    return r


def _zero_terms(scene, reps, full, mats, lights) -> dict:
    """2. zero-term skipping: k_s = 0 (specular skipped) vs k_s = 1e-12 (computed, the same
    image to the last bit of 8); a second light of intensity 0 vs 1e-12."""
    def with_ks(ks):
        def f():
            for m, mat in zip(scene.meshes, mats):
                m.material = replace(mat, ks=ks)
            return full()
        return f

    extra0 = DirectionalLight(direction=(-1.0, 0.5, -1.0), intensity=0.0)
    extra_tiny = DirectionalLight(direction=(-1.0, 0.5, -1.0), intensity=1e-12)

    def with_extra(light):
        def f():
            scene.lights[:] = lights + [light]
            return full()
        return f

    t = interleaved({"ks0": with_ks(0.0), "ks_tiny": with_ks(1e-12)}, reps, 1)
    r = {"zero_specular": _saved(t, "ks0", "ks_tiny")}
    for m, mat in zip(scene.meshes, mats):
        m.material = mat
    t = interleaved({"l0": with_extra(extra0), "l_tiny": with_extra(extra_tiny)}, reps, 1)
    r["zero_light"] = _saved(t, "l0", "l_tiny")
    scene.lights[:] = lights
    return r


def _culling(reps, full) -> dict:
    """3. back-face culling (on vs off; the image of a closed mesh is unchanged), and
    hierarchical z (on vs off, rasterize + depth; exact: the same frame either way)."""
    t = interleaved({"cull": lambda: full(cull_backfaces=True), "nocull": full}, reps, 1)
    a, b = full(cull_backfaces=True), full()
    r = {"backface_culling": _saved(
        t, "cull", "nocull", culled=a.stage("rasterize").counts.get("culled", 0),
        pixels_changed=int((a.rgb8() != b.rgb8()).any(axis=2).sum()))}
    f = full()
    t = interleaved({"hz": _raster_stage(f), "no_hz": _raster_stage(f, hierarchical_z=False)},
                    reps, 1)
    r["hierarchical_z"] = _saved(
        t, "hz", "no_hz", rejected=full(backend="numpy").stage("rasterize").counts.get(
            "hidden_z_rejected", 0))
    return r


def _offscreen(scene, cam, size, reps, opts) -> dict:
    """4. off-screen rejection: zoomed-in camera (fov 8 deg: most faces off-screen), frustum
    rejection on vs off (then only the rasterizer's bounding-box test rejects them)."""
    zoom = Camera.look_at(cam.eye, cam.target, cam.up, fov=8.0, near=cam.near, far=cam.far)
    zf = lambda: render(scene, zoom, "phong", size, cache=False, **opts)  # noqa

    fr = zf()
    t = interleaved({"on": _raster_stage(fr),
                     "off": _raster_stage(fr, _without_frustum_rejection(fr))}, reps, 1)
    return {"offscreen_rejection": _saved(
        t, "on", "off", rejected=fr.stage("clip").counts.get("offscreen", 0),
        camera="fov 8 deg (zoomed in)")}


def _deferred(f) -> dict:
    """5. shading only visible pixels (deferred): the counterfactual (shading every fragment,
    forward shading) is estimated from the frame ``f``: per-pixel cost of interpolate +
    lighting + shade, times the fragments that lost the depth test."""
    frags = int(f.coverage.sum())   # every fragment, hierarchical-z rejected ones included
    vis = f.stage("interpolate").counts.get("visible_pixels", 0)
    per_px = sum(f.stage(s).ms for s in ("interpolate", "lighting", "shade")) / max(vis, 1)
    return {"with_ms": f_ms(f), "fragments": frags, "visible_pixels": vis,
            "saved_ms": per_px * max(frags - vis, 0),
            "without_ms": f_ms(f) + per_px * max(frags - vis, 0),
            "estimated": True}


def f_ms(frame) -> float:
    """Sum of a frame's stage times (ms)."""
    return float(sum(r.ms for r in frame.stages))
