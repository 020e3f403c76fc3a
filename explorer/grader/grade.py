"""Grade one submission: the engine here, the student's functions in a sandbox, checks, feedback.

``grade(submission, assignment)`` is the entry point of every assignment; the ``shader``
assignment has its own runner (``shader_hw.py``), the stage assignments (``shading``,
``raster``) are graded here. Order of events:

1. the submission's text is read once (from the caller's private copy) and imported in a
   sandbox (``student.start``: no project imports, no project files, its own uid when root; a
   box this machine cannot run raises ``SandboxUnavailable`` — never a score);
2. every test scene is rendered HERE with the student's stages plugged in as proxies to that
   sandbox (sandbox.py): the student's code sees only the arrays each stage is given;
3. then the expected buffers are rendered with the engine's own stages, compared check by check
   in pipeline order, the catalogued mistakes are tried (trusted renders) and, where a
   diagnosis needs it, the student's own function is tried with the mistake undone
   (``mistakes.first_explained``: the rule every assignment's diagnosis follows);
4. the sandbox is closed and its whole process tree checked gone; the integrity verdict is
   made from what the sandbox refused (its refusal log), whether the log was tampered with and
   whether anything survived;
5. only then is the report built (report.py): every student-provided string escaped (text.py),
   the pixel story told from the student's OWN buffers and calls, hidden tests only in their
   own entries, results.json bounded to 1 MB. ``Report.write`` writes it atomically.

The grader's own failure (an exception here) is raised, never turned into a score.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from pipeline import render

from . import assignments as A
from . import compare as C
from . import student
from .images import buffer_pictures, inline, where_words
from .mistakes import candidates, first_explained
from .report import (MAX_RESULTS_BYTES, Report, TestOutcome, error_text, failed_report,
                     failed_results, finish_report, printed_text, test_entry, write_atomic)
from .sandbox import Limits, StudentCode
from .student import MAX_SOURCE_BYTES, integrity_verdict, read_source
from .text import md

__all__ = ["grade", "MAX_RESULTS_BYTES", "MAX_SOURCE_BYTES", "failed_results", "write_atomic",
           "read_source", "integrity_verdict"]


def _buffer_spec(test: A.GradingTest) -> dict:
    W, H = test.size
    spec = {"color": ((H, W, 3), "u"), "face": ((H, W), "i"), "coverage": ((H, W), "i")}
    for c in test.checks:
        kind = A.buffer_kind(c.buffer)
        if kind in ("face", "mesh", "coverage"):
            spec[c.buffer] = ((H, W), "i")
        elif kind == "depth":
            spec[c.buffer] = ((H, W), "f")
        elif kind != "color":
            spec[c.buffer] = ((H, W, 3), "f")
        if c.where and c.where.startswith("unlit["):
            spec[f"diffuse[{c.where[6:-1]}]"] = ((H, W, 3), "f")
        if kind == "specular":  # where the light reaches: to place a wrong highlight
            spec["diffuse" + c.buffer[len(kind):]] = ((H, W, 3), "f")
    if "mesh" in spec or "face" in spec:
        spec.setdefault("depth", ((H, W), "f"))
    return spec


def frame_buffers(frame, names) -> dict:
    """The named buffers of a Frame as plain arrays ("color" = the 8-bit image)."""
    out = {}
    for name in names:
        if name == "color":
            out[name] = frame.rgb8()
        elif name in ("coverage", "face", "mesh", "depth", "bary", "position", "normal"):
            out[name] = np.asarray(getattr(frame, name))
        else:
            out[name] = np.asarray(frame.terms[name])
    return out


def render_test(test: A.GradingTest, overrides=None):
    scene, camera = A.build(test.scene)
    return render(scene, camera, overrides=overrides, cache=False, **test.render_kwargs())


def _check_mask(check, expected, relevant):
    if check.where and check.where.startswith("unlit["):
        d = expected[f"diffuse[{check.where[6:-1]}]"]
        return relevant & (np.abs(d).max(axis=-1) == 0.0)
    return relevant


def evaluate(test: A.GradingTest, got: dict, exp_frame) -> TestOutcome:
    """Compare the student's buffers with the expected frame, check by check in stage order."""
    spec = _buffer_spec(test)
    expected = frame_buffers(exp_frame, spec)
    relevant = (expected["face"] >= 0) | (got["face"] >= 0)
    out = TestOutcome(test, "ok", expected=expected, got=got)
    order = {b: i for i, b in enumerate(A.BUFFER_ORDER)}
    for check in sorted(test.checks, key=lambda c: order[A.buffer_kind(c.buffer)]):
        mask = _check_mask(check, expected, relevant)
        res, wrong = C.compare(check.buffer, check.points, expected[check.buffer],
                               got[check.buffer], mask)
        if not res.passed:
            res.symptom = C.symptom(check.buffer, expected[check.buffer], got[check.buffer],
                                    wrong, expected, got, stages=test.stages, where=check.where)
            out.wrong[check.buffer] = wrong
            if out.first_failure is None:
                out.first_failure, out.worst = res, res.worst
        out.checks.append(res)
    return out


