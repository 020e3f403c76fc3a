"""Engine (``conventions="vtk"``) against the PyVista/VTK reference over the scene catalog, timed.

``timed_pair(scene, cam, mode, size)`` -> (engine ms, reference ms): medians over ``repeats``
interleaved runs of ``pipeline.render(..., conventions="vtk", cache=False)`` (the whole pipeline
every time: no stage is reused) and ``explorer.reference.reference_render`` (scene upload, render,
colour and depth read-back) in the same process. ``timed_results`` also returns the last frame and
reference result.

``run_agreement(...)`` compares every case of ``cases(...)`` (catalog scene x camera x light setup x
mode) and returns one ``CaseResult`` per case; ``markdown(results, ...)`` is the table that
``explorer agreement --out`` writes (docs/reference.md holds a committed run).

Bounds (issue 3, as in tests/test_agreement.py): on pixels covered in both images, colour max error
<= 1 level of 255; coverage mismatches <= 0.01 % of the pixels covered in either; depth max
|diff| <= 1e-4 and median <= 1e-6 (window-depth units).
"""
from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass

import numpy as np

from pipeline import Camera, DirectionalLight, PointLight, render

from explorer.metrics import compare_depth, compare_images
from explorer.scenes import build_scene

#: Issue 3's agreement bounds.
COVERAGE_SHARE = 1e-4   # 0.01 % of the pixels covered in either image
COLOUR_LEVELS = 1
DEPTH_MAX = 1e-4
DEPTH_MEDIAN = 1e-6

#: The catalog scenes of the report (quad and icosphere are covered by the others).
CATALOG = ("sphere", "cube", "cube-60", "torus", "overlap", "ant", "airplane", "nut")
REPORT_MODES = ("phong", "flat", "gouraud")


# -- light setups and cameras ---------------------------------------------------------------
def light_setup(name: str) -> list:
    """``directional``: one white key light from the upper left front; ``point``: one attenuated
    white point light; ``mixed``: four coloured lights (two directional, two point)."""
    if name == "directional":
        return [DirectionalLight(direction=(1.0, -1.0, -1.0))]
    if name == "point":
        return [PointLight(position=(2.0, 2.5, 3.0), intensity=1.3, attenuation=(1.0, 0.05, 0.01))]
    if name == "mixed":
        return [DirectionalLight((-0.5, -0.3, -1.0), (1.0, 0.85, 0.7), 0.7),
                PointLight((-2.0, 1.5, 2.5), (0.4, 0.6, 1.0), 0.9, (1.0, 0.1, 0.02)),
                PointLight((2.0, -1.0, 2.0), (1.0, 0.4, 0.4), 0.6),
                DirectionalLight((0.3, 0.8, -0.4), (0.5, 1.0, 0.5), 0.3)]
    raise ValueError(f"unknown light setup {name!r}: choose one of {', '.join(LIGHT_SETUPS)}")


LIGHT_SETUPS = ("directional", "point", "mixed")
CAMERAS = ("default", "oblique", "ortho", "near-clip")


def camera_variant(cam: Camera, name: str) -> Camera:
    """A variant of the scene's own camera (which looks at ``cam.target``):

    - ``default``: the catalog camera;
    - ``oblique``: the eye swung 55 deg about the vertical axis and raised 25 deg, fov 35;
    - ``ortho``: orthographic from the default eye, framing the same height at the target;
    - ``near-clip``: the eye at 60 % of its distance with the near plane 0.4 units in front of
      the target, so the near plane cuts through the object (homogeneous clipping on both sides).
    """
    eye, target = np.asarray(cam.eye, float), np.asarray(cam.target, float)
    off = eye - target
    dist = float(np.linalg.norm(off))
    if name == "default":
        return cam
    if name == "oblique":
        az, el = math.radians(55.0), math.radians(25.0)
        x, y, z = off
        x, z = x * math.cos(az) + z * math.sin(az), -x * math.sin(az) + z * math.cos(az)
        horiz = math.hypot(x, z)
        r = math.hypot(horiz, y)
        elev = min(math.atan2(y, horiz) + el, math.radians(70.0))
        new = np.array([x / horiz * r * math.cos(elev), r * math.sin(elev),
                        z / horiz * r * math.cos(elev)])
        return Camera.look_at(target + new, target, fov=35.0, near=cam.near, far=cam.far)
    if name == "ortho":
        height = 2.0 * dist * math.tan(math.radians(cam.fov) / 2.0)
        return Camera.orthographic(eye, target, height=height, near=cam.near, far=cam.far)
    if name == "near-clip":
        new_dist = 0.6 * dist
        return Camera.look_at(target + off * 0.6, target, fov=cam.fov,
                              near=new_dist - 0.4, far=cam.far)
    raise ValueError(f"unknown camera {name!r}: choose one of {', '.join(CAMERAS)}")


