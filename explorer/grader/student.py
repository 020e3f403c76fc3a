"""The student's side of one grading, shared by every assignment: the submission's text, its
sandbox (started, checked to be the student's and not the machine's failure, closed), what it
printed test by test, and the integrity verdict.

- ``read_source(path)``: the text (bounded), read once from the caller's private copy;
- ``start(source, filename, stages, limits)``: ``StudentCode`` (grader/sandbox.py), the module
  imported in its sandbox. When that import "crashed", an EMPTY module is started the same way:
  if it dies too, the machine cannot run a box (a temporary folder the box's user cannot enter,
  a missing interpreter, isolation that cannot be set up) and ``SandboxUnavailable`` is raised —
  an operator's problem, never a score;
- ``Printed``: the output the code printed, cut at the end of the import and of every test, so a
  hidden test's prints are shown only with that test (they may hold the hidden scene's data);
- ``integrity_verdict(facts, source)``: clean or flagged, from the sandbox's refusal log (which
  the code cannot take back), tampering, survivors and the source itself.
"""
from __future__ import annotations

import ast
import re
import tempfile

from explorer.sandbox import Sandbox, SandboxError, SandboxUnavailable, UserCodeError

from .sandbox import Limits, StudentCode

#: Largest submission file read.
MAX_SOURCE_BYTES = 1 << 20


def read_source(path) -> str:
    """The submission's text (at most MAX_SOURCE_BYTES, decoded leniently)."""
    with open(path, "rb") as f:
        data = f.read(MAX_SOURCE_BYTES + 1)
    if len(data) > MAX_SOURCE_BYTES:
        raise ValueError(f"the file is larger than {MAX_SOURCE_BYTES >> 10} KB")
    return data.decode("utf-8", "replace")


def check_machine(limits: Limits) -> None:
    """Start a box with an empty module; ``SandboxUnavailable`` if that fails (then no failure
    of a submission's box can be blamed on the submission)."""
    try:
        Sandbox("", filename="empty.py", limits=limits.sandbox()).close()
    except SandboxUnavailable:
        raise
    except UserCodeError:  # an empty module cannot raise: the box works
        return
    except SandboxError as exc:
        raise SandboxUnavailable(
            f"a sandbox with an EMPTY module cannot start either ({exc}); is the temporary "
            f"folder {tempfile.gettempdir()} reachable by other users (TMPDIR)?") from None


def start(source: str, filename: str, stages, limits: Limits) -> StudentCode:
    """The submission imported in its sandbox; ``SandboxUnavailable`` when the box cannot run
    on this machine at all (see the module docstring)."""
    code = StudentCode(source, filename, stages, limits)
    if code.import_error and code.import_error.get("kind") == "crash":
        check_machine(limits)
    return code


class Printed:
    """What the student's code printed, cut where each test ended (``mark``)."""

    def __init__(self, code: StudentCode):
        self.code = code
        self.marks = [("import", len(code.output))]

    def mark(self, number: str) -> None:
        self.marks.append((number, len(self.code.output)))

    def of(self, numbers) -> str:
        """The output printed during the import (``"import"``) and the tests ``numbers``."""
        text, start, out = self.code.output, 0, []
        for where, end in self.marks:
            if where in numbers:
                out.append(text[start:end])
            start = end
        return "".join(out)


# ---------------------------------------------------------------------------------------------
_SUSPECT_STRING = re.compile(r"^(pipeline|explorer)(\.[\w.]*)?$|_reference\.py|"
                             r"(^|/)(pipeline|explorer)/|results\.json|summary\.csv")


def engine_mentions(source: str) -> list[int]:
    """Line numbers where the code (not its comments or docstrings) imports the engine's
    packages, names them or the grader's files in a string, or reaches into ``sys.modules``:
    a hint for the TA (the sandbox refuses every such attempt anyway)."""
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
    """{"verdict": "clean" | "flagged", "reasons": [...], "tests": [...], "at_import",
    "refusals": [(test or "import", text)], "other": [reasons that are not refusals]} from
    the sandbox's facts (refusal log, tampering, survivors) and the source."""
    refusals = list(facts.get("refusals", []))
    other = []
    if facts.get("forged_replies"):
        other.append(f"the submission wrote {facts['forged_replies']} reply frame(s) of its "
                     "own on the sandbox's reply pipe (forged answers; refused)")
    if facts.get("log_closed"):
        other.append("the submission closed the sandbox's refusal log")
    if facts.get("survivors"):
        other.append(f"{len(facts['survivors'])} process(es) of the submission survived "
                     "SIGKILL")
    lines = engine_mentions(source)
    if lines:
        other.append("the code names the engine's packages, the grader's files or "
                     "sys.modules on line(s) " + ", ".join(map(str, lines)))
    reasons = []
    if facts.get("refusal_count"):
        shown = "; ".join(sorted({t for _, t in refusals})[:5])
        reasons.append(f"the sandbox refused {facts['refusal_count']} operation(s): {shown}")
    reasons += other
    tests = {where for where, _ in refusals}
    return {"verdict": "flagged" if reasons else "clean", "reasons": reasons,
            "tests": sorted(t for t in tests if t != "import"), "at_import": "import" in tests,
            "refusals": [[w, t] for w, t in refusals[:200]], "other": other,
            "sandbox": facts.get("walls")}
