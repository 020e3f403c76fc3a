"""The homework assignment ``shader``: the student writes a fragment shader to a specification
(toon bands plus a rim light, ``shader_spec.py``), graded term by term.

How a submission is run (the integrity guarantees of the other assignments, docs/grading.md):

1. the student's file is imported in the grader's sandbox (``student.start``: its own process
   and user, no project imports, no files outside its folder, time and memory limits), with the
   lesson app's helper appended (``explorer.app.shader_run.CHILD_HELPER``): the sites cross as
   plain arrays and ``fragment(s)`` gets them READ-ONLY, as in ``explorer render --shader`` and
   in the app; the student's code never sees the specification, the expected images or grades;
2. every test is rendered with the student's shader once per term, each term read from the
   student's own function on inputs where the others vanish (``shader_spec.term_value``: the
   ambient, each light's band, the rim, then the whole output) — all of these before anything
   expected exists; a call that raises, loops past the time limit, exhausts the memory limit or
   kills its own process costs that test only (the next call gets a fresh process);
3. then the expected terms are rendered with the specification in this process, read the same
   way, and compared term by term (``evaluate``; the credit rules are ``CREDIT``); a failing
   term is diagnosed by undoing catalogued mistakes on the student's own function
   (``mistakes.first_explained``, the rule of every assignment);
4. the sandbox is closed (its process tree checked gone), the integrity verdict made from what
   it refused, and the report built (report.py).

Fairness at the band edges (n·l = 1/3 and 2/3): a site within ``EDGE`` of an edge may land in
either band (the order of a sum changes the last bit of n·l), so the pixels that depend on such
a site — the pixel (per pixel), the face (per face), every pixel of a triangle with such a
vertex (per vertex) — are not graded; the feedback says how many.
"""
from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from explorer.app.shader_run import CHILD_ENTRY, CHILD_HELPER, SiteSender
from pipeline import render

from . import assignments as A
from . import compare as C
from . import student
from .images import buffer_pictures, inline, where_words
from .mistakes import first_explained
from .report import (Report, TestOutcome, error_text, failed_report, finish_report,
                     printed_text, test_entry)
from .shader_spec import (EDGE, ROWWISE, ROWWISE_ENTRY, ROWWISE_HELPER, TERM_MISTAKES,
                          away_fragment, edge_fragment, over_fragment, spec_fragment,
                          term_kind, term_sites, term_value)
from .text import code_block, md

#: The student's function (the two helpers appended to the file are called by name; their
#: dunder names are not listed among the module's functions).
STAGES = ("fragment",)
#: What each term's probe is, for the feedback.
TERM_TEXT = {"ambient": "your function with every light off and n·v = n·l = 1 (no rim)",
             "band": "your function with this light alone on, minus every light off",
             "rim": "your function with every light off, minus the ambient",
             "sum": "your whole output, where every term is right"}
#: A term that is the specification's times a constant colour earns at least this share.
SCALED_SHARE = 0.75
#: A wrong term that follows the expected one closely keeps up to this share (shape_credit).
SHAPE_SHARE = 0.5
CREDIT = ("Credit: each term is read from your own function on inputs that leave only that "
          "term (the table says which); a check earns its points times the share of graded "
          "pixels within 1e-5 of the specification; at least 3/4 of them when the term is "
          "the specification's times a constant colour (right in shape, a factor wrong), and "
          "up to 1/2 when it is wrong but follows the specification's closely (their "
          "correlation over the pixels: 1/2 at 0.95 or more, nothing at 0.8 or less). The "
          "sum is graded where every term is right (a wrong term is not counted twice), "
          "capped at 1 as the output stage clamps it: clamping your result is allowed.")


def _render(test: A.GradingTest, shader):
    scene, camera = A.build(test.scene)
    return render(scene, camera, cache=False, shader=shader, **test.render_kwargs())


def _buffer(frame) -> np.ndarray:
    return np.asarray(frame.terms["shader"], dtype=np.float64)


