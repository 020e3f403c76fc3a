"""The Markdown report of ``explorer bench`` (``bench-<preset>.md``)."""
from __future__ import annotations

import math

from .backends import markdown as backends_markdown


def _f(x, nd=1):
    if x is None:
        return "–"
    if isinstance(x, float) and (math.isnan(x) or math.isinf(x)):
        return "–"
    return f"{x:.{nd}f}"


def markdown(result) -> str:
    """The report of one run: its machine and load, then a section per part it ran."""
    meta = result["meta"]
    lines = [f"# Benchmark results: `{meta['command']}`", "",
             f"- date: {meta['date']}", f"- cores: {meta['cores']} (`nproc`); {meta['machine']}",
             f"- python {meta['python']}, numpy {meta['numpy']}, vtk {meta.get('vtk', '–')}",
             f"- git: {meta.get('git', '–')}", f"- wall time of the run: {meta['wall_s']:.0f} s",
             f"- load average (1, 5, 15 min) before / after the run: "
             f"{meta.get('load_before', '–')} / {meta.get('load_after', '–')}",
             "- the machine is shared and noisy (other jobs were running): compare the ratios "
             "measured in the same run, not lone absolute times; every repeat is in the JSON.", ""]
    for key, section in (("headline", _headline), ("scaling", _scaling), ("skips", _skips)):
        if result.get(key):
            lines += section(result[key])
    lines += backends_markdown(result.get("backends"))
    for key, section in (("depth", _depth), ("sweep", _sweep)):
        if result.get(key):
            lines += section(result[key])
    return "\n".join(lines)


def _headline(h) -> list[str]:
    """The headline figures: full frames, ratios, updates, the big mesh."""
    lines = ["## Headline (engine issue)", "",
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
    return lines


def _scaling(sc) -> list[str]:
    """Time against triangles and pixels, with the fits."""
    lines = ["## Scaling", "", "| renderer | axis | triangles | size | median ms |",
             "|---|---|---|---|---|"]
    lines += [f"| {r['renderer']} | {r['axis']} | {r['triangles']} | {r['size']} | "
              f"{_f(r['ms'])} |" for r in sc["rows"]]
    lines += ["", "| fit | log-log slope | marginal cost |", "|---|---|---|"]
    lines += [f"| {k} | {_f(v['loglog_slope'], 2)} | {_f(v['marginal_ns_per_unit'], 0)} ns "
              f"per {'triangle' if 'triangles' in k else 'pixel'} |"
              for k, v in sc["fits"].items()]
    lines.append("")
    return lines


def _skips(sk) -> list[str]:
    """The price of every skip, one row per scene."""
    lines = ["## The price of every skip (phong, float32, ms; saved = median of the paired "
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
    return lines


def _depth(dp) -> list[str]:
    """Depth levels and z-fighting against far / near."""
    lines = ["## Depth precision", "",
             "| far/near | distinct levels float64 / float32 / 24-bit (of pixels) | "
             "z-fighting share engine / float32 / 24-bit |", "|---|---|---|"]
    for r in dp:
        lv, zf = r["distinct_levels"], r["zfight_share"]
        lines.append(f"| {r['near_far_ratio']:.0e} | {lv['float64']} / {lv['float32']} / "
                     f"{lv['24-bit']} ({r['slant_pixels']}) | {_f(zf['engine'], 3)} / "
                     f"{_f(zf['float32'], 3)} / {_f(zf['24-bit'], 3)} |")
    lines.append("")
    return lines


def _sweep(sw) -> list[str]:
    """Every configuration of the sweep, engine and PyVista."""
    lines = ["## Sweep (sphere, one point light, Phong v·r specular)", "",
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
    return lines
