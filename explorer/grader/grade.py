"""Grade one submission: sandboxed student renders, expected renders, checks, feedback, results.json.

Order of events (so the submission never sees what it is compared with):
1. the sandbox child imports the submission and renders every test scene with the student's
   functions, sending back only their buffers;
2. only then does this process render the expected buffers with the engine's own stages, compare
   check by check, and pick the worst pixel of each failing test;
3. the child (still the student's process) tells the story of those pixels with the student's
   functions; then it is killed;
4. results.json (Gradescope's format) and the artifacts (PNG) are written.
"""
from __future__ import annotations

import json
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline import render

from . import assignments as A
from . import compare as C
from .mistakes import candidates
from .sandbox import Limits, run_tests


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


@dataclass
class TestOutcome:
    test: A.GradingTest
    status: str                       # sandbox status: ok | error | timeout | crash | not_run
    checks: list = field(default_factory=list)
    error: dict = field(default_factory=dict)
    worst: tuple | None = None        # (x, y) of the first failing check
    first_failure: C.CheckResult | None = None
    mistake: object = None
    expected: dict = field(default_factory=dict)
    got: dict = field(default_factory=dict)
    wrong: dict = field(default_factory=dict)

    @property
    def score(self) -> float:
        return round(sum(c.score for c in self.checks), 3)

    @property
    def passed(self) -> bool:
        return self.status == "ok" and all(c.passed for c in self.checks)


def evaluate(test: A.GradingTest, got: dict, exp_frame) -> TestOutcome:
    """Compare the student's buffers with the expected frame, check by check in stage order."""
    spec = _buffer_spec(test)
    expected = frame_buffers(exp_frame, spec)
    relevant = (expected["face"] >= 0) | (got["face"] >= 0)
    out = TestOutcome(test, "ok", expected=expected, got=got)
    order = {b: i for i, b in enumerate(A.BUFFER_ORDER)}
    for check in sorted(test.checks, key=lambda c: order[A.buffer_kind(c.buffer)]):
        res, wrong = C.compare(check.buffer, check.points, expected[check.buffer],
                               got[check.buffer], relevant)
        if not res.passed:
            res.symptom = C.symptom(check.buffer, expected[check.buffer], got[check.buffer],
                                    wrong, expected, got)
            out.wrong[check.buffer] = wrong
            if out.first_failure is None:
                out.first_failure, out.worst = res, res.worst
        out.checks.append(res)
    if out.first_failure is not None:
        out.mistake = _match_mistake(test, got)
    return out


def _match_mistake(test, got):
    """The catalogued mistake (of the test's stages) whose render reproduces EVERY checked
    buffer of the student's (and the coverage), or None."""
    names = sorted({c.buffer for c in test.checks} | {"coverage", "face"})
    for m in candidates(test.stages):
        try:
            b = frame_buffers(render_test(test, m.overrides), names)
        except Exception:
            continue
        relevant = (b["face"] >= 0) | (got["face"] >= 0)
        if all(C.compare(n, 1.0, b[n], got[n], relevant)[0].passed for n in names):
            return m
    return None


# ---------------------------------------------------------------------------------------------
def _engine_imports(path: Path) -> list[str]:
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return []
    return sorted(set(re.findall(r"^\s*(?:from|import)\s+((?:pipeline|explorer)\b[\w.]*)", text,
                                 flags=re.M)))


@dataclass
class Report:
    """Everything one grading produced. ``results``: the results.json dict; ``artifacts``:
    {relative path: (H, W, 3) uint8 image} to write next to it; ``outcomes`` per test."""

    results: dict
    artifacts: dict
    outcomes: list
    markdown: str = ""

    def write(self, out_json: Path) -> None:
        """Write results.json, results.md and the artifacts (relative to results.json)."""
        from explorer.visualize import save_png

        out_json = Path(out_json)
        out_json.parent.mkdir(parents=True, exist_ok=True)
        for rel, img in self.artifacts.items():
            p = out_json.parent / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            save_png(img, p, compress_level=1)
        tmp = out_json.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.results, indent=2))
        tmp.replace(out_json)
        out_json.with_suffix(".md").write_text(self.markdown)


