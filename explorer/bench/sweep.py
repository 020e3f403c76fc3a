"""``explorer bench`` part ``sweep``: mode x tessellation x image size x precision x
supersampling on the benchmark's sphere, each configuration timed and compared with the
analytic truth (``explorer.reference.analytic``), the PyVista reference timed and compared the
same way (see ``explorer.bench.run`` for what the errors mean)."""
from __future__ import annotations

import math

import numpy as np

from pipeline import render

from explorer.metrics import compare_images, to_levels
from explorer.reference.analytic import box_filter, true_sphere

from .scene import sphere_scene
from .timing import interleaved, median_ms, progress_bar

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


def sweep(cfg, specular, progress, log):
    modes, tess, sizes = cfg["modes"], cfg["tessellations"], cfg["sizes"]
    precs, sss = cfg["precisions"], cfg["ss"]
    total = len(sizes) * len(tess) * len(modes) * len(sss) + (
        len(sizes) * len(tess) * len(modes) if cfg["reference"] else 0)
    bar = progress_bar(total, "sweep", progress)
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