# -- the student's side --------------------------------------------------------------------
def _named(fn):
    fn.__name__ = "fragment"          # as the engine's messages name the shader
    return fn


def student_draw(test, term: str, undo=None):
    """A ``StudentCode.run`` draw: ``test`` rendered with the student's ``fragment`` read for
    ``term`` (``shader_spec.term_value``); ``undo``: a mistake's undo (``{"fragment":
    wrapper}``, ``{"fragment": name of a helper in the sandbox}`` or ``{"term": fix}``)."""
    undo = undo or {}
    how = undo.get("fragment")

    def draw(stage):
        entry = stage(how if isinstance(how, str) else CHILD_ENTRY)

        def f(s):  # every array sent, read-only in the child, as the app's editor sends them
            return entry(SiteSender().pack(s))

        g = how(f) if callable(how) else f

        def shader(s):
            value = term_value(term, g, s)
            return undo["term"](np.asarray(value, float), term_sites(term, s)) \
                if "term" in undo else value
        return _render(test, _named(shader))
    return draw


def _tidy(run):
    """The run's error in the student's words (the helper's name and frame left out); its call
    records dropped (the sites of every call: no story needs them)."""
    run.calls.clear()
    e = run.error
    if e:
        e["message"] = str(e.get("message", "")).replace(CHILD_ENTRY, "fragment").replace(
            ROWWISE_ENTRY, "fragment")
        if e.get("stage") in (CHILD_ENTRY, ROWWISE_ENTRY):
            e["stage"] = "fragment"
        keep, skip = [], 0
        for line in str(e.get("traceback", "")).splitlines(keepends=True):
            if skip:
                skip -= 1
                continue
            if CHILD_ENTRY in line or ROWWISE_ENTRY in line:
                skip = 1          # that frame's source line too
                continue
            keep.append(line)
        e["traceback"] = "".join(keep)
    return run


def student_terms(code, test, seconds) -> dict:
    """{term: TestRun} of ``test``: the whole output first; the terms only if it rendered."""
    runs = {"sum": _tidy(code.run(test, student_draw(test, "sum"), seconds))}
    if runs["sum"].status == "ok":
        for c in test.checks:
            if c.buffer not in runs:
                runs[c.buffer] = _tidy(code.run(test, student_draw(test, c.buffer), seconds))
    return runs


# -- the expected side ---------------------------------------------------------------------
def expected_terms(test) -> dict:
    """The specification's buffers per term, the covered pixels and the masks of the test."""
    frame = _render(test, spec_fragment)
    out = {"frame": frame, "face": np.asarray(frame.face),
           "ungraded": _buffer(_render(test, edge_fragment))[..., 0] > 0,
           "away": _buffer(_render(test, away_fragment))[..., 0] > 0,
           "over": _buffer(_render(test, over_fragment))[..., 0] > 0}
    for name in {c.buffer for c in test.checks} | {"sum"}:
        out[name] = _buffer(_render(test, _spec_reading(name)))
    return out


def _spec_reading(term, fragment=spec_fragment):
    """A trusted shader: ``fragment`` (the specification) read for ``term``."""
    return lambda s: term_value(term, fragment, s)


def _mask(check, exp) -> np.ndarray:
    """The graded pixels of a check: covered, no site at a band edge; for a term, no site whose
    specified colour the output stage clamps; for ``where="away"``, a site with n·v < 0."""
    mask = (exp["face"] >= 0) & ~exp["ungraded"]
    if term_kind(check.buffer) != "sum":
        mask &= ~exp["over"]
    return mask & exp["away"] if check.where == "away" else mask