def grade(submission, assignment: str, *, limits: Limits | None = None, visible_only=False,
          artifacts_dir: str = "artifacts", only=None) -> Report:
    """Grade ``submission`` (a .py file) for ``assignment``; nothing is written (see
    ``Report.write``). ``only``: optional list of test numbers."""
    if assignment == "shader":   # a fragment shader: its own runner (shader_hw.py)
        from .shader_hw import grade_shader

        return grade_shader(submission, limits=limits, visible_only=visible_only,
                            artifacts_dir=artifacts_dir, only=only)
    t0 = time.monotonic()
    a = A.get(assignment)
    submission = Path(submission)
    tests = [t for t in a.tests if (not visible_only or t.visibility == "visible")
             and (only is None or t.number in only)]
    jobs = []
    for t in tests:
        jobs.append({"number": t.number, "stages": t.stages, "scene": A.build(t.scene),
                     "render": t.render_kwargs(), "buffers": _buffer_spec(t)})
    outcomes: dict = {}
    expected_frames: dict = {}

    def after_tests(runs):
        # The submission's renders are done: only now compute the expected side.
        requests = []
        for t in tests:
            expected_frames[t.number] = render_test(t)
            run = runs.get(t.number)
            if run is None or run.status != "ok":
                continue
            oc = evaluate(t, run.buffers, expected_frames[t.number])
            outcomes[t.number] = oc
            if oc.worst is not None:
                requests.append((t.number, *oc.worst))
        return requests

    try:
        sb = run_tests(submission, a.stages, jobs, limits, explain=after_tests)
    except Exception as exc:  # the grader itself failed: still a valid results.json
        return _failed_report(a, tests, f"the grader failed: {type(exc).__name__}: {exc}", t0)

    for t in tests:
        run = sb.runs.get(t.number)
        if t.number not in outcomes:
            outcomes[t.number] = TestOutcome(t, run.status if run else "not_run",
                                             error=run.error if run else {"message": "not run"})
    ordered = [outcomes[t.number] for t in tests]
    artifacts = {}
    test_entries = []
    for oc in ordered:
        arts = _artifacts(oc, expected_frames.get(oc.test.number), artifacts_dir)
        artifacts.update(arts)
        story_key = f"{oc.test.number}:{oc.worst[0]}:{oc.worst[1]}" if oc.worst else None
        text = test_markdown(a, oc, expected_frames.get(oc.test.number),
                             sb.stories.get(story_key) if story_key else None, list(arts))
        test_entries.append({
            "number": oc.test.number, "name": f"{oc.test.number} {oc.test.name}",
            "score": oc.score, "max_score": oc.test.max_score,
            "status": "passed" if oc.passed else "failed", "output": text,
            "output_format": "md", "visibility": oc.test.visibility})
    score = round(sum(e["score"] for e in test_entries), 3)
    max_score = float(sum(t.max_score for t in tests))
    summary = summary_markdown(a, submission, ordered, sb, score, max_score,
                               _engine_imports(submission))
    results = {"score": score, "max_score": max_score,
               "execution_time": round(time.monotonic() - t0, 2),
               "output": summary, "output_format": "md", "test_output_format": "md",
               "stdout_visibility": "hidden", "visibility": "visible", "tests": test_entries}
    md = summary + "\n\n" + "\n\n---\n\n".join(
        f"## {e['name']} — {e['score']:g} / {e['max_score']:g} ({e['visibility']})\n\n"
        f"{e['output']}" for e in test_entries)
    return Report(results, artifacts, ordered, md)


def _failed_report(a, tests, message, t0) -> Report:
    entries = [{"number": t.number, "name": f"{t.number} {t.name}", "score": 0.0,
                "max_score": t.max_score, "status": "failed", "output": message,
                "output_format": "md", "visibility": t.visibility} for t in tests]
    results = {"score": 0.0, "max_score": float(sum(t.max_score for t in tests)),
               "execution_time": round(time.monotonic() - t0, 2), "output": message,
               "output_format": "md", "test_output_format": "md", "tests": entries}
    return Report(results, {}, [], message)


def failed_results(assignment: str, message: str) -> dict:
    """A valid results.json for when grading could not even start."""
    try:
        a = A.get(assignment)
        return _failed_report(a, a.tests, message, time.monotonic()).results
    except ValueError:
        return {"score": 0.0, "max_score": 0.0, "execution_time": 0, "output": message,
                "tests": []}


# ---------------------------------------------------------------------------------------------
def _artifacts(oc: TestOutcome, exp_frame, root: str) -> dict:
    """{relative path: uint8 image}: the student's image, the expected image and the difference
    heatmap, plus the same three for the first failing buffer."""
    if not oc.got or exp_frame is None:
        return {}
    from .images import buffer_pictures

    d = f"{root}/{oc.test.number}"
    out = {}
    pics = buffer_pictures("color", oc.expected["color"], oc.got["color"],
                           oc.expected["face"] >= 0, oc.got["face"] >= 0)
    for k, img in pics.items():
        out[f"{d}/{k}.png"] = img
    ff = oc.first_failure
    if ff is not None and ff.buffer != "color":
        pics = buffer_pictures(ff.buffer, oc.expected[ff.buffer], oc.got[ff.buffer],
                               oc.expected["face"] >= 0, oc.got["face"] >= 0)
        safe = ff.buffer.replace("[", "").replace("]", "")
        for k, img in pics.items():
            out[f"{d}/{safe}-{k}.png"] = img
    return out


