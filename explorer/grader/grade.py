"""Grade one submission: the engine here, the student's functions in a sandbox, checks, feedback.

Order of events:
1. the submission's text is read once (from the caller's private copy) and imported in a
   sandbox (explorer.sandbox: no project imports, no project files, its own uid when root);
2. every test scene is rendered HERE with the student's stages plugged in as proxies to that
   sandbox (sandbox.py): the student's code sees only the arrays each stage is given;
3. then the expected buffers are rendered with the engine's own stages, compared check by check
   in pipeline order, the catalogued mistakes are tried (trusted renders) and, where a
   diagnosis needs it, the student's own function is tried with the mistake undone;
4. the sandbox is closed and its whole process tree checked gone; the integrity verdict is
   made from what the sandbox refused (its refusal log), whether the log was tampered with and
   whether anything survived;
5. only then is the report built: every student-provided string escaped (text.py), the
   pixel story told from the student's OWN buffers and calls, results.json bounded to 1 MB.
   ``Report.write`` writes it atomically.
"""
from __future__ import annotations

import json
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline import render

from . import assignments as A
from . import compare as C
from .mistakes import candidates
from .sandbox import Limits, StudentCode, walls_line
from .text import code_block, md

#: Largest results.json (bytes); test outputs are shortened (with a note) to fit.
MAX_RESULTS_BYTES = 1 << 20
#: Largest submission file read.
MAX_SOURCE_BYTES = 1 << 20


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
    status: str                       # ok | error | timeout | crash | not_run
    checks: list = field(default_factory=list)
    error: dict = field(default_factory=dict)
    worst: tuple | None = None        # (x, y) of the first failing check
    first_failure: C.CheckResult | None = None
    mistake: object = None
    expected: dict = field(default_factory=dict)
    got: dict = field(default_factory=dict)
    wrong: dict = field(default_factory=dict)
    run: object = None                # sandbox.TestRun (the student's frame and calls)
    integrity: list = field(default_factory=list)  # what the sandbox refused during this test

    @property
    def score(self) -> float:
        return round(sum(c.score for c in self.checks), 3)

    @property
    def passed(self) -> bool:
        return self.status == "ok" and all(c.passed for c in self.checks)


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
    """The catalogued mistake that explains the student's buffers, or None. Claimed only when
    the evidence distinguishes it: the mistake's render reproduces EVERY checked buffer of the
    student's, it differs from the expected one where the student's does, and — when its
    buffers are degenerate (nothing covered, a term zero everywhere), where many bugs look
    alike — undoing the mistake on the student's own function gives the expected result."""
    names = sorted({c.buffer for c in test.checks} | {"coverage", "face"}
                   | set(_buffer_spec(test)))
    failing = [c.buffer for c in oc.checks if not c.passed]
    got, expected = oc.got, oc.expected
    relevant = (expected["face"] >= 0) | (got["face"] >= 0)
    for m in candidates(test.stages):
        try:
            b = frame_buffers(render_test(test, m.overrides), names)
        except Exception:  # noqa: BLE001 — a catalogue entry that does not apply here
            continue
        if not _same(test, b, got, names, expected):
            continue
        if _same(test, b, expected, failing, expected):
            continue  # the mistake changes nothing the student got wrong
        if any(_degenerate(n, b[n], relevant) for n in failing):
            if not m.undo or code is None:
                continue
            run = code.render(test, A.build(test.scene), extra=m.undo)
            if run.status != "ok" or not _same(test, frame_buffers(run.frame, names),
                                               expected, names, expected):
                continue
        return m
    return None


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


# ---------------------------------------------------------------------------------------------
_SUSPECT_STRING = re.compile(r"^(pipeline|explorer)(\.[\w.]*)?$|_reference\.py|"
                             r"(^|/)(pipeline|explorer)/|results\.json|summary\.csv")


