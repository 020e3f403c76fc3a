"""What one grading hands back, for every assignment: results.json in Gradescope's format,
results.md (the same, readable), the PNG pictures of a local grading — and the results that are
not a grade.

What a student sees before the due date (Gradescope shows the top-level ``output`` and the tests
whose ``visibility`` allows it): the top-level output names, scores and totals the VISIBLE tests
only, quotes only what the code printed or had refused while importing and in visible tests,
and says how many tests (and points) are graded after the due date. Each hidden test's own entry
(``"visibility": "after_due_date"``) holds everything about it. ``extra_data`` (stored, never
shown to students) keeps the whole integrity record for the TA.

Results that are not a grade: ``failed_results`` (nothing could be graded: no file, a file
that cannot be read, the grader itself failed — every test 0 with the reason) and
``unavailable_results`` (this machine cannot run the sandbox: NO score at all and a request to
tell the TA; see docs/grading.md for how Gradescope treats it).
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from . import compare as C
from .sandbox import Limits, walls_line
from .text import code_block, md

#: Largest results.json (bytes); test outputs are shortened (with a note) to fit.
MAX_RESULTS_BYTES = 1 << 20
#: Exit status of ``explorer grade`` when this machine cannot run the sandbox (EX_TEMPFAIL):
#: nothing was graded, no score was written.
UNAVAILABLE_EXIT = 75


@dataclass
class TestOutcome:
    """One test graded. ``status``: ok | error | timeout | crash | not_run; ``checks``: the
    CheckResults in order; ``first_failure`` / ``worst``: the first failing check and its worst
    pixel (x, y); ``expected`` / ``got`` / ``wrong``: buffers by check name; ``run``: the
    student's ``sandbox.TestRun``; ``integrity``: what the sandbox refused during this test;
    ``printed``: what the code printed during it; ``extra``: the assignment's own findings."""

    test: object
    status: str
    checks: list = field(default_factory=list)
    error: dict = field(default_factory=dict)
    worst: tuple | None = None
    first_failure: C.CheckResult | None = None
    mistake: object = None
    expected: dict = field(default_factory=dict)
    got: dict = field(default_factory=dict)
    wrong: dict = field(default_factory=dict)
    run: object = None
    integrity: list = field(default_factory=list)
    printed: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def score(self) -> float:
        return round(sum(c.score for c in self.checks), 3)

    @property
    def passed(self) -> bool:
        return self.status == "ok" and all(c.passed for c in self.checks)


@dataclass
class Report:
    """Everything one grading produced. ``results``: the results.json dict; ``artifacts``:
    {relative path: (H, W, 3) uint8 image} to write next to it (a local grading's pictures);
    ``outcomes`` per test; ``markdown``: results.md."""

    results: dict
    artifacts: dict
    outcomes: list
    markdown: str = ""

    def write(self, out_json: Path, pictures: bool = True) -> None:
        """Write the pictures (unless ``pictures`` is False: Gradescope shows students only
        results.json), results.md and results.json (last), each atomically."""
        from PIL import Image

        out_json = Path(out_json)
        out_json.parent.mkdir(parents=True, exist_ok=True)
        for rel, img in (self.artifacts.items() if pictures else ()):
            p = out_json.parent / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            tmp = p.with_name(".tmp-" + p.name)
            Image.fromarray(img).save(tmp, format="PNG", compress_level=1)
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


# ---------------------------------------------------------------------------------------------
def test_entry(oc: TestOutcome, output: str) -> dict:
    """The results.json entry of one graded test."""
    t = oc.test
    entry = {"number": t.number, "name": f"{t.number} {t.name}", "score": oc.score,
             "max_score": t.max_score, "status": "passed" if oc.passed else "failed",
             "output": output, "output_format": "md", "visibility": t.visibility,
             "extra_data": {"sandbox_status": oc.status}}
    if oc.integrity:
        entry["extra_data"].update(integrity="flagged", refused=oc.integrity[:10])
    return entry


def finish_report(a, submission, entries, outcomes, code, integrity, limits, artifacts, t0,
                  printed) -> Report:
    """The Report of a graded submission from its test entries (any assignment): score,
    summary (visible tests only), results.json (bounded) and results.md. ``printed``: the
    ``student.Printed`` of the run."""
    score = round(sum(e["score"] for e in entries), 3)
    max_score = float(sum(oc.test.max_score for oc in outcomes))
    summary = summary_markdown(a, submission, outcomes, code, integrity, limits, printed)
    results = {"score": score, "max_score": max_score,
               "execution_time": round(time.monotonic() - t0, 2),
               "output": summary, "output_format": "md", "test_output_format": "md",
               "stdout_visibility": "hidden", "visibility": "visible", "tests": entries,
               "extra_data": {"integrity": integrity}}
    bound_results(results)
    by_number = {}
    for rel in artifacts:
        by_number.setdefault(rel.split("/")[1], []).append(rel)
    sections = []
    for e in results["tests"]:
        when = "" if e["visibility"] == "visible" else ", shown after the due date"
        pics = by_number.get(e["number"])
        files = ("\n\nPictures (yours, expected, difference): "
                 + ", ".join(f"`{p}`" for p in pics)) if pics else ""
        sections.append(f"## {e['name']} — {e['score']:g} / {e['max_score']:g}{when}\n\n"
                        f"{e['output']}{files}")
    md_text = (f"{results['output']}\n\nTotal of every test graded: **{score:g} / "
               f"{max_score:g}**.\n\n" + "\n\n---\n\n".join(sections))
    return Report(results, artifacts, outcomes, md_text)