def evaluate(test, runs: dict, exp: dict) -> TestOutcome:
    """The checks of ``test``: each term of the student's against the specification's over
    the graded pixels (``_mask``), with partial credit beyond the right pixels
    (``_partial_credit``); the sum only where every term is right (a wrong term is not
    counted twice)."""
    first = runs["sum"]
    if first.status != "ok":
        return TestOutcome(test, first.status, error=first.error, run=first)
    oc = TestOutcome(test, "ok", run=first)
    oc.extra["sum"] = _buffer(first.frame)       # the whole output, whatever the checks
    terms_right = exp["face"] >= 0
    for check in test.checks:
        name, mask = check.buffer, _mask(check, exp)
        if term_kind(name) == "sum":
            mask = mask & terms_right
        run = runs[name]
        oc.expected[name] = exp[name]
        if run.status != "ok":
            n = int(mask.sum())
            res = C.CheckResult(name, check.points, 0.0, False, n, n, float("nan"), None)
            res.symptom = (f"{TERM_TEXT[term_kind(name)]}, your `fragment` failed: "
                           f"{md(run.error.get('message', ''))}")
            oc.checks.append(res)
            oc.first_failure = oc.first_failure or res
            terms_right = terms_right & False
            continue
        if term_kind(name) != "sum":
            terms_right = terms_right & mask       # known right only where it was graded
        oc.got[name] = _buffer(run.frame)
        res, wrong = C.compare(name, check.points, exp[name], oc.got[name], mask,
                               credit="share")
        if not res.passed:
            res.symptom = _symptom(name, exp[name], oc.got[name], wrong, mask)
            if term_kind(name) != "sum":
                _partial_credit(res, exp[name], oc.got[name], mask)
            oc.wrong[name] = wrong
            terms_right = terms_right & ~wrong
            if oc.first_failure is None or oc.first_failure.worst is None:
                oc.first_failure, oc.worst = res, res.worst
        oc.checks.append(res)
    return oc


def _partial_credit(res, exp, got, mask) -> None:
    """A wrong term's credit beyond its right pixels (and the words for it): at least
    SCALED_SHARE when it is the specification's times a constant colour, else up to
    SHAPE_SHARE when it follows the specification's closely; for a term that is one value
    everywhere, the factor between the two."""
    factor = scale_factor(exp, got, mask)
    if factor is not None:
        res.score = max(res.score, round(SCALED_SHARE * res.points, 4))
        res.symptom = (f"Your {res.buffer} is the specification's times a constant colour "
                       f"{C.fmt(factor)}: its shape is right, a factor is wrong or missing (k, "
                       f"I or a colour). " + res.symptom)
        return
    r, share = shape_credit(exp, got, mask)
    if share * res.points > res.score:
        res.score = round(share * res.points, 4)
        res.symptom += (f" It follows the expected {res.buffer} closely, though (their "
                        f"correlation over the graded pixels is {r:.2f}): {100 * share:.0f}% "
                        f"of its points.")
    ratio = _ratio(exp, got, mask) if _constant(exp, mask) else None
    if ratio is not None:
        res.symptom += f" Yours is the expected value times {C.fmt(ratio)} at every pixel."


def shape_credit(exp, got, mask) -> tuple[float, float]:
    """(r, share): the correlation r of the student's and the expected term (brightness,
    over the graded pixels) and the share of the points it keeps, SHAPE_SHARE x (r - 0.8) /
    0.15 clipped to [0, SHAPE_SHARE] — a term that is wrong but follows the expected one (a
    wrong exponent, smooth instead of banded) keeps up to half; one that does not (another
    vector, the wrong side) keeps nothing."""
    e, g = np.asarray(exp)[mask].sum(axis=1), np.asarray(got)[mask].sum(axis=1)
    if len(e) < 3 or e.std() <= 1e-12 or g.std() <= 1e-12:
        return float("nan"), 0.0
    r = float(np.corrcoef(e, g)[0, 1])
    return r, SHAPE_SHARE * float(np.clip((r - 0.8) / 0.15, 0.0, 1.0))


def _ratio(exp, got, mask):
    """got / exp per channel where both are the same at every graded pixel, else None."""
    if not _constant(got, mask):
        return None
    e, g = np.asarray(exp)[mask][0], np.asarray(got)[mask][0]
    return np.divide(g, e, out=np.full(3, np.nan), where=np.abs(e) > 0) if np.all(
        np.abs(e) > 0) else None