@dataclass(frozen=True)
class Case:
    scene: str
    camera: str
    lights: str
    mode: str

    @property
    def name(self) -> str:
        return f"{self.scene}/{self.camera}/{self.lights}/{self.mode}"

    def build(self):
        """(Scene, Camera) of this case."""
        scene, cam = build_scene(self.scene, lights=light_setup(self.lights))
        return scene, camera_variant(cam, self.camera)


def cases(scenes=CATALOG, cameras=CAMERAS, lights=LIGHT_SETUPS, modes=REPORT_MODES) -> list[Case]:
    return [Case(s, c, li, m) for s in scenes for c in cameras for li in lights for m in modes]


# -- timing -----------------------------------------------------------------------------------
def timed_results(scene, cam, mode: str, size, repeats: int = 3, **render_kw):
    """Run engine and reference ``repeats`` times each, interleaved, in this process.

    Returns (engine ms median, reference ms median, last Frame, last RefResult, engine ms list,
    reference ms list). The engine runs with ``conventions="vtk"`` and ``cache=False`` unless
    ``render_kw`` says otherwise; ``cull_backfaces`` is passed to both sides."""
    from .render import reference_render

    repeats = max(1, int(repeats))
    kw = {"conventions": "vtk", "cache": False, **render_kw}
    cull = bool(kw.get("cull_backfaces", False))
    e_ms, r_ms = [], []
    frame = ref = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        frame = render(scene, cam, mode=mode, size=size, **kw)
        e_ms.append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        ref = reference_render(scene, cam, mode=mode, size=size, cull_backfaces=cull)
        r_ms.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(e_ms), statistics.median(r_ms), frame, ref, e_ms, r_ms


def timed_pair(scene, cam, mode: str, size, repeats: int = 3, **render_kw) -> tuple[float, float]:
    """(engine ms, reference ms) for one frame of ``scene`` seen by ``cam``: medians over
    ``repeats`` interleaved runs in the same process (see ``timed_results``)."""
    e, r, *_ = timed_results(scene, cam, mode, size, repeats, **render_kw)
    return e, r


# -- the report -------------------------------------------------------------------------------
@dataclass(frozen=True)
class CaseResult:
    case: Case
    size: tuple
    triangles: int
    covered: int             # pixels covered in either image
    coverage_mismatch: int
    coverage_share: float
    colour_max: int
    colour_mean: float
    depth_max: float
    depth_median: float
    engine_ms: float
    reference_ms: float

    @property
    def violations(self) -> list[str]:
        """Which of issue 3's bounds this case breaks (empty: none)."""
        out = []
        if self.coverage_mismatch > COVERAGE_SHARE * self.covered:
            out.append("coverage")
        if self.colour_max > COLOUR_LEVELS:
            out.append("colour")
        if not (self.depth_max <= DEPTH_MAX):  # NaN (nothing compared) counts as a break
            out.append("depth max")
        if not (self.depth_median <= DEPTH_MEDIAN):
            out.append("depth median")
        return out


def run_case(case: Case, size=(256, 256), repeats: int = 3) -> CaseResult:
    scene, cam = case.build()
    e_ms, r_ms, frame, ref, *_ = timed_results(scene, cam, case.mode, size, repeats)
    ecov = frame.depth < 1.0
    m = compare_images(frame.rgb8(), ref.color, ecov, ref.coverage)
    d = compare_depth(frame.depth, ref.depth)
    return CaseResult(case=case, size=tuple(size), triangles=sum(len(x.faces) for x in scene.meshes),
                      covered=m.covered_either, coverage_mismatch=m.coverage_mismatch,
                      coverage_share=m.coverage_mismatch_share, colour_max=m.max_abs,
                      colour_mean=m.mean_abs, depth_max=d.max_abs, depth_median=d.median_abs,
                      engine_ms=e_ms, reference_ms=r_ms)


def run_agreement(case_list=None, size=(256, 256), repeats: int = 3, progress=None):
    """A ``CaseResult`` for each case (default: every case of ``cases()``). ``progress``: called
    with each result as it is done."""
    out = []
    for case in (case_list if case_list is not None else cases()):
        res = run_case(case, size, repeats)
        out.append(res)
        if progress is not None:
            progress(res)
    return out