def _same(test, a: dict, b: dict, names, expected: dict) -> bool:
    """Do buffers ``a`` and ``b`` agree on ``names`` (each check's part of the image, taken
    from the ``expected`` buffers)?"""
    relevant = (a["face"] >= 0) | (b["face"] >= 0)
    for n in names:
        check = next((c for c in test.checks if c.buffer == n), None)
        mask = _check_mask(check, expected, relevant) if check else relevant
        if not C.compare(n, 1.0, a[n], b[n], mask)[0].passed:
            return False
    return True


def _degenerate(name, buf, relevant) -> bool:
    """Nothing to tell mistakes apart: no coverage, no visible face, a term ~0 everywhere."""
    kind = A.buffer_kind(name)
    if kind == "coverage":
        return not np.any(buf)
    if kind in ("face", "mesh"):
        return not np.any(buf >= 0)
    if kind in ("ambient", "diffuse", "specular"):
        return not relevant.any() or float(np.abs(buf[relevant]).max()) <= A.tolerance(name)
    return False


def match_mistake(test, oc: TestOutcome, code: StudentCode | None):
    """The catalogued mistake that explains the student's buffers, or None
    (``mistakes.first_explained``): its render must reproduce EVERY checked buffer of the
    student's and differ from the expected one where the student's does; where its buffers are
    degenerate (nothing covered, a term zero everywhere), undoing the mistake on the student's
    own function must give the expected result."""
    names = sorted({c.buffer for c in test.checks} | {"coverage", "face"}
                   | set(_buffer_spec(test)))
    failing = [c.buffer for c in oc.checks if not c.passed]
    got, expected = oc.got, oc.expected
    relevant = (expected["face"] >= 0) | (got["face"] >= 0)

    def undone(m):
        if code is None:
            return None
        run = code.render(test, A.build(test.scene), extra=m.undo)
        return frame_buffers(run.frame, names) if run.status == "ok" else None

    return first_explained(
        candidates(test.stages),
        reproduce=lambda m: frame_buffers(render_test(test, m.overrides), names),
        like_got=lambda b: _same(test, b, got, names, expected),
        changes_nothing=lambda b: _same(test, b, expected, failing, expected),
        degenerate=lambda b: any(_degenerate(n, b[n], relevant) for n in failing),
        undone=undone, fixed=lambda u: _same(test, u, expected, names, expected))


def _hint_without_mistake(test, oc: TestOutcome) -> str | None:
    """What can be said when no catalogued mistake matches but the buffer is degenerate."""
    ff = oc.first_failure
    if ff is None:
        return None
    if ff.buffer == "coverage" and not np.any(oc.got["coverage"]):
        return ("No pixel is covered at all. Negating your edge function does not fix it "
                "either, so it is not (only) its sign: check the formula of E, and that a pixel "
                "is inside when all three E > 0 (or E == 0 on an edge the triangle owns)."
                if "edge_function" in test.stages else None)
    return None


