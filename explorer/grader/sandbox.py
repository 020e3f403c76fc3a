"""The student's functions, plugged into the engine from a sandbox (explorer.sandbox).

The engine runs HERE, in the grader's (trusted) process. Each stage the student writes is a
proxy: it sends the stage's arguments (arrays, numbers, a light as a plain record) to the
student's module in a hardened child and returns what the student's function returned. So the
child holds nothing but the student's code and NumPy: no engine, no expected results, no
project files, nothing a submission could borrow, read or forge.

``StudentCode(source, filename, stages, limits)`` starts the child (the import of the module);
``render(test)`` renders one test scene with the student's stages and returns a ``TestRun``
(the student's Frame and buffers, or what went wrong, plus every call made: their arguments and
results, for the pixel story); ``close()`` ends the child and checks nothing of it survived.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from explorer.sandbox import (Sandbox, SandboxBusy, SandboxError, SandboxLimits,
                              SandboxTimeout, SandboxUnavailable, UserCodeError, current_walls)

#: Not the student's doing: the box could not be built (or this machine runs all it may).
#: These propagate out of StudentCode and grade(); they are never a score.
MACHINE_PROBLEMS = (SandboxUnavailable, SandboxBusy)


@dataclass
class Limits:
    """Resource limits of grading one submission (seconds are wall-clock)."""

    memory_mb: int = 1024          # address space of the student's process
    test_seconds: float = 10.0     # one test: every call of the student's functions in it
    import_seconds: float = 10.0   # starting the sandbox and importing the submission
    total_seconds: float = 120.0   # everything, restarts included
    output_bytes: int = 32 << 10   # captured prints kept for the feedback
    result_bytes: int = 64 << 20   # largest reply of one call
    file_bytes: int = 1 << 20      # largest file the student's code may write (in its folder)

    def sandbox(self) -> SandboxLimits:
        return SandboxLimits(memory_mb=int(self.memory_mb), call_seconds=float(self.test_seconds),
                             import_seconds=float(self.import_seconds),
                             cpu_lifetime_seconds=int(self.total_seconds) + 30,
                             file_bytes=int(self.file_bytes), output_bytes=int(self.output_bytes),
                             result_bytes=int(self.result_bytes))


@dataclass
class TestRun:
    """One test rendered with the student's stages. ``status``: ok | error | timeout | crash |
    not_run; ``error``: kind, stage, message, traceback, lineno; ``calls``: [(stage, args,
    result)] of every call the render made (arguments as the engine passed them)."""

    number: str
    status: str
    frame: object = None
    error: dict = field(default_factory=dict)
    calls: list = field(default_factory=list)
    ms: float = 0.0


class _StudentRaised(Exception):
    def __init__(self, stage, err: UserCodeError):
        super().__init__(f"{stage}: {err.message}")
        self.stage, self.err = stage, err


class _SandboxStopped(Exception):
    def __init__(self, stage, err: SandboxError):
        super().__init__(f"{stage}: {err}")
        self.stage, self.err = stage, err


def plain(value):
    """An engine argument as a wire value: arrays and numbers as they are, a light (or any
    dataclass) as a record of its fields (+ ``rgb`` when it has one)."""
    if value is None or isinstance(value, (bool, int, float, str, np.ndarray, np.generic)):
        return value
    if isinstance(value, (list, tuple)):
        return type(value)(plain(v) for v in value)
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if dataclasses.is_dataclass(value):
        out = {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        out["type"] = type(value).__name__
        if isinstance(getattr(type(value), "rgb", None), property):
            out["rgb"] = np.asarray(value.rgb)
        return out
    return np.asarray(value)


def _classify(err: UserCodeError) -> str:
    if err.exc_type == "SystemExit":
        return "exit"
    if "MemoryError" in err.bases:
        return "memory"
    if "NotImplementedError" in err.bases:
        return "not_implemented"
    return "exception"


class StudentCode:
    """The submission, imported once in a sandbox, its stages offered to the engine."""

    def __init__(self, source: str, filename: str, stages, limits: Limits):
        self.limits = limits
        self.stages = tuple(stages)
        self.t0 = time.monotonic()
        self.deadline = self.t0 + limits.total_seconds
        self.box = None
        self.found: list = []
        self.import_error: dict | None = None
        self.test_of_call: list = []   # (first call number, test number) in order
        self._import_facts = None
        try:
            self.box = Sandbox(source, filename=filename, limits=limits.sandbox(),
                               module_name="submission")
            self.found = [s for s in self.stages if self.box.defines(s)]
        except MACHINE_PROBLEMS:
            raise  # this machine cannot run the box: the operator's problem, never a score
        except SandboxError as e:
            self._import_facts = {"refusals": [("import", t) for _, t in
                                               getattr(e, "refusals", [])],
                                  "refusal_count": getattr(e, "refusal_count", 0),
                                  "log_closed": getattr(e, "log_closed", False),
                                  "survivors": getattr(e, "survivors", []), "restarts": 0,
                                  "forged_replies": getattr(e, "forged_replies", 0)}
            self._import_failed(e)

    def _import_failed(self, e):
        limits = self.limits
        if isinstance(e, UserCodeError):
            self.import_error = {"kind": "import", "message": e.message, "lineno": e.lineno,
                                 "traceback": e.traceback_text, "exc_type": e.exc_type}
            self._final_output = (e.output, e.output_dropped)   # printed before it failed
        elif isinstance(e, SandboxTimeout):
            self.import_error = {"kind": "timeout", "message": "importing your file did not "
                                 f"finish within {limits.import_seconds:g} s (a loop at the "
                                 "top level of the file?)", "traceback": ""}
        else:
            self.import_error = {"kind": "crash", "message": f"importing your file ended the "
                                 f"process: {e}", "traceback": ""}

    # ---------------------------------------------------------------------------------------
    def _proxy(self, name, calls, test_deadline):
        box = self.box

        def stage(*args, **kwargs):
            left = min(test_deadline, self.deadline) - time.monotonic()
            if left <= 0:
                raise _SandboxStopped(name, SandboxTimeout(self.limits.test_seconds))
            try:
                out = box.call(name, [plain(a) for a in args],
                               {k: plain(v) for k, v in kwargs.items()}, timeout=left)
            except MACHINE_PROBLEMS:
                raise  # a restart that could not be built: the machine's problem, not a 0
            except UserCodeError as e:
                raise _StudentRaised(name, e) from None
            except SandboxError as e:
                raise _SandboxStopped(name, e) from None
            calls.append((name, args, out))
            return out

        stage.__name__ = name
        return stage

    def run(self, test, draw, seconds=None, needs=()) -> TestRun:
        """``draw(stage)`` with the student's functions: ``stage(name)`` is the proxy of the
        student's function ``name`` (its calls recorded in the run, held to this test's
        deadline); ``draw`` returns the Frame. A TestRun, never an exception for the student's
        sake (``needs``: functions besides ``test.stages`` that must be defined).
        ``SandboxUnavailable`` (this machine cannot run the box) is raised, never a score."""
        run = TestRun(test.number, "ok")
        if self.box is None:
            e = self.import_error or {}
            run.status, run.error = "error", {
                "kind": "import", "message": "the submission could not be imported: "
                + str(e.get("message", "")), "traceback": e.get("traceback", ""),
                "lineno": e.get("lineno")}
            return run
        missing = [s for s in list(test.stages) + list(needs) if s not in self.found]
        if missing:
            run.status = "error"
            run.error = {"kind": "missing", "stage": missing[0], "traceback": "",
                         "message": "your submission does not define "
                                    + ", ".join(f"`{m}`" for m in missing)}
            return run
        if time.monotonic() >= self.deadline:
            run.status = "not_run"
            run.error = {"kind": "not_run", "message": "not run: the submission used up the "
                         f"total time budget of {self.limits.total_seconds:g} s"}
            return run
        seconds = self.limits.test_seconds if seconds is None else seconds
        test_deadline = time.monotonic() + seconds
        self.test_of_call.append((self.box.calls + 1, test.number))
        t0 = time.perf_counter()
        try:
            run.frame = draw(lambda name: self._proxy(name, run.calls, test_deadline))
        except MACHINE_PROBLEMS:
            raise
        except Exception as exc:  # noqa: BLE001 — sorted out below
            cause = exc
            while cause is not None and not isinstance(cause, MACHINE_PROBLEMS):
                cause = cause.__cause__ or cause.__context__
            if cause is not None:
                raise cause from None
            run.status, run.error = self._describe(exc, seconds)
        run.ms = (time.perf_counter() - t0) * 1e3
        return run

    def render(self, test, scene_camera, extra=None, seconds=None) -> TestRun:
        """Render ``test`` with the student's stages (``extra``: {stage: wrapper(fn) -> fn, or
        the name of another of the student's functions to use instead} applied to them, for
        the grader's hypotheses). Never raises for the student's sake."""
        from pipeline import render

        scene, camera = scene_camera

        def draw(stage):
            overrides = {}
            for name in test.stages:
                how = (extra or {}).get(name)
                fn = stage(how) if isinstance(how, str) else stage(name)
                overrides[name] = how(fn) if callable(how) else fn
            return render(scene, camera, overrides=overrides, cache=False,
                          **test.render_kwargs())

        swaps = [v for v in (extra or {}).values() if isinstance(v, str)]
        return self.run(test, draw, seconds, needs=swaps)

    def _describe(self, exc, seconds):
        from pipeline import StageError

        chain, e = [], exc
        while e is not None and len(chain) < 20:
            chain.append(e)
            e = e.__cause__ or e.__context__
        for e in chain:
            if isinstance(e, _StudentRaised):
                err = e.err
                return "error", {"kind": _classify(err), "stage": e.stage,
                                 "message": f"stage '{e.stage}': raised {err.message}",
                                 "traceback": err.traceback_text, "lineno": err.lineno,
                                 "exit_code": err.exit_code}
            if isinstance(e, _SandboxStopped):
                if isinstance(e.err, SandboxTimeout):
                    budget = (f"the total time budget of {self.limits.total_seconds:g} s ran out"
                              if time.monotonic() >= self.deadline else
                              f"timed out after {seconds:g} s (an infinite loop, or far too "
                              f"slow?)")
                    return "timeout", {"kind": "timeout", "stage": e.stage,
                                       "message": f"stage '{e.stage}': {budget}"}
                what = getattr(e.err, "description", str(e.err))
                return "crash", {"kind": "crash", "stage": e.stage,
                                 "message": f"stage '{e.stage}': {what}"}
        stage = exc.stage if isinstance(exc, StageError) else None
        message = str(exc) if stage else (f"{type(exc).__name__}: {exc} (the engine could not "
                                          f"use what your functions returned)")
        return "error", {"kind": "exception", "stage": stage, "message": message[:2000],
                         "traceback": ""}

    # ---------------------------------------------------------------------------------------
    def test_for_call(self, call_number):
        """The test during which call ``call_number`` was made ("import" before any)."""
        found = "import"
        for first, number in self.test_of_call:
            if call_number >= first:
                found = number
        return found if call_number > 0 else "import"

    @property
    def output(self) -> str:
        return self.box.output if self.box else self._final_output[0]

    @property
    def output_dropped(self) -> int:
        return self.box.output_dropped if self.box else self._final_output[1]

    _final_output = ("", 0)

    def close(self) -> dict:
        """End the child (the whole tree, checked). Returns the sandbox's integrity facts."""
        facts = {"refusals": [], "refusal_count": 0, "log_closed": False, "survivors": [],
                 "restarts": 0, "forged_replies": 0, "walls": walls_record()}
        box, self.box = self.box, None
        if box is None:
            return dict(facts, **(self._import_facts or {}))
        try:
            box.close()
        except SandboxError:
            pass
        facts.update(refusals=[(self.test_for_call(n), text) for n, text in box.refusals],
                     refusal_count=box.refusal_count, log_closed=box.log_closed,
                     survivors=list(box.survivors), restarts=box.restarts,
                     forged_replies=box.forged_replies, walls=walls_record(box.walls))
        self._final_output = (box.output, box.output_dropped)
        return facts


def walls_record(observed: dict | None = None) -> dict:
    """The walls the submission ran behind, for results.json (``extra_data.integrity.sandbox``):
    this machine's (``explorer.sandbox.current_walls``) and what the kernel showed of the
    submission's own box (``Sandbox.walls``), when it started."""
    record = current_walls().summary()
    if observed:
        record["observed"] = dict(observed)
    return record


def walls_line(record: dict | None) -> str:
    """One line for the report: the level, and what is missing where it is not complete."""
    if not record:
        return ""
    line = f"Sandbox: {record.get('level', '?')}"
    if record.get("namespaces"):
        line += f" (namespaces: {', '.join(record['namespaces'])})"
    if record.get("reason"):
        line += f"; missing because: {record['reason']}"
    return line + "."
