"""The homework assignment ``shader``: the student writes a fragment shader to a specification.

    band_i = min(floor(3 max(0, n·l_i)) / 2, 1)          (levels 0, 1/2, 1)
    rim    = (1 - max(0, n·v))^2
    L      = k_a I_a C  +  sum_i k_d I_i C band_i  +  k_s rim C_s

(the starter, ``starters/shader.py``, states it for the student; ``spec_fragment`` below is the
grader's own, trusted, implementation). The tests (``assignments.SHADER``) render small scenes in
all three lit modes — per face, per vertex, per pixel — and compare the shader's output buffer
(``frame.terms["shader"]``, unclamped) and the final 8-bit image with the specification's.

How a submission is run (the integrity guarantees of the other assignments, see
docs/grading.md):

1. the student's file is imported in the grader's sandbox (``sandbox.StudentCode``: its own
   process and user, no project imports, no files outside its folder, time and memory limits);
   the grader's process runs the engine with a proxy as the shader, which sends only the site
   arrays of each call; the student's code never sees the specification, the expected images
   or the grades;
2. every test scene is rendered with the student's shader first; then the sandbox is closed
   (its process tree checked gone) and the integrity verdict made from what it refused; only
   then does this process render the expected side with ``spec_fragment`` and grade;
3. a call that raises, loops past the time limit, exhausts the memory limit or kills its own
   process costs that test only: the next call gets a fresh process.

Fairness: the specification has jumps (the band edges at n·l = 1/3 and 2/3). A site within
``EDGE`` of a jump may legitimately land on either side of it (the order of a sum changes the last
bit of n·l), so the pixels that depend on such a site — the pixel itself (Phong), every pixel of
the face (flat), every pixel whose triangle has such a vertex (Gouraud) — are not graded; the
feedback says how many. Everything else is compared with the usual tolerances (1e-5 for the
float buffer, 1 level for the 8-bit image) and the usual partial credit.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from pipeline import render

from . import assignments as A
from . import compare as C
from .grade import Report, TestOutcome, _artifacts, _error_text, _failed_report

BANDS = 3
RIM_POWER = 2.0
#: Distance of 3 n·l to a band edge within which a site is not graded (see the docstring).
EDGE = 1e-6


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def spec_fragment(s):
    """The specification (trusted: runs in the grader's process only)."""
    m = s.material
    C_, Cs = np.asarray(m.color, float), np.asarray(m.specular_color, float)
    rgb = np.zeros_like(s.P) + m.ka * np.asarray(s.ambient) * C_
    for light in s.lights:
        nl = np.maximum(_dot(s.n, light.l), 0)
        band = np.minimum(np.floor(BANDS * nl) / (BANDS - 1), 1.0)
        rgb += m.kd * band[:, None] * C_ * light.I
    rim = (1 - np.maximum(_dot(s.n, s.v), 0)) ** RIM_POWER
    return rgb + m.ks * rim[:, None] * Cs


spec_fragment.__name__ = "specification"   # as the pixel stories in the feedback name it


def edge_fragment(s):
    """1 at the sites within EDGE of a band edge of any light, else 0 (as RGB)."""
    near = np.zeros(len(s.P), dtype=bool)
    for light in s.lights:
        x = BANDS * np.maximum(_dot(s.n, light.l), 0)
        k = np.round(x)
        near |= (np.abs(x - k) < EDGE) & (k >= 1) & (k <= BANDS - 1)
    return np.repeat(near[:, None].astype(float), 3, axis=1)


# -- known mistakes: a submission whose buffers are exactly one of these gets its name ---------
def _variant(band=None, rim=None, lights=None, intensity=True, rim_colour="specular"):
    def fragment(s):
        m = s.material
        C_, Cs = np.asarray(m.color, float), np.asarray(m.specular_color, float)
        rgb = np.zeros_like(s.P) + m.ka * np.asarray(s.ambient) * C_
        for light in (s.lights[:1] if lights == "first" else s.lights):
            nl = _dot(s.n, light.l)
            b = band(nl) if band else np.minimum(np.floor(BANDS * np.maximum(nl, 0)) / 2, 1.0)
            rgb += m.kd * b[:, None] * C_ * (light.I if intensity else 1.0)
        nv = _dot(s.n, s.v)
        r = rim(nv) if rim else (1 - np.maximum(nv, 0)) ** RIM_POWER
        return rgb + m.ks * r[:, None] * (Cs if rim_colour == "specular" else C_)
    return fragment


MISTAKES = (
    ("no max(0, n·l) before the bands",
     "Without the clamp, the side turned away from the light gets negative bands "
     "(floor of a negative number) and goes darker than the ambient. Clamp n·l at 0 first.",
     _variant(band=lambda nl: np.minimum(np.floor(BANDS * nl) / 2, 1.0))),
    ("round instead of floor",
     "The bands are floor(3 n·l) / 2: np.round moves every band edge by half a band.",
     _variant(band=lambda nl: np.minimum(np.round(BANDS * np.maximum(nl, 0)) / 2, 1.0))),
    ("smooth diffuse (no bands)",
     "This is Lambert's max(0, n·l), not the quantised bands floor(3 max(0, n·l)) / 2.",
     _variant(band=lambda nl: np.maximum(nl, 0))),
    ("rim without max(0, n·v)",
     "Where n·v < 0 (sites facing away from the eye: vertices and faces on the silhouette) "
     "1 - n·v exceeds 1. Clamp n·v at 0 first.",
     _variant(rim=lambda nv: (1 - nv) ** RIM_POWER)),
    ("rim not squared",
     "The rim is (1 - max(0, n·v))^2; yours is the first power (a wider, brighter rim).",
     _variant(rim=lambda nv: 1 - np.maximum(nv, 0))),
    ("only the first light",
     "The diffuse bands are a sum over ALL lights in s.lights.",
     _variant(lights="first")),
    ("the light's intensity left out",
     "Each light's band is scaled by its colour x intensity, light.I.",
     _variant(intensity=False)),
    ("rim in the material colour",
     "The rim is coloured with the specular colour C_s (s.material.specular_color), not C.",
     _variant(rim_colour="diffuse")),
)

CHECKED = ("shader", "color")


def build(scene_key: str):
    """(Scene, Camera) of a test scene: ``assignments.build``, with every mesh wound so that its
    face normals point the way its vertex normals do (the grader's UV spheres are wound inward,
    which the other assignments keep; flat shading lights with the face normal, and a shader
    per face should see the outward one)."""
    scene, camera = A.build(scene_key)
    for m in scene.meshes:
        tri = m.vertices[m.faces]                                   # (F, 3, 3) model space
        face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        if np.einsum("ij,ij->", face_n, m.vertex_normals[m.faces].sum(axis=1)) < 0:
            m.faces = m.faces[:, ::-1]
    return scene, camera


def _render(test: A.GradingTest, shader):
    scene, camera = build(test.scene)
    return render(scene, camera, cache=False, shader=shader, **test.render_kwargs())


def _buffers(frame) -> dict:
    return {"shader": np.asarray(frame.terms["shader"], dtype=np.float64),
            "color": frame.rgb8(), "face": np.asarray(frame.face)}


def evaluate(test: A.GradingTest, got: dict, expected: dict, ungraded: np.ndarray) -> TestOutcome:
    """The checks of ``test`` (shader output, then the final image) over the covered pixels
    that do not depend on a site at a band edge (``ungraded``)."""
    relevant = ((expected["face"] >= 0) | (got["face"] >= 0)) & ~ungraded
    out = TestOutcome(test, "ok", expected=expected, got=got)
    for check in test.checks:
        res, wrong = C.compare(check.buffer, check.points, expected[check.buffer],
                               got[check.buffer], relevant)
        if not res.passed:
            res.symptom = _symptom(check.buffer, expected, got, wrong)
            out.wrong[check.buffer] = wrong
            if out.first_failure is None:
                out.first_failure, out.worst = res, res.worst
        out.checks.append(res)
    return out


def _symptom(name, expected, got, wrong) -> str:
    e, g = expected[name][wrong].astype(float), got[name][wrong].astype(float)
    if name == "color":
        return (f"{int(wrong.sum())} pixels differ by more than 1 level in the final image "
                f"(it is your output clamped to [0, 1]: see the `shader` check first).")
    lum_e, lum_g = e.sum(axis=-1), g.sum(axis=-1)
    brighter = float(np.mean(lum_g > lum_e))
    parts = [f"{int(wrong.sum())} pixels differ; yours is brighter at {100 * brighter:.0f}% of "
             f"them and darker at {100 * (1 - brighter):.0f}%."]
    if (g < 0).any():
        parts.append("Some of your values are negative (a missing max(0, ·)?).")
    return " ".join(parts)


def _mistake(test, got, ungraded):
    for name, text, fn in MISTAKES:
        try:
            b = _buffers(_render(test, fn))
        except Exception:
            continue
        relevant = ((b["face"] >= 0) | (got["face"] >= 0)) & ~ungraded
        if all(C.compare(n, 1.0, b[n], got[n], relevant)[0].passed for n in CHECKED):
            return name, text
    return None


def _site_story(exp_frame, x, y) -> str:
    try:
        return str(exp_frame.explain(x, y))
    except Exception as exc:   # the story is a help, never a reason to fail grading
        return f"(the story of this pixel is not available: {exc})"


def test_markdown(oc: TestOutcome, exp_frame, n_ungraded: int, mistake, artifact_paths,
                  limits) -> str:
    t = oc.test
    W, H = t.size
    head = [f"*{t.about}*",
            f"Scene `{t.scene}`, mode `{t.mode}` (your `fragment` runs "
            f"{ {'flat': 'per face', 'gouraud': 'per vertex', 'phong': 'per pixel'}[t.mode]}), "
            f"{W}x{H}."]
    if oc.status != "ok":
        return "\n\n".join(head + [_error_text(oc, limits)])
    rows = ["| check | result | points |", "|---|---|---|"]
    for c in oc.checks:
        res = (f"✓ all {c.n_relevant} pixels within tolerance" if c.passed else
               f"✗ {c.n_wrong} of {c.n_relevant} pixels wrong ({100 * c.share_right:.1f}% "
               f"right; max error {c.max_error:.4g})")
        rows.append(f"| `{c.buffer}` | {res} | {c.score:g} / {c.points:g} |")
    parts = head + ["\n".join(rows)]
    if n_ungraded:
        parts.append(f"({n_ungraded} pixels depend on a site within {EDGE:g} of a band edge, "
                     f"where either band is right: they are not graded.)")
    if oc.passed:
        parts.append("**Passed.**")
    else:
        ff = oc.first_failure
        parts.append(f"**First wrong buffer: `{ff.buffer}`** — `shader` is what your "
                     f"`fragment` returned, brought to the pixels; `color` is it clamped and "
                     f"rounded.")
        parts.append("**Symptom:** " + ff.symptom)
        if mistake is not None:
            parts.append(f"**Diagnosis — {mistake[0]}:** your output is exactly what this "
                         f"mistake produces. {mistake[1]}")
        if oc.worst is not None and exp_frame is not None:
            x, y = oc.worst
            parts.append(f"**Worst pixel: ({x}, {y})** (column, row from the top): expected "
                         f"{C.fmt(oc.expected[ff.buffer][y, x])}, yours "
                         f"{C.fmt(oc.got[ff.buffer][y, x])}. The sites that made it, with the "
                         f"inputs your `fragment` received and the EXPECTED output:\n\n```\n"
                         + _site_story(exp_frame, x, y) + "\n```")
        parts.append("Credit: a check earns full points when every graded pixel is within "
                     "tolerance, otherwise half its points times the share of right pixels.")
    if artifact_paths:
        parts.append("Pictures: " + ", ".join(f"`{p}`" for p in artifact_paths)
                     + " (student = yours, expected = the specification's, diff = heatmap: "
                       "black equal, red → white growing error).")
    return "\n\n".join(parts)


def student_render(code, test: A.GradingTest, seconds: float):
    """``test`` rendered with the student's ``fragment`` (``code``: the grader's
    ``StudentCode``, the submission imported in its sandbox) as the shader: a ``TestRun``, never
    an exception. The proxy is the grader's own (``StudentCode._proxy``: the sites cross as
    plain arrays, every call is recorded, the test's deadline holds); its errors are sorted out
    the grader's way (``StudentCode._describe``)."""
    from .sandbox import TestRun

    run = TestRun(test.number, "ok")
    if code.box is None:
        e = code.import_error or {}
        run.status, run.error = "error", {
            "kind": "import", "message": "the submission could not be imported: "
            + str(e.get("message", "")), "traceback": e.get("traceback", ""),
            "lineno": e.get("lineno")}
        return run
    if "fragment" not in code.found:
        run.status, run.error = "error", {"kind": "missing", "stage": "fragment",
                                          "traceback": "", "message": "your submission does "
                                          "not define `fragment`"}
        return run
    if time.monotonic() >= code.deadline:
        run.status, run.error = "not_run", {"kind": "not_run", "message": "not run: the "
                                            "submission used up the total time budget of "
                                            f"{code.limits.total_seconds:g} s"}
        return run
    code.test_of_call.append((code.box.calls + 1, test.number))
    shader = code._proxy("fragment", run.calls, time.monotonic() + seconds)
    t0 = time.perf_counter()
    try:
        run.frame = _render(test, shader)
    except Exception as exc:  # noqa: BLE001 — the student's error or the engine's check of it
        run.status, run.error = code._describe(exc, seconds)
    run.ms = (time.perf_counter() - t0) * 1e3
    return run


def grade_shader(submission, *, limits=None, visible_only=False, artifacts_dir="artifacts",
                 only=None) -> Report:
    """Grade the shader file ``submission`` (see the module docstring); nothing is written."""
    from .grade import finish_report, integrity_verdict, read_source
    from .sandbox import Limits, StudentCode
    from .text import md

    t0 = time.monotonic()
    limits = limits or Limits()
    a = A.get("shader")
    submission = Path(submission)
    tests = [t for t in a.tests if (not visible_only or t.visibility == "visible")
             and (only is None or t.number in only)]
    try:
        source = read_source(submission)
    except (OSError, ValueError) as exc:
        return _failed_report(a, tests, f"The submission could not be read: {md(exc)}.", t0)
    code = None
    try:
        code = StudentCode(source, submission.name, a.stages, limits)
        runs = {t.number: student_render(code, t, limits.test_seconds) for t in tests}
    except Exception as exc:  # noqa: BLE001 — the grader itself failed: still valid results
        if code is not None:
            code.close()
        return _failed_report(a, tests, f"The grader failed: {md(type(exc).__name__)}: "
                                        f"{md(exc)}", t0)
    facts = code.close()   # the student's process tree is gone before anything is graded
    integrity = integrity_verdict(facts, source)

    outcomes, artifacts, entries = [], {}, []
    for t in tests:        # only now the expected side
        exp_frame = _render(t, spec_fragment)
        expected = _buffers(exp_frame)
        ungraded = np.asarray(_render(t, edge_fragment).terms["shader"])[..., 0] > 0
        n_ungraded = int((ungraded & (expected["face"] >= 0)).sum())
        run, mistake = runs[t.number], None
        if run.status == "ok":
            oc = evaluate(t, _buffers(run.frame), expected, ungraded)
            if oc.first_failure is not None:
                mistake = _mistake(t, oc.got, ungraded)
        else:
            oc = TestOutcome(t, run.status, error=run.error)
        oc.run = run
        oc.integrity = [text for where, text in facts.get("refusals", []) if where == t.number]
        outcomes.append(oc)
        arts = _artifacts(oc, exp_frame, artifacts_dir)
        artifacts.update(arts)
        entry = {"number": t.number, "name": f"{t.number} {t.name}", "score": oc.score,
                 "max_score": t.max_score, "status": "passed" if oc.passed else "failed",
                 "output": test_markdown(oc, exp_frame, n_ungraded, mistake, list(arts),
                                         limits),
                 "output_format": "md", "visibility": t.visibility,
                 "extra_data": {"sandbox_status": oc.status}}
        if oc.integrity:
            entry["extra_data"].update(integrity="flagged", refused=oc.integrity[:10])
        entries.append(entry)
    return finish_report(a, submission, tests, entries, outcomes, code, integrity, limits,
                         artifacts, t0)