def _constant(term, mask) -> bool:
    """Is ``term`` the same at every graded pixel (within the tolerance)?"""
    return float(np.ptp(np.asarray(term)[mask], axis=0).max(initial=0.0)) <= \
        A.tolerance("shader")


def scale_factor(exp, got, mask):
    """The constant RGB factor c with got = c * exp (within the tolerance) on every graded
    pixel, or None — also None for a term that is constant there (a factor then says nothing
    about its shape) or that is zero."""
    tol = A.tolerance("shader")
    e, g = np.asarray(exp)[mask], np.asarray(got)[mask]
    if len(e) < 2 or _constant(exp, mask):
        return None
    den = (e * e).sum(axis=0)
    c = np.where(den > 0, (g * e).sum(axis=0) / np.where(den > 0, den, 1.0), 1.0)
    if np.any((den > 0) & (c <= 1e-3)) or float(np.abs(g - c * e).max()) > tol:
        return None
    return c


def _symptom(name, exp, got, wrong, mask) -> str:
    kind = term_kind(name)
    if kind == "rim":
        return C.term_symptom(name, exp, got, wrong, mask, opposite="the rim lights the wrong "
                              "part: it must be 0 facing the eye and 1 at the silhouette")
    text = C.term_symptom(name, exp, got, wrong, mask)
    return f"Your whole output differs at {int(wrong.sum())} pixels. {text}" if kind == "sum" \
        else text


# -- diagnosis ------------------------------------------------------------------------------
def _same(name, a, b, mask) -> bool:
    return C.compare(name, 1.0, a, b, mask)[0].passed


def _row_dependent(code, test, oc, mask) -> bool:
    """Does the student's output at a site change when the other half of the sites is left
    out? (Cheap: two calls per mesh; the one-site-at-a-time evaluation is tried only then.)"""
    def halves(f):
        def fragment(s):
            k = len(s.P) // 2
            if k == 0:
                return f(s)
            return np.concatenate([np.asarray(f(_rows(s, 0, k)), float),
                                   np.asarray(f(_rows(s, k, len(s.P))), float)])
        return fragment
    run = _tidy(code.run(oc.test, student_draw(test, "sum", undo={"fragment": halves})))
    return run.status != "ok" or not _same("sum", _buffer(run.frame), oc.extra["sum"], mask)


def _rows(s, a, b):
    def cut(x):
        x = np.asarray(x)
        return x[a:b] if x.ndim == 2 else x
    return replace(s, P=s.P[a:b], n=s.n[a:b], v=s.v[a:b],
                   lights=tuple(replace(L, l=cut(L.l), h=cut(L.h), r=cut(L.r), I=cut(L.I))
                                for L in s.lights))


def diagnose(code, test, oc: TestOutcome, exp: dict) -> dict:
    """{check name: Mistake} for the failing checks that a catalogued mistake explains. The sum
    is diagnosed only when every term is right (else the terms explain it)."""
    found = {}
    failing = [c for c in test.checks
               if c.buffer in oc.wrong and not next(r for r in oc.checks
                                                    if r.buffer == c.buffer).passed]
    terms_right = all(r.passed for r in oc.checks if term_kind(r.buffer) != "sum")
    rowwise_tried = False
    for check in failing:
        name, kind = check.buffer, term_kind(check.buffer)
        if kind == "sum" and not terms_right:
            continue
        mask = _mask(check, exp)
        if _constant(exp[name], mask):
            continue   # one value everywhere: many mistakes give it, none can be told apart
        mistakes = list(TERM_MISTAKES[kind])
        if not rowwise_tried and _row_dependent(code, test, oc, mask):
            mistakes.append(ROWWISE)
        rowwise_tried = True

        def undone(m, name=name):
            run = _tidy(code.run(test, student_draw(test, name, undo=m.undo)))
            return _buffer(run.frame) if run.status == "ok" else None

        def reproduce(m, name=name):
            return _buffer(_render(test, _spec_reading(name, m.overrides["fragment"])))

        m = first_explained(
            mistakes, reproduce=reproduce,
            like_got=lambda b, name=name, mask=mask: _same(name, b, oc.got[name], mask),
            changes_nothing=lambda b, name=name, mask=mask: _same(name, b, exp[name], mask),
            degenerate=lambda b: True,  # one function: only undoing it on the student's own
            undone=undone,              # function tells its mistakes apart
            fixed=lambda u, name=name, mask=mask: _same(name, u, exp[name], mask))
        if m is not None:
            found[name] = m
    return found