def _g(x, fmt):
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


HEADER = ("| case (scene / camera / lights / mode) | tris | covered px | coverage mismatch | "
          "colour max | colour mean | depth max | depth median | engine ms | reference ms | "
          "bounds |")
RULE = "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"


def row(r: CaseResult) -> str:
    v = r.violations
    return (f"| {r.case.name} | {r.triangles} | {r.covered} | {r.coverage_mismatch} "
            f"({100 * r.coverage_share:.3f} %) | {r.colour_max} | {_g(r.colour_mean, '.4f')} | "
            f"{_g(r.depth_max, '.2e')} | {_g(r.depth_median, '.2e')} | {r.engine_ms:.1f} | "
            f"{r.reference_ms:.1f} | {'**breaks: ' + ', '.join(v) + '**' if v else 'ok'} |")


def summary(results) -> dict:
    """Totals over the results: counts, worst values, median timings, the cases that break."""
    if not results:
        return {"cases": 0}
    return {
        "cases": len(results),
        "within_bounds": sum(not r.violations for r in results),
        "broken": [r.case.name + " (" + ", ".join(r.violations) + ")"
                   for r in results if r.violations],
        "coverage_mismatch_total": sum(r.coverage_mismatch for r in results),
        "covered_total": sum(r.covered for r in results),
        "worst_coverage_share": max(r.coverage_share for r in results),
        "colour_max": max(r.colour_max for r in results),
        "colour_mean_max": max((r.colour_mean for r in results if not math.isnan(r.colour_mean)),
                               default=math.nan),
        "depth_max": max((r.depth_max for r in results if not math.isnan(r.depth_max)),
                         default=math.nan),
        "depth_median_max": max((r.depth_median for r in results
                                 if not math.isnan(r.depth_median)), default=math.nan),
        "engine_ms_median": statistics.median(r.engine_ms for r in results),
        "reference_ms_median": statistics.median(r.reference_ms for r in results),
    }


def markdown(results, command: str | None = None, meta: dict | None = None) -> str:
    """The report as Markdown: a header (date, machine, command), a summary and the table."""
    s = summary(results)
    lines = ["## Agreement table: engine (conventions=\"vtk\") vs PyVista/VTK reference", ""]
    for k, v in (meta or {}).items():
        lines.append(f"- {k}: {v}")
    if command:
        lines.append(f"- command: `{command}`")
    if results:
        w, h = results[0].size
        lines.append(f"- image size: {w}x{h}; times are medians over the repeats, same process, "
                     "engine with `cache=False` (the whole pipeline each time), reference = scene "
                     "upload + render + colour and depth read-back")
        lines += [
            f"- bounds: coverage mismatch <= {100 * COVERAGE_SHARE:.2f} % of covered pixels, "
            f"colour max <= {COLOUR_LEVELS} level, depth max <= {DEPTH_MAX:g}, "
            f"median <= {DEPTH_MEDIAN:g}",
            "",
            f"**{s['within_bounds']} of {s['cases']} cases within all bounds.** "
            f"Coverage: {s['coverage_mismatch_total']} mismatching pixels out of "
            f"{s['covered_total']} covered (worst case {100 * s['worst_coverage_share']:.3f} %); "
            f"colour max error {s['colour_max']} level(s), worst mean "
            f"{_g(s['colour_mean_max'], '.4f')}; depth max {_g(s['depth_max'], '.2e')}, worst "
            f"median {_g(s['depth_median_max'], '.2e')}; median frame time engine "
            f"{s['engine_ms_median']:.1f} ms, reference {s['reference_ms_median']:.1f} ms.",
        ]
        if s["broken"]:
            lines += ["", "Cases outside the bounds: " + "; ".join(s["broken"]) + "."]
    lines += ["", HEADER, RULE] + [row(r) for r in results]
    return "\n".join(lines) + "\n"


def machine_meta() -> dict:
    import datetime
    import os
    import platform

    meta = {"date": datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
            "nproc": len(os.sched_getaffinity(0)), "python": platform.python_version(),
            "numpy": np.__version__}
    try:
        import pyvista
        import vtk

        meta["vtk"] = vtk.vtkVersion.GetVTKVersion()
        meta["pyvista"] = pyvista.__version__
        from .windows import backend_name

        meta["render window"] = backend_name()
    except Exception as exc:  # the report still says what it could not find
        meta["vtk"] = f"unavailable ({exc})"
    return meta