def engine_mentions(source: str) -> list[int]:
    """Line numbers where the code (not its comments or docstrings) imports the engine's
    packages, names them or the grader's files in a string, or reaches into ``sys.modules``:
    a hint for the TA (the sandbox refuses every such attempt anyway)."""
    import ast

    try:
        tree = ast.parse(source)
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        return []
    lines = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            if any(a.name.split(".")[0] in ("pipeline", "explorer", "tests") for a in node.names):
                lines.add(node.lineno)
        elif isinstance(node, ast.ImportFrom):
            if (node.module or "").split(".")[0] in ("pipeline", "explorer", "tests"):
                lines.add(node.lineno)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            if len(node.value) < 300 and _SUSPECT_STRING.search(node.value):
                lines.add(node.lineno)
        elif isinstance(node, ast.Attribute) and node.attr == "modules" and isinstance(
                node.value, ast.Name) and node.value.id == "sys":
            lines.add(node.lineno)
    return sorted(lines)[:20]


def integrity_verdict(facts: dict, source: str) -> dict:
    """{"verdict": "clean" | "flagged", "reasons": [...], "tests": [...]} from the sandbox's
    facts (refusal log, tampering, survivors) and the source."""
    reasons, tests = [], set()
    for where, text in facts.get("refusals", []):
        tests.add(where)
    if facts.get("refusal_count"):
        shown = "; ".join(sorted({t for _, t in facts["refusals"]})[:5])
        reasons.append(f"the sandbox refused {facts['refusal_count']} operation(s): {shown}")
    if facts.get("forged_replies"):
        reasons.append(f"the submission wrote {facts['forged_replies']} reply frame(s) of its "
                       "own on the sandbox's reply pipe (forged answers; refused)")
    if facts.get("log_closed"):
        reasons.append("the submission closed the sandbox's refusal log")
    if facts.get("survivors"):
        reasons.append(f"{len(facts['survivors'])} process(es) of the submission survived "
                       "SIGKILL")
    lines = engine_mentions(source)
    if lines:
        reasons.append("the code names the engine's packages, the grader's files or "
                       "sys.modules on line(s) " + ", ".join(map(str, lines)))
    return {"verdict": "flagged" if reasons else "clean", "reasons": reasons,
            "tests": sorted(t for t in tests if t != "import"),
            "at_import": "import" in tests, "sandbox": facts.get("walls")}


# ---------------------------------------------------------------------------------------------
@dataclass
class Report:
    """Everything one grading produced. ``results``: the results.json dict; ``artifacts``:
    {relative path: (H, W, 3) uint8 image} to write next to it; ``outcomes`` per test."""

    results: dict
    artifacts: dict
    outcomes: list
    markdown: str = ""

    def write(self, out_json: Path) -> None:
        """Write the artifacts, results.md and results.json (last), each atomically."""
        from explorer.visualize import save_png

        out_json = Path(out_json)
        out_json.parent.mkdir(parents=True, exist_ok=True)
        for rel, img in self.artifacts.items():
            p = out_json.parent / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            tmp = p.with_name(".tmp-" + p.name)
            save_png(img, tmp, compress_level=1)
            os.replace(tmp, p)
        write_atomic(out_json.with_suffix(".md"), self.markdown.encode())
        write_atomic(out_json, json.dumps(self.results, indent=1).encode())


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary file next to ``path``, flush it to disk, rename it over."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o644)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def read_source(path: Path) -> str:
    """The submission's text (at most MAX_SOURCE_BYTES, decoded leniently)."""
    with open(path, "rb") as f:
        data = f.read(MAX_SOURCE_BYTES + 1)
    if len(data) > MAX_SOURCE_BYTES:
        raise ValueError(f"the file is larger than {MAX_SOURCE_BYTES >> 10} KB")
    return data.decode("utf-8", "replace")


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
    limits = limits or Limits()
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
        runs = {t.number: code.render(t, A.build(t.scene)) for t in tests}
        outcomes, expected_frames = {}, {}
        for t in tests:  # the student's renders are all done: now the expected side
            expected_frames[t.number] = render_test(t)
            run = runs[t.number]
            if run.status != "ok":
                outcomes[t.number] = TestOutcome(t, run.status, error=run.error, run=run)
                continue
            oc = evaluate(t, frame_buffers(run.frame, _buffer_spec(t)), expected_frames[t.number])
            oc.run = run
            if oc.first_failure is not None:
                oc.mistake = match_mistake(t, oc, code)
            outcomes[t.number] = oc
    except Exception as exc:  # noqa: BLE001 — the grader itself failed: still valid results
        if code is not None:
            code.close()
        return _failed_report(a, tests, f"The grader failed: {md(type(exc).__name__)}: "
                                        f"{md(exc)}", t0)
    facts = code.close()  # the whole tree is gone before anything is reported
    integrity = integrity_verdict(facts, source)
    for number in integrity["tests"]:
        if number in outcomes:
            outcomes[number].integrity = [t for w, t in facts["refusals"] if w == number]
    ordered = [outcomes[t.number] for t in tests]
    artifacts, entries = {}, []
    for oc in ordered:
        exp_frame = expected_frames.get(oc.test.number)
        arts = _artifacts(oc, exp_frame, artifacts_dir)
        artifacts.update(arts)
        text = test_markdown(a, oc, exp_frame, list(arts), limits)
        entry = {"number": oc.test.number, "name": f"{oc.test.number} {oc.test.name}",
                 "score": oc.score, "max_score": oc.test.max_score,
                 "status": "passed" if oc.passed else "failed", "output": text,
                 "output_format": "md", "visibility": oc.test.visibility}
        entry["extra_data"] = {"sandbox_status": oc.status}
        if oc.integrity:
            entry["extra_data"].update(integrity="flagged", refused=oc.integrity[:10])
        entries.append(entry)
    return finish_report(a, submission, tests, entries, ordered, code, integrity, limits,
                         artifacts, t0)