def _integrity_lines(integrity, visible) -> list[str]:
    if integrity["verdict"] == "clean":
        return ["Integrity: clean (the sandbox refused nothing)."]
    shown = [t for w, t in integrity.get("refusals", []) if w == "import" or w in visible]
    later = len(integrity.get("refusals", [])) - len(shown)
    parts = []
    if shown:
        parts.append(f"the sandbox refused {len(shown)} operation(s): "
                     + "; ".join(md(t, 300) for t in sorted(set(shown))[:5]))
    parts += [md(r, 600) for r in integrity.get("other", [])]
    if later:
        parts.append(f"{later} more refusal(s) in tests graded after the due date (shown "
                     f"with them)")
    tests = [t for t in integrity.get("tests", []) if t in visible]
    where = ", ".join(tests) or "—"
    return ["**Integrity: FLAGGED** — " + "; ".join(parts) + f". Tests affected: {where}"
            + (" (and the import of the file)" if integrity.get("at_import") else "")
            + ". The sandbox refused every one of these operations; a TA should look at this "
              "submission."]


def summary_markdown(a, submission, outcomes, code, integrity, limits, printed) -> str:
    """The top-level output: what a student sees before the due date (visible tests only)."""
    shown = [oc for oc in outcomes if oc.test.visibility == "visible"]
    later = [oc for oc in outcomes if oc.test.visibility != "visible"]
    visible = {oc.test.number for oc in shown}
    got = round(sum(oc.score for oc in shown), 3)
    out_of = sum(oc.test.max_score for oc in shown)
    head = f"Submission {md(submission.name, 200)}: **{got:g} / {out_of:g}**"
    if later:
        head += (f" in the {len(shown)} tests shown now; {len(later)} more test(s) "
                 f"({sum(oc.test.max_score for oc in later):g} points) are graded after the "
                 f"due date and shown then.")
    else:
        head += "."
    lines = [f"# {a.title}", head] + _integrity_lines(integrity, visible)
    if integrity.get("sandbox"):
        lines.append(md(walls_line(integrity["sandbox"]), 600))
    table = ["| test | | score |", "|---|---|---|"]
    for oc in shown:
        mark = "✓" if oc.passed else ("✗" if oc.status == "ok" else "⚠ " + oc.status)
        table.append(f"| {oc.test.number} {oc.test.name} | {mark} | {oc.score:g} / "
                     f"{oc.test.max_score:g} |")
    if shown:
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
    for oc in shown:
        if oc.run is not None and oc.status in ("timeout", "crash"):
            lines.append(f"Note: test {oc.test.number}: {md(oc.error.get('message', ''))}; "
                         "a new process was started for the remaining tests.")
    out = printed.of({"import"} | visible)
    if out or code.output_dropped:
        lines.append(f"Output printed by your code while importing and in the tests shown "
                     f"(the first {len(out.encode())} bytes"
                     + (f"; {code.output_dropped} more bytes not kept" if code.output_dropped
                        else "")
                     + "):\n\n" + code_block(out, 2000))
    lines.append(f"Limits: {limits.test_seconds:g} s per test, {limits.import_seconds:g} s for "
                 f"the import, {limits.total_seconds:g} s in all, {limits.memory_mb} MB of "
                 f"memory; only NumPy and the standard library can be imported.")
    return "\n\n".join(lines)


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
        pic = cut.rfind("![")
        if pic >= 0 and ")" not in cut[pic:]:  # never leave half a picture
            cut = cut[:pic]
        big["output"] = cut + note


# ---------------------------------------------------------------------------------------------
def failed_report(a, tests, message, t0) -> Report:
    """Every test 0 with ``message`` (nothing could be graded)."""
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
    from .assignments import get

    try:
        a = get(assignment)
        return failed_report(a, a.tests, message, time.monotonic()).results
    except ValueError:
        return {"score": 0.0, "max_score": 0.0, "execution_time": 0, "output": message,
                "tests": []}


def unavailable_results(reason: str) -> dict:
    """results.json when this machine cannot run the sandbox: no score anywhere (neither at the
    top nor on a test), one informational failed entry, and a request to tell the TA."""
    text = ("**Your submission was not graded**: the autograder could not start its sandbox "
            "on the grading machine. This is a problem of the grading set-up, not of your "
            "code, and it gives no score. Please tell your TA (for them: "
            f"{md(reason, 500)}).")
    return {"output": text, "output_format": "md", "stdout_visibility": "hidden",
            "visibility": "visible",
            "tests": [{"name": "The autograder could not run", "status": "failed",
                       "output": text, "output_format": "md", "visibility": "visible"}],
            "extra_data": {"not_graded": "infrastructure", "reason": str(reason)[:2000],
                           "integrity": {"verdict": "not graded", "reasons": [str(reason)]}}}


def error_text(oc: TestOutcome, limits: Limits) -> str:
    """Markdown for a test whose render did not finish (an error, a time-out, a crash)."""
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
        lines.append("Never exit the interpreter from your function: return the array.")
    elif oc.status == "timeout":
        lines.append("Is there a loop that never ends, or a Python loop over every point? "
                     "Vectorise with NumPy.")
    if e.get("lineno"):
        lines.append(f"Line {int(e['lineno'])} of your file.")
    if e.get("traceback"):
        lines.append("Where, in your code:\n\n" + code_block(e["traceback"], 3000))
    lines.append("This test scores 0: it could not be compared with the expected result.")
    return "\n\n".join(lines)


def printed_text(oc: TestOutcome) -> str:
    """What the code printed during this test (for a hidden test's own entry)."""
    if not oc.printed:
        return ""
    return "Printed by your code during this test:\n\n" + code_block(oc.printed, 1500)
