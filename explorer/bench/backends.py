"""``explorer bench --parts backends``: the engine's two fast paths side by side, against PyVista.

The NumPy fast path (``pipeline/fast``) and the compiled one (``pipeline/fast/compiled``,
numba) draw the same pixels bit for bit; this measures what each costs, in one run, interleaved
round-robin with a PyVista frame of the same scene (mesh uploaded once, ``render()`` +
``screenshot()``, as in the headline part) so that the same-run ratios are comparable:

- ``frames``: the headline frame (a ~100k-triangle UV sphere, 512 x 512, one point light, full
  Phong, ``conventions="vtk"``, ``render`` + ``rgb8()``), each backend in float32 and float64;
- ``big``: a ~1M-triangle sphere at 1024 x 768, float32;
- ``material``: the material-only update (a new k_s, the stage cache re-running shading only)
  including the colour image (``frame.color``), each backend, against the PyVista frame;
- ``threads``: the compiled rasterize + depth + interpolation stages in one thread against
  two (bands of rows, halves of the pixels; the kernels release the GIL), interleaved — the
  A/B behind ``render(..., threads=)``'s default of one (two win only on an idle machine);
- ``first_frame``: a fresh Python process rendering the headline frame, with the kernels'
  disk cache empty (what the first user meets without ``sh scripts/setup.sh``'s warm-up:
  numba compiles the kernels) and warm (after it, or any earlier run): the first ``render``
  call's time (numba's import and the kernels' compile or load included) and the process's.

Called by ``explorer.bench`` (``run_bench``, which hands it its scene and PyVista frame);
``markdown`` writes its section of the report.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from pipeline import render

from .timing import interleaved

BACKENDS = ("numpy", "compiled")
#: Per preset of ``explorer bench``: the scenes' tessellations and sizes, the repeats.
PRESETS = {
    "smoke": dict(tess=8, size=(64, 64), big_tess=8, big_size=(64, 48), repeats=2,
                  big_repeats=1, cold=False),
    "quick": dict(tess=112, size=(512, 512), big_tess=354, big_size=(1024, 768), repeats=15,
                  big_repeats=9, cold=True),
    "full": dict(tess=112, size=(512, 512), big_tess=354, big_size=(1024, 768), repeats=31,
                 big_repeats=9, cold=True),
}
#: The targets of the compiled backend's issue, as same-run ratios to the PyVista frame.
TARGETS = {"frame": 0.5, "big": 0.8, "material": 0.05, "first_cold_s": 6.0,
           "first_warm_s": 0.3}


def _pyvista(make, scene, cam, size, log):
    """``make(scene, cam, size)``: the PyVista frame of ``explorer.bench``; None if it cannot
    be made or is not wanted (then no ratios)."""
    if make is None:
        return None
    try:
        return make(scene, cam, size)
    except Exception as exc:  # noqa: BLE001 — a benchmark without the reference still runs
        log(f"backends: PyVista unavailable: {exc}")
        return None


def _frame_fn(scene, cam, size, specular, backend, precision, threads=1):
    def frame():
        return render(scene, cam, "phong", size, cache=False, conventions="vtk",
                      specular=specular, precision=precision, backend=backend,
                      threads=threads).rgb8()
    return frame


def _ratios(ms: dict, peer: str = "pyvista") -> dict:
    """Every configuration's median over the peer's, and compiled over numpy."""
    out = {}
    if peer in ms:
        out.update({f"{k} / {peer}": v / ms[peer] for k, v in ms.items() if k != peer})
    for k, v in ms.items():
        if k.startswith("compiled"):
            base = "numpy" + k[len("compiled"):]
            if base in ms:
                out[f"{k} / {base}"] = v / ms[base]
    return out


def frames(scene, cam, size, specular, repeats, precisions, log, pyvista=None) -> dict:
    """Full frames of each backend (and precision; the compiled one also in two threads,
    ``render(..., threads=2)``, as PyVista's llvmpipe uses both cores) and PyVista's
    (``pyvista``: see ``_pyvista``), interleaved."""
    fns = {f"{b} {p}": _frame_fn(scene, cam, size, specular, b, p)
           for b in BACKENDS for p in precisions}
    fns.update({f"compiled 2 threads {p}": _frame_fn(scene, cam, size, specular, "compiled", p, 2)
                for p in precisions})
    pv = _pyvista(pyvista, scene, cam, size, log)
    if pv is not None:
        fns["pyvista"] = pv.frame
    t = interleaved(fns, repeats)
    if pv is not None:
        pv.close()
    ms = {k: v[0] for k, v in t.items()}
    stages = {}
    for b in BACKENDS:
        f = render(scene, cam, "phong", size, cache=False, conventions="vtk", specular=specular,
                   precision=precisions[0], backend=b)
        stages[b] = {r.name: round(r.ms, 2) for r in f.stages}
    return {"triangles": sum(len(m.faces) for m in scene.meshes),
            "size": f"{size[0]}x{size[1]}", "ms": ms, "ms_all": {k: v[1] for k, v in t.items()},
            "ratios": _ratios(ms), "stages_ms": stages}


def material(scene, cam, size, specular, repeats, log, pyvista=None) -> dict:
    """The material-only update, ``frame.color`` included, per backend (float32), interleaved
    with the PyVista frame. Every update is a k_s not seen before (the stage cache keeps two)."""
    mat0 = scene.meshes[0].material
    step = {"i": 0}

    def update(backend):
        def fn():
            step["i"] += 1
            scene.meshes[0].material = replace(mat0, ks=0.2 + 1e-5 * step["i"])
            f = render(scene, cam, "phong", size, conventions="vtk", specular=specular,
                       precision="float32", backend=backend)
            return f.color
        return fn

    fns = {b: update(b) for b in BACKENDS}
    pv = _pyvista(pyvista, scene, cam, size, log)
    if pv is not None:
        fns["pyvista"] = pv.frame
    t = interleaved(fns, repeats, warmup=2)
    if pv is not None:
        pv.close()
    scene.meshes[0].material = mat0
    ms = {k: v[0] for k, v in t.items()}
    return {"ms": ms, "ms_all": {k: v[1] for k, v in t.items()}, "ratios": _ratios(ms)}


def threads(scene, cam, size, repeats) -> dict:
    """The compiled stages 4, 5 and the interpolation, one thread against two, interleaved,
    on one frame's own vertex, clip and projection outputs (float32)."""
    from pipeline.fast.compiled import load

    mods = load()
    if mods is None:
        return {}
    f = render(scene, cam, "phong", size, cache=False, precision="float32",
               conventions="vtk", backend="compiled")
    args = (f.vertex_out, f.clip_out, f.projected, size, "bottom-left", True, False, True)
    raster, interp = mods["raster"], mods["interpolate"]
    import numpy as np

    origin = np.asarray(cam.eye, dtype=np.float64)

    def run(n):
        def fn():
            out = raster.rasterize_and_resolve(*args, threads=n)
            interp.interpolate(out, f.vertex_out, f.projected, size, np.float32, False,
                               origin, threads=n)
        return fn

    t = interleaved({"1 thread": run(1), "2 threads": run(2)}, repeats, warmup=2)
    ms = {k: v[0] for k, v in t.items()}
    return {"ms": ms, "ms_all": {k: v[1] for k, v in t.items()},
            "ratio": ms["2 threads"] / ms["1 thread"]}


FIRST_FRAME = r"""
import json, sys, time
t0 = time.perf_counter()
from explorer.bench.scene import sphere_scene
from pipeline import render
t1 = time.perf_counter()
scene, cam = sphere_scene(int(sys.argv[1]))
size = tuple(int(s) for s in sys.argv[2].split("x"))
times = []
for _ in range(2):
    t = time.perf_counter()
    f = render(scene, cam, "phong", size, cache=False, conventions="vtk", precision="float32",
               backend=sys.argv[3])
    f.rgb8()
    times.append(time.perf_counter() - t)
print(json.dumps({"import_s": t1 - t0, "first_s": times[0], "second_s": times[1],
                  "backend": f.stage("rasterize").backend}))
"""


def first_frame(tess, size, cold=True) -> dict:
    """Fresh processes rendering the headline frame: compiled with an empty kernel cache,
    then with the cache it left (warm), and NumPy's for comparison. Per run: the first and
    second ``render`` call (s), the imports before, the process's wall time."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        runs = (["compiled cold"] if cold else []) + ["compiled warm", "numpy"]
        if not cold:      # warm the empty cache first (not measured)
            _process(tess, size, "compiled", cache)
        for name in runs:
            out[name] = _process(tess, size, name.split()[0], cache)
    out["cache_dir"] = "a new empty folder (NUMBA_CACHE_DIR), kept between the runs"
    return out


def _process(tess, size, backend, cache) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    env.pop("PIPELINE_BACKEND", None)
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, "-c", FIRST_FRAME, str(tess), f"{size[0]}x{size[1]}",
                          backend], capture_output=True, text=True, env=env,
                         cwd=Path(__file__).resolve().parents[2], timeout=600)
    wall = time.perf_counter() - t0
    if run.returncode:
        return {"error": run.stderr[-2000:]}
    return dict(json.loads(run.stdout.strip().splitlines()[-1]), process_s=wall)


def compare_backends(preset, sphere_scene, pyvista=None, specular="phong", log=None) -> dict:
    """The whole part (see the module docstring) for a preset of ``explorer bench``:
    ``sphere_scene(tessellation) -> (scene, camera)`` and ``pyvista(scene, camera, size)``
    (the PyVista frame; None: without the reference) are ``explorer.bench``'s."""
    log = log or (lambda msg: print(f"bench: {msg}", file=sys.stderr))
    cfg = PRESETS[preset]
    scene, cam = sphere_scene(cfg["tess"])
    size, big_size = tuple(cfg["size"]), tuple(cfg["big_size"])
    log("backends: frames ...")
    res = {"frames": frames(scene, cam, size, specular, cfg["repeats"],
                            ("float32", "float64"), log, pyvista)}
    log("backends: material-only update ...")
    res["material"] = material(scene, cam, size, specular, cfg["repeats"], log, pyvista)
    log("backends: threads ...")
    res["threads"] = threads(scene, cam, size, cfg["repeats"])
    log("backends: big mesh ...")
    big, big_cam = sphere_scene(cfg["big_tess"])
    res["big"] = frames(big, big_cam, big_size, specular, cfg["big_repeats"], ("float32",),
                        log, pyvista)
    log("backends: first frame in a fresh process ...")
    res["first_frame"] = first_frame(cfg["tess"], size, cold=cfg["cold"])
    res["targets"] = TARGETS
    return res


def _f(x, nd=1):
    return "–" if x is None else f"{x:.{nd}f}"


def markdown(res) -> list[str]:
    """The report's section (lines of Markdown)."""
    if not res:
        return []
    fr, big, mt, th, ff = (res.get(k, {}) for k in ("frames", "big", "material", "threads",
                                                    "first_frame"))
    lines = ["## Backends: NumPy and compiled (the same pixels)", "",
             f"Full Phong frame, {fr['triangles']} triangles, {fr['size']}, conventions=vtk, "
             f"`render` + `rgb8()`; {big.get('triangles', '–')} triangles at "
             f"{big.get('size', '–')}; material-only update with `frame.color`; medians of "
             "interleaved rounds with the PyVista frame (mesh uploaded).", "",
             "| measurement | median ms | / PyVista | compiled / numpy | target |",
             "|---|---|---|---|---|"]

    def rows(block, label, target):
        ms, r = block.get("ms", {}), block.get("ratios", {})
        for k, v in ms.items():
            if k == "pyvista":
                continue
            other = r.get(f"{k} / numpy" + k[len("compiled"):]) if k.startswith("compiled") \
                else None
            goal = f"<= {target}" if k.startswith("compiled") else ""
            lines.append(f"| {label} {k} | {_f(v)} | {_f(r.get(f'{k} / pyvista'), 3)} | "
                         f"{_f(other, 2)} | {goal} |")
        if "pyvista" in ms:
            lines.append(f"| {label} PyVista | {_f(ms['pyvista'])} | 1 | | |")

    rows(fr, "frame", TARGETS["frame"])
    rows(big, "big frame", TARGETS["big"])
    rows(mt, "material update", TARGETS["material"])
    lines.append("")
    if th:
        lines += [f"Threads (compiled rasterize + depth + interpolation, float32): one thread "
                  f"{_f(th['ms']['1 thread'])} ms, two {_f(th['ms']['2 threads'])} ms "
                  f"(ratio {_f(th['ratio'], 2)}).", ""]
    if ff:
        lines += ["| fresh process | first `render` (s) | second (s) | imports (s) | "
                  "process (s) |", "|---|---|---|---|---|"]
        for k, v in ff.items():
            if isinstance(v, dict) and "first_s" in v:
                lines.append(f"| {k} | {_f(v['first_s'], 2)} | {_f(v['second_s'], 3)} | "
                             f"{_f(v['import_s'], 2)} | {_f(v['process_s'], 2)} |")
            elif isinstance(v, dict):
                lines.append(f"| {k} | failed: {v['error'].strip().splitlines()[-1]} | | | |")
        lines.append("")
    st = fr.get("stages_ms", {})
    for b, s in st.items():
        lines.append(f"Stages of one {b} frame (ms): "
                     + ", ".join(f"{k} {v}" for k, v in s.items()))
    return lines + [""]
