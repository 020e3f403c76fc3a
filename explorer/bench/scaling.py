"""``explorer bench`` part ``scaling``: time against triangles and against pixels, engine and
PyVista, with log-log fits."""
from __future__ import annotations

import numpy as np

from pipeline import render

from .scene import PyVistaFrame, sphere_scene
from .timing import interleaved, progress_bar

def scaling(cfg, specular, progress, log, use_pyvista=True):
    sc = cfg["scaling"]
    size = tuple(sc["size"])
    rows = []
    bar = progress_bar(len(sc["tess"]) + len(sc["sizes"]), "scaling", progress)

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