# -- feedback -------------------------------------------------------------------------------
def _check_label(name: str, where) -> str:
    kind = term_kind(name)
    label = {"ambient": "ambient", "rim": "rim", "sum": "sum"}.get(kind) or \
        f"band of light {name[5:-1]}"
    scope = " (pixels of sites with n·v < 0)" if where == "away" else ""
    return f"`{name}` — {label}: {TERM_TEXT[kind]}{scope}"


def _term_table(oc, x, y) -> str:
    rows = ["| term at this pixel | expected | yours |", "|---|---|---|"]
    for c in oc.checks:
        e = oc.expected[c.buffer][y, x]
        g = oc.got.get(c.buffer)
        mark = "" if c.buffer not in oc.wrong or not oc.wrong[c.buffer][y, x] else " ✗"
        yours = C.fmt(g[y, x]) + mark if g is not None else "— (failed)"
        rows.append(f"| {c.buffer} | {C.fmt(e)} | {yours} |")
    return "\n".join(rows)


def _site_story(exp_frame, x, y) -> str:
    try:
        return str(exp_frame.explain(x, y))
    except Exception as exc:   # the story is a help, never a reason to fail grading
        return f"(the story of this pixel is not available: {exc})"


def test_markdown(oc: TestOutcome, exp: dict, n_ungraded: int, limits) -> str:
    t = oc.test
    W, H = t.size
    runs_at = {"flat": "per face", "gouraud": "per vertex", "phong": "per pixel"}[t.mode]
    head = [f"*{t.about}*", f"Scene `{t.scene}`, mode `{t.mode}` (your `fragment` runs "
                            f"{runs_at}), {W}x{H}."]
    if oc.integrity:
        head.append("**Integrity:** during this test the sandbox refused: "
                    + "; ".join(md(x, 300) for x in oc.integrity[:5]) + ".")
    hidden = [printed_text(oc)] if oc.printed and t.visibility != "visible" else []
    if oc.status != "ok":
        return "\n\n".join(head + [error_text(oc, limits)] + hidden)
    rows = ["| check | result | points |", "|---|---|---|"]
    for c, check in zip(oc.checks, t.checks):
        res = (f"✓ all {c.n_relevant} graded pixels within tolerance" if c.passed else
               f"✗ {c.n_wrong} of {c.n_relevant} graded pixels wrong "
               f"({100 * c.share_right:.1f}% right)")
        rows.append(f"| {_check_label(c.buffer, check.where)} | {res} | {c.score:g} / "
                    f"{c.points:g} |")
    parts = head + ["\n".join(rows)]
    if n_ungraded:
        parts.append(f"({n_ungraded} pixels depend on a site within {EDGE:g} of a band edge, "
                     f"where either band is right: they are not graded.)")
    if oc.passed:
        return "\n\n".join(parts + ["**Passed.**"] + hidden)
    for c in oc.checks:
        if c.passed:
            continue
        parts.append(f"**`{c.buffer}`:** {c.symptom}")
        m = oc.extra.get("diagnoses", {}).get(c.buffer)
        if m is not None:
            parts.append(f"**Diagnosis — {m.name}:** undoing this mistake on your own function "
                         f"gives the expected `{c.buffer}`. {m.explanation}")
    if oc.worst is not None:
        ff, (x, y) = oc.first_failure, oc.worst
        parts.append(f"**Worst pixel of `{ff.buffer}`: ({x}, {y})** (column, row from the top): "
                     f"every term there, the specification's and yours (values above 1 shown "
                     f"as 1):\n\n" + _term_table(oc, x, y))
        parts.append("The sites that made this pixel, with the inputs your `fragment` received "
                     "and the EXPECTED output:\n\n" + code_block(
                         _site_story(exp["frame"], x, y), 6000))
        parts.append(_picture_text(oc, exp))
    parts.append(CREDIT)
    return "\n\n".join(parts + hidden)