def _error_text(oc: TestOutcome) -> str:
    e = oc.error or {}
    kind = {"timeout": "Time limit", "crash": "Your code ended the process",
            "not_run": "Not run", "error": "Error"}.get(oc.status, "Error")
    lines = [f"**{kind}.** {e.get('message', '')}"]
    if e.get("kind") == "not_implemented":
        lines = [f"**Not implemented yet.** {e.get('message', '')} — this test needs "
                 f"{', '.join(f'`{s}`' for s in oc.test.stages)}."]
    elif e.get("kind") == "memory":
        lines.append("The sandbox limits the memory of your code; allocate only what the "
                     "arrays you are given need.")
    elif e.get("kind") == "exit":
        lines.append("Never exit the interpreter from a stage function: return the array.")
    elif oc.status == "timeout":
        lines.append("Is there a loop that never ends, or a Python loop over every point? "
                     "Vectorise with NumPy.")
    if e.get("traceback"):
        tb = re.sub(r'File "[^"]*/submission/', 'File "', e["traceback"])
        lines.append("Where, in your code:\n\n```\n" + tb + "\n```")
    lines.append("This test scores 0: it could not be compared with the expected result.")
    return "\n\n".join(lines)


def test_markdown(a, oc: TestOutcome, exp_frame, got_story, artifact_paths) -> str:
    t = oc.test
    W, H = t.size
    head = [f"*{t.about}*",
            f"Scene `{t.scene}`, mode `{t.mode}`, {W}x{H}"
            + (f", specular `{t.specular}`" if a.name == "shading" else "")
            + f"; your functions plugged in: {', '.join(f'`{s}`' for s in t.stages)}."]
    if oc.status != "ok":
        return "\n\n".join(head + [_error_text(oc)])
    rows = ["| check (in pipeline order) | result | points |", "|---|---|---|"]
    for c in oc.checks:
        if c.passed:
            res = f"✓ all {c.n_relevant} pixels within tolerance"
        else:
            res = (f"✗ {c.n_wrong} of {c.n_relevant} pixels wrong "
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
        if oc.worst is not None and exp_frame is not None:
            x, y = oc.worst
            story = exp_frame.explain(x, y).to_dict()
            note = "" if got_story and "error" not in got_story else \
                "\n\n(your functions' side of this pixel was not available)"
            extra = (" For \"got\", h and r are computed from YOUR l (your own h/r stay inside "
                     "your function); the terms are what your functions returned."
                     if a.name == "shading" else "")
            parts.append(f"**Worst pixel: ({x}, {y})** (column, row from the top), where "
                         f"`{ff.buffer}` differs most: expected {C.fmt(oc.expected[ff.buffer][y, x])}"
                         f", got {C.fmt(oc.got[ff.buffer][y, x])}. Everything that made it, "
                         f"expected versus yours (✗ = differs):{extra}\n\n"
                         + C.story_table(story, got_story, a.name) + note)
        parts.append("Credit: a check earns full points when every pixel is within "
                     "tolerance, otherwise half its points times the share of right pixels.")
    if artifact_paths:
        parts.append("Pictures: " + ", ".join(f"`{p}`" for p in artifact_paths)
                     + " (student = yours, expected = the engine's, diff = heatmap: black "
                       "equal, red → white growing error; cyan/magenta covered in only one).")
    return "\n\n".join(parts)


def summary_markdown(a, submission, outcomes, sb, score, max_score, engine_imports) -> str:
    lines = [f"# {a.title}", f"Submission `{submission.name}`: **{score:g} / {max_score:g}**.",
             "| test | | score | visibility |", "|---|---|---|---|"]
    for oc in outcomes:
        mark = "✓" if oc.passed else ("✗" if oc.status == "ok" else "⚠ " + oc.status)
        lines.append(f"| {oc.test.number} {oc.test.name} | {mark} | {oc.score:g} / "
                     f"{oc.test.max_score:g} | {oc.test.visibility} |")
    lines = lines[:2] + ["\n".join(lines[2:])]
    missing = [s for s in a.stages if s not in sb.found]
    if sb.import_error:
        tb = sb.import_error.get("full_traceback") or sb.import_error.get("traceback", "")
        tb = re.sub(r'File "[^"]*/submission/', 'File "', tb)
        lines.append("**Your file could not be imported**: " + sb.import_error["message"]
                     + (f"\n\n```\n{tb[-2500:]}\n```" if tb else ""))
    elif missing:
        lines.append("Functions not found in your file: "
                     + ", ".join(f"`{m}`" for m in missing) + ".")
    if engine_imports:
        lines.append("**Note for the TA:** this submission imports "
                     + ", ".join(f"`{m}`" for m in engine_imports)
                     + " (the engine that computes the expected results).")
    for note in sb.notes:
        lines.append(f"Note: {note}.")
    if sb.output or sb.output_dropped:
        lines.append("Output printed by your code (first "
                     f"{len(sb.output.encode())} bytes"
                     + (f"; {sb.output_dropped} more bytes not kept" if sb.output_dropped else "")
                     + "):\n\n```\n" + sb.output[:2000].replace("```", "'''") + "\n```")
    return "\n\n".join(lines)