def grade(submission, assignment: str, *, limits: Limits | None = None, visible_only=False,
          artifacts_dir: str = "artifacts", only=None) -> Report:
    """Grade ``submission`` (a .py file) for ``assignment``; nothing is written (see
    ``Report.write``). ``only``: optional list of test numbers (each must exist).
    ``SandboxUnavailable``: this machine cannot run the sandbox (nothing graded)."""
    a = A.get(assignment)
    tests = A.select(a, visible_only=visible_only, only=only)
    if assignment == "shader":   # a fragment shader: its own runner (shader_hw.py)
        from .shader_hw import grade_shader

        return grade_shader(submission, tests, limits=limits or Limits(),
                            artifacts_dir=artifacts_dir)
    t0 = time.monotonic()
    limits = limits or Limits()
    submission = Path(submission)
    try:
        source = read_source(submission)
    except (OSError, ValueError) as exc:
        return failed_report(a, tests, f"The submission could not be read: {md(exc)}.", t0)
    code = student.start(source, submission.name, a.stages, limits)
    try:
        printed = student.Printed(code)
        runs = {}
        for t in tests:
            runs[t.number] = code.render(t, A.build(t.scene))
            printed.mark(t.number)
        outcomes, expected_frames = {}, {}
        for t in tests:  # the student's renders are all done: now the expected side
            expected_frames[t.number] = render_test(t)
            outcomes[t.number] = _outcome(t, runs[t.number], expected_frames[t.number], code)
    finally:
        facts = code.close()  # the whole tree is gone before anything is reported
    integrity = integrity_verdict(facts, source)
    ordered = [outcomes[t.number] for t in tests]
    artifacts, entries = {}, []
    for oc in ordered:
        oc.integrity = [text for w, text in facts["refusals"] if w == oc.test.number]
        oc.printed = printed.of({oc.test.number})
        exp_frame = expected_frames.get(oc.test.number)
        pics = _pictures(oc)
        artifacts.update({f"{artifacts_dir}/{oc.test.number}/{k}.png": img
                          for k, img in pics.items()})
        entries.append(test_entry(oc, test_markdown(a, oc, exp_frame, limits)))
    return finish_report(a, submission, entries, ordered, code, integrity, limits, artifacts,
                         t0, printed)


def _outcome(t, run, exp_frame, code) -> TestOutcome:
    if run.status != "ok":
        return TestOutcome(t, run.status, error=run.error, run=run)
    oc = evaluate(t, frame_buffers(run.frame, _buffer_spec(t)), exp_frame)
    oc.run = run
    if oc.first_failure is not None:
        oc.mistake = match_mistake(t, oc, code)
    return oc


def _pictures(oc: TestOutcome) -> dict:
    """{name: uint8 image}: the student's image, the expected one and their difference, plus
    the same three for the first failing buffer (a local grading's PNG files)."""
    if not oc.got:
        return {}
    mask_e, mask_g = oc.expected["face"] >= 0, oc.got["face"] >= 0
    out = dict(buffer_pictures("color", oc.expected["color"], oc.got["color"], mask_e, mask_g))
    ff = oc.first_failure
    if ff is not None and ff.buffer != "color":
        safe = ff.buffer.replace("[", "").replace("]", "")
        pics = buffer_pictures(ff.buffer, oc.expected[ff.buffer], oc.got[ff.buffer], mask_e,
                               mask_g)
        out.update({f"{safe}-{k}": img for k, img in pics.items()})
    return out