def _picture_text(oc, exp) -> str:
    ff = oc.first_failure
    covered = exp["face"] >= 0
    pics = buffer_pictures(ff.buffer, oc.expected[ff.buffer],
                           oc.got[ff.buffer], covered, covered)
    wrong = oc.wrong[ff.buffer]
    return inline(pics, f"`{ff.buffer}`: yours | expected | difference (black = equal, red → "
                        f"white = growing error). It differs at {int(wrong.sum())} pixels, "
                        f"{where_words(wrong, covered)}.")


def _pictures(oc, exp) -> dict:
    """A local grading's PNG files: the final image, yours and expected, and the first wrong
    term's pictures."""
    if "sum" not in oc.extra:
        return {}
    covered = exp["face"] >= 0
    out = dict(buffer_pictures("sum", exp["sum"], oc.extra["sum"], covered, covered))
    ff = oc.first_failure
    if ff is not None and ff.buffer != "sum" and ff.buffer in oc.got:
        safe = ff.buffer.replace("[", "").replace("]", "")
        pics = buffer_pictures(ff.buffer, oc.expected[ff.buffer],
                               oc.got[ff.buffer], covered, covered)
        out.update({f"{safe}-{k}": img for k, img in pics.items()})
    return out


def grade_shader(submission, tests, *, limits, artifacts_dir="artifacts") -> Report:
    """Grade the shader file ``submission`` on ``tests`` (see the module docstring); nothing
    is written. ``SandboxUnavailable``: this machine cannot run the sandbox."""
    from .student import integrity_verdict, read_source

    t0 = time.monotonic()
    a = A.get("shader")
    submission = Path(submission)
    try:
        source = read_source(submission)
    except (OSError, ValueError) as exc:
        return failed_report(a, tests, f"The submission could not be read: {md(exc)}.", t0)
    code = student.start(source + CHILD_HELPER + ROWWISE_HELPER, submission.name, STAGES,
                         limits)
    try:
        printed = student.Printed(code)
        runs = {}
        for t in tests:
            runs[t.number] = student_terms(code, t, limits.test_seconds)
            printed.mark(t.number)
        outcomes, expected = [], {}
        for t in tests:        # the student's renders are all done: now the expected side
            expected[t.number] = exp = expected_terms(t)
            oc = evaluate(t, runs[t.number], exp)
            if oc.status == "ok" and not oc.passed:
                oc.extra["diagnoses"] = diagnose(code, t, oc, exp)
            outcomes.append(oc)
    finally:
        facts = code.close()   # the student's process tree is gone before anything is reported
    integrity = integrity_verdict(facts, source)
    artifacts, entries = {}, []
    for oc in outcomes:
        exp = expected[oc.test.number]
        oc.integrity = [text for w, text in facts["refusals"] if w == oc.test.number]
        oc.printed = printed.of({oc.test.number})
        artifacts.update({f"{artifacts_dir}/{oc.test.number}/{k}.png": img
                          for k, img in _pictures(oc, exp).items()})
        n_ungraded = int((exp["ungraded"] & (exp["face"] >= 0)).sum())
        entries.append(test_entry(oc, test_markdown(oc, exp, n_ungraded, limits)))
    return finish_report(a, submission, entries, outcomes, code, integrity, limits, artifacts,
                         t0, printed)
