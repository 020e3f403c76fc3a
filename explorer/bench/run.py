"""``explorer bench``: how fast the engine is, how accurate, and what each skip is worth.

    explorer bench --quick            # CI-sized (a few minutes on 2 cores)
    explorer bench --full             # the whole sweep (much longer)
    explorer bench --smoke            # seconds: checks the machinery (used by the tests)

Parts (``--parts``, default all):

- ``sweep``: mode (flat, gouraud, phong) x tessellation x image size x precision (float32,
  float64) x supersampling (k x k) on a UV sphere lit by one point light. Each configuration is
  timed (median of ``repeats`` full frames, ``cache=False``, after ``warmup`` frames) and compared
  with the ANALYTIC ground truth (``explorer.reference.analytic``: a true sphere, ray-cast,
  shaded exactly with the same lights, material and specular model). The PyVista reference of
  the same scene (``explorer.reference.reference_render``) is timed in the same run and compared
  the same way.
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
  pixels (see ``explorer.bench.skips`` for how each counterfactual is obtained).
- ``depth``: depth precision as near/far grows: distinct depth levels on a slanted plane and the
  z-fighting share of two nearly coincident planes, with the engine's depth (float64, packed
  > 40-bit keys) and with float32 and 24-bit depth buffers (the engine's depths rounded).
- ``backends``: the NumPy and the compiled fast path side by side (``explorer.bench.backends``).

Supersampling: the engine has no supersampling option, so the benchmark renders at k x k the size
and box-filters the colour down (``explorer.reference.analytic.box_filter``); the analytic truth
is sampled on the same k x k grid. The headline "error" of a configuration (``err``) is the mean
absolute error in 8-bit levels over every pixel either image covers, against the truth
box-filtered from 6 x 6 samples per pixel (an anti-aliased ideal), so that silhouette aliasing
counts and supersampling can reduce it. ``interior_*`` errors compare only pixels fully covered in both, against the truth at
the same sample positions: pure tessellation + interpolation error.

The specular model is Phong's v·r for everything (``--specular``), because that is what VTK runs:
engine, truth and reference then compute the same model. Times are medians; the machine is shared
and noisy, so compare ratios measured in the same run (the JSON keeps every repeat).

Outputs in ``--out`` (default docs/benchmarks): ``bench-<preset>.json`` (everything, with the date,
core count, command and versions), ``bench-<preset>.md`` (tables), and PNG plots
``<preset>-pareto.png``, ``<preset>-convergence.png``, ``<preset>-scaling.png``,
``<preset>-depth.png``.

Each part is a module of ``explorer.bench`` (``sweep``, ``headline``, ``scaling``, ``skips``,
``depth``, ``backends``) on the benchmark's scene (``scene``); ``report`` writes the Markdown,
``plots`` the PNGs, ``cli`` is the subcommand.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from .backends import compare_backends
from .depth import depth_precision
from .headline import headline
from .plots import plot_all
from .report import markdown
from .scaling import scaling
from .scene import PyVistaFrame, sphere_scene
from .skips import skips
from .sweep import sweep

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
        eng, ref, truth_ms = sweep(cfg, specular, progress, log)
        result["sweep"] = {"engine": eng, "pyvista": ref, "truth_ms": truth_ms}
    if "headline" in parts:
        log("headline figures ...")
        result["headline"] = headline(cfg, specular, log, use_pyvista=reference)
    if "scaling" in parts:
        rows, fits = scaling(cfg, specular, progress, log, use_pyvista=reference)
        result["scaling"] = {"rows": rows, "fits": fits}
    if "skips" in parts:
        result["skips"] = skips(cfg, specular, progress, log)
    if "depth" in parts:
        log("depth precision ...")
        result["depth"] = depth_precision(cfg, log)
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