def finish_report(a, submission, tests, entries, outcomes, code, integrity, limits, artifacts,
                  t0) -> Report:
    """The Report of a graded submission from its test entries: score, summary, results.json
    (bounded) and results.md (any assignment)."""
    score = round(sum(e["score"] for e in entries), 3)
    max_score = float(sum(t.max_score for t in tests))
    summary = summary_markdown(a, submission, outcomes, code, score, max_score, integrity,
                               limits)
    results = {"score": score, "max_score": max_score,
               "execution_time": round(time.monotonic() - t0, 2),
               "output": summary, "output_format": "md", "test_output_format": "md",
               "stdout_visibility": "hidden", "visibility": "visible", "tests": entries,
               "extra_data": {"integrity": integrity}}
    bound_results(results)
    md_text = results["output"] + "\n\n" + "\n\n---\n\n".join(
        f"## {e['name']} — {e['score']:g} / {e['max_score']:g} ({e['visibility']})\n\n"
        f"{e['output']}" for e in results["tests"])
    return Report(results, artifacts, outcomes, md_text)


def bound_results(results: dict, limit: int = MAX_RESULTS_BYTES) -> None:
    """Shorten the longest outputs (with a note) until results.json is at most ``limit``."""
    def size():
        return len(json.dumps(results, indent=1).encode())

    note = "\n\n*(shortened: results.json is limited to 1 MB)*"
    while size() > limit:
        items = [results] + results.get("tests", [])
        big = max(items, key=lambda d: len(d.get("output", "")))
        text = big.get("output", "")
        if len(text) <= 200:
            break
        keep = max(100, len(text) // 2)
        cut = text[:keep]
        if cut.count("```") % 2:  # never leave a code fence open
            cut = cut[:cut.rindex("```")]
        big["output"] = cut + note


def _failed_report(a, tests, message, t0) -> Report:
    entries = [{"number": t.number, "name": f"{t.number} {t.name}", "score": 0.0,
                "max_score": t.max_score, "status": "failed", "output": message,
                "output_format": "md", "visibility": t.visibility} for t in tests]
    results = {"score": 0.0, "max_score": float(sum(t.max_score for t in tests)),
               "execution_time": round(time.monotonic() - t0, 2), "output": message,
               "output_format": "md", "test_output_format": "md", "tests": entries,
               "extra_data": {"integrity": {"verdict": "not graded", "reasons": [message]}}}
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


def _error_text(oc: TestOutcome, limits: Limits) -> str:
    e = oc.error or {}
    kind = {"timeout": "Time limit", "crash": "Your code ended the process",
            "not_run": "Not run", "error": "Error"}.get(oc.status, "Error")
    lines = [f"**{kind}.** {md(e.get('message', ''))}"]
    if e.get("kind") == "not_implemented":
        lines = [f"**Not implemented yet.** {md(e.get('message', ''))} — this test needs "
                 f"{', '.join(f'`{s}`' for s in oc.test.stages)}."]
    elif e.get("kind") == "memory":
        lines.append(f"The sandbox limits your code to {limits.memory_mb} MB of memory (the "
                     "memory limit); allocate only what the arrays you are given need.")
    elif e.get("kind") == "exit":
        lines.append("Never exit the interpreter from a stage function: return the array.")
    elif oc.status == "timeout":
        lines.append("Is there a loop that never ends, or a Python loop over every point? "
                     "Vectorise with NumPy.")
    if e.get("lineno"):
        lines.append(f"Line {int(e['lineno'])} of your file.")
    if e.get("traceback"):
        lines.append("Where, in your code:\n\n" + code_block(e["traceback"], 3000))
    lines.append("This test scores 0: it could not be compared with the expected result.")
    return "\n\n".join(lines)


def test_markdown(a, oc: TestOutcome, exp_frame, artifact_paths, limits=None) -> str:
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
        return "\n\n".join(head + [_error_text(oc, limits)])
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
    if artifact_paths:
        parts.append("Pictures: " + ", ".join(f"`{p}`" for p in artifact_paths)
                     + " (student = yours, expected = the engine's, diff = heatmap: black "
                       "equal, red → white growing error; cyan/magenta covered in only one).")
    return "\n\n".join(parts)


def summary_markdown(a, submission, outcomes, code, score, max_score, integrity,
                     limits) -> str:
    lines = [f"# {a.title}", f"Submission {md(submission.name, 200)}: **{score:g} / "
             f"{max_score:g}**."]
    if integrity["verdict"] != "clean":
        affected = ", ".join(integrity["tests"]) or "—"
        lines.append("**Integrity: FLAGGED** — " + "; ".join(md(r, 600) for r in
                                                             integrity["reasons"])
                     + f". Tests affected: {affected}"
                     + (" (and the import of the file)" if integrity.get("at_import") else "")
                     + ". The sandbox refused every one of these operations; a TA should look "
                       "at this submission.")
    else:
        lines.append("Integrity: clean (the sandbox refused nothing).")
    if integrity.get("sandbox"):
        lines.append(md(walls_line(integrity["sandbox"]), 600))
    table = ["| test | | score | visibility |", "|---|---|---|---|"]
    for oc in outcomes:
        mark = "✓" if oc.passed else ("✗" if oc.status == "ok" else "⚠ " + oc.status)
        table.append(f"| {oc.test.number} {oc.test.name} | {mark} | {oc.score:g} / "
                     f"{oc.test.max_score:g} | {oc.test.visibility} |")
    lines.append("\n".join(table))
    missing = [s for s in a.stages if s not in code.found]
    if code.import_error:
        e = code.import_error
        where = f" (line {int(e['lineno'])})" if e.get("lineno") else ""
        lines.append(f"**Your file could not be imported**{where}: {md(e['message'])}"
                     + ("\n\n" + code_block(e["traceback"], 2500) if e.get("traceback") else ""))
    elif missing:
        lines.append("Functions not found in your file: "
                     + ", ".join(f"`{m}`" for m in missing) + ".")
    for oc in outcomes:
        run = oc.run
        if run is not None and oc.status in ("timeout", "crash"):
            lines.append(f"Note: test {oc.test.number}: {md(oc.error.get('message', ''))}; "
                         "a new process was started for the remaining tests.")
    out, dropped = code.output, code.output_dropped
    if out or dropped:
        lines.append(f"Output printed by your code (first {len(out.encode())} bytes"
                     + (f"; {dropped} more bytes not kept" if dropped else "") + "):\n\n"
                     + code_block(out, 2000))
    lines.append(f"Limits: {limits.test_seconds:g} s per test, {limits.import_seconds:g} s for "
                 f"the import, {limits.total_seconds:g} s in all, {limits.memory_mb} MB of "
                 f"memory; only NumPy and the standard library can be imported.")
    return "\n\n".join(lines)