def test_markdown(a, oc: TestOutcome, exp_frame, limits=None) -> str:
    from .story import story_table

    limits = limits or Limits()
    t = oc.test
    W, H = t.size
    head = [f"*{t.about}*",
            f"Scene `{t.scene}`, mode `{t.mode}`, {W}x{H}"
            + (f", specular `{t.specular}`" if a.name == "shading" else "")
            + f"; your functions plugged in: {', '.join(f'`{s}`' for s in t.stages)} "
            + "(every other stage is the engine's own)."]
    if oc.integrity:
        head.append("**Integrity:** during this test the sandbox refused: "
                    + "; ".join(md(x, 300) for x in oc.integrity[:5]) + ".")
    if oc.status != "ok":
        return "\n\n".join(head + [error_text(oc, limits)] + _hidden_prints(oc))
    rows = ["| check (in pipeline order) | result | points |", "|---|---|---|"]
    for c in oc.checks:
        where = next((k.where for k in t.checks if k.buffer == c.buffer), None)
        scope = " (pixels the light does not reach)" if where else ""
        if c.passed:
            res = f"✓ all {c.n_relevant} pixels{scope} within tolerance"
        else:
            res = (f"✗ {c.n_wrong} of {c.n_relevant} pixels{scope} wrong "
                   f"({100 * c.share_right:.1f}% right; max error {c.max_error:.4g})")
        rows.append(f"| `{c.buffer}` | {res} | {c.score:g} / {c.points:g} |")
    parts = head + ["\n".join(rows)]
    if oc.passed:
        parts.append("**Passed.**")
    else:
        ff = oc.first_failure
        parts.append(f"**First wrong buffer: `{ff.buffer}`** — the earliest stage that differs, "
                     f"so look there first (later buffers are computed from it).")
        parts.append("**Symptom:** " + ff.symptom)
        for c in oc.checks:
            if not c.passed and c is not ff:
                parts.append(f"`{c.buffer}`: {c.symptom}")
        if oc.mistake is not None:
            parts.append(f"**Diagnosis — {oc.mistake.name}:** your buffers are exactly what this "
                         f"mistake produces. {oc.mistake.explanation}")
        else:
            hint = _hint_without_mistake(t, oc)
            if hint:
                parts.append(hint)
        if oc.worst is not None and exp_frame is not None:
            x, y = oc.worst
            story = exp_frame.explain(x, y).to_dict()
            parts.append(f"**Worst pixel: ({x}, {y})** (column, row from the top), where "
                         f"`{ff.buffer}` differs most: expected "
                         f"{C.fmt(oc.expected[ff.buffer][y, x])}, got "
                         f"{C.fmt(oc.got[ff.buffer][y, x])}. Everything that made it, expected "
                         f"versus yours (✗ = differs; yours are your own buffers and the values "
                         f"your functions returned during this render):\n\n"
                         + story_table(story, oc, x, y, a.name))
        parts.append("Credit: a check earns full points when every pixel is within "
                     "tolerance, otherwise half its points times the share of right pixels.")
        parts.append(_picture_text(oc))
    return "\n\n".join(parts + _hidden_prints(oc))


def _hidden_prints(oc: TestOutcome) -> list:
    """What the code printed during a hidden test: shown only in that test's own entry (the
    top-level output quotes the import's and the visible tests' prints)."""
    return [printed_text(oc)] if oc.printed and oc.test.visibility != "visible" else []


def _picture_text(oc: TestOutcome) -> str:
    """The first wrong buffer as one small inline picture, and in words."""
    ff = oc.first_failure
    mask_e, mask_g = oc.expected["face"] >= 0, oc.got["face"] >= 0
    pics = buffer_pictures(ff.buffer, oc.expected[ff.buffer], oc.got[ff.buffer], mask_e, mask_g)
    wrong = oc.wrong[ff.buffer]
    caption = (f"`{ff.buffer}`: yours | expected | difference (black = equal, red → white = "
               f"growing error). It differs at {int(wrong.sum())} pixels, "
               f"{where_words(wrong, mask_e | mask_g)}.")
    return inline(pics, caption)
