"""Run a submission's functions in a separate, limited process, and survive whatever it does.

``run_tests(submission, tests, limits)`` starts ``python -m explorer.grader.worker`` in a fresh
temporary directory holding only a copy of the submission, with:

- an address-space limit (RLIMIT_AS, ``memory_mb``) and a CPU-time limit (RLIMIT_CPU), set by
  the child on itself before it imports the submission; file writes capped (RLIMIT_FSIZE);
- a wall-clock limit per test, for the import, and in total, enforced here by killing the child's
  whole process group (it runs in its own session);
- its stdout/stderr read into a bounded buffer (``output_bytes``; the rest is counted, not kept);
- its results read as plain arrays (protocol.py, no pickle), size- and dtype-checked.

A test whose render raises costs that test only (the child catches it and goes on). If the child
dies (``os._exit``, a signal, the CPU limit) or hangs, the test it was running is marked as such and
a new child is started for the remaining tests. The expected outputs never exist in the child.
"""
from __future__ import annotations

import os
import pickle
import queue
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from . import protocol


@dataclass
class Limits:
    """Resource limits of one submission's sandbox (seconds are wall-clock unless noted)."""

    memory_mb: int = 1536          # address space of the child (numpy + engine need ~400 MB)
    test_seconds: float = 10.0     # one test's render
    import_seconds: float = 20.0   # interpreter start + importing the submission
    total_seconds: float = 120.0   # everything, restarts included (also the CPU-time limit)
    explain_seconds: float = 10.0  # answering the pixel-story requests
    output_bytes: int = 32 << 10   # captured stdout + stderr kept for the feedback
    result_bytes: int = 256 << 20  # all arrays the child may send back
    file_bytes: int = 1 << 20      # largest file the child may write


@dataclass
class TestRun:
    """What happened to one test in the sandbox. ``status``: ok | error (the render raised; the
    ``error`` dict has kind, stage, message, traceback) | timeout | crash | not_run."""

    number: str
    status: str
    buffers: dict = field(default_factory=dict)
    error: dict = field(default_factory=dict)
    ms: float = 0.0


@dataclass
class SandboxResult:
    runs: dict                       # number -> TestRun
    found: list                      # stage functions the submission defines
    import_error: dict | None        # set if the submission could not be imported
    output: str                      # captured stdout/stderr (bounded)
    output_dropped: int              # bytes of output not kept
    children: int                    # processes started
    stories: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)


def _package_root() -> str:
    import explorer
    return str(Path(explorer.__file__).resolve().parent.parent)


class _Child:
    """One worker process with its reader threads."""

    def __init__(self, submission: Path, job: dict, limits: Limits, workdir: Path):
        r, w = os.pipe()
        env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(workdir),
               "TMPDIR": str(workdir), "PYTHONPATH": _package_root(),
               "PYTHONDONTWRITEBYTECODE": "1", "PYTHONUNBUFFERED": "1", "PYTHONHASHSEED": "0", "LANG": "C.UTF-8",
               "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
               "MPLBACKEND": "Agg"}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "explorer.grader.worker", str(w)], cwd=workdir, env=env,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            pass_fds=(w,), start_new_session=True)
        os.close(w)
        self.results = os.fdopen(r, "rb")
        self.queue: queue.Queue = queue.Queue()
        self.limits = limits
        self.output = bytearray()
        self.dropped = 0
        self.received = 0
        threading.Thread(target=self._read_output, daemon=True).start()
        threading.Thread(target=self._read_results, daemon=True).start()
        self.send(job)

    def send(self, obj) -> bool:
        data = pickle.dumps(obj)
        try:
            self.proc.stdin.write(struct.pack("<Q", len(data)) + data)
            self.proc.stdin.flush()
            return True
        except (BrokenPipeError, OSError, ValueError):
            return False

    def _read_output(self):
        keep = self.limits.output_bytes
        stream = self.proc.stdout
        while True:
            chunk = stream.read1(1 << 16) if hasattr(stream, "read1") else stream.read(1 << 16)
            if not chunk:
                return
            room = keep - len(self.output)
            if room > 0:
                self.output += chunk[:room]
            self.dropped += max(0, len(chunk) - max(room, 0))

    def _read_results(self):
        try:
            while True:
                msg = protocol.read_message(self.results)
                if msg is None:
                    break
                header, arrays = msg
                self.received += sum(a.nbytes for a in arrays.values())
                if self.received > self.limits.result_bytes:
                    self.queue.put(("protocol", "the submission's process sent more than "
                                                f"{self.limits.result_bytes >> 20} MB of data"))
                    return
                self.queue.put(("msg", (header, arrays)))
        except (protocol.ProtocolError, OSError, ValueError) as exc:
            self.queue.put(("protocol", f"garbled data on the result channel: {exc}"))
            return
        self.queue.put(("eof", None))

    def get(self, timeout: float):
        try:
            return self.queue.get(timeout=max(timeout, 0.0))
        except queue.Empty:
            return ("timeout", None)

    def kill(self) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass
        for s in (self.proc.stdin, self.results):
            try:
                s.close()
            except OSError:
                pass

    def exit_description(self) -> str:
        try:
            code = self.proc.wait(timeout=3)
        except subprocess.TimeoutExpired:
            self.kill()
            code = self.proc.returncode
        if code is None:
            return "the process stopped answering"
        if code < 0:
            sig = signal.Signals(-code).name if -code in signal.Signals._value2member_map_ \
                else str(-code)
            extra = {"SIGXCPU": " (CPU-time limit exceeded)", "SIGKILL": " (killed)",
                     "SIGSEGV": " (segmentation fault)", "SIGXFSZ": " (file-size limit)"}
            return f"the process was killed by {sig}{extra.get(sig, '')}"
        return (f"the process exited with code {code} (os._exit, or the interpreter was ended "
                f"from inside your code)")


def _check_buffers(arrays: dict, shapes: dict) -> str | None:
    """None if every expected buffer is present with the right shape and dtype kind."""
    for name, (shape, kind) in shapes.items():
        a = arrays.get(name)
        if a is None:
            return f"buffer {name!r} missing from the submission's results"
        if tuple(a.shape) != tuple(shape) or a.dtype.kind not in kind:
            return f"buffer {name!r} has shape {a.shape} dtype {a.dtype}, expected {shape}"
    return None


def run_tests(submission, stages, tests, limits: Limits | None = None,
              explain=None) -> SandboxResult:
    """Run ``tests`` in the sandbox.

    ``tests``: list of dicts with ``number``, ``stages`` (names), ``scene`` ((Scene, Camera)),
    ``render`` (keyword arguments), ``buffers`` ({name: (shape, dtype kinds)}, e.g.
    ``{"depth": ((H, W), "f")}``). ``explain``: optional callback ``explain(runs) ->
    [(number, x, y), ...]`` called after the tests; the pixel stories the student's functions
    tell there come back in ``SandboxResult.stories`` keyed "number:x:y"."""
    limits = limits or Limits()
    submission = Path(submission).resolve()
    workdir = Path(tempfile.mkdtemp(prefix="grader-sandbox-"))
    os.chmod(workdir, 0o700)
    target = workdir / "submission" / submission.name
    target.parent.mkdir()
    shutil.copy2(submission, target)
    t_start = time.monotonic()
    deadline = t_start + limits.total_seconds
    runs: dict = {}
    found: list = []
    import_error = None
    notes: list = []
    output, dropped, children = bytearray(), 0, 0
    child = None
    alive_after_tests = False

    def job_for(pending):
        return {"submission": str(target), "stages": list(stages),
                "memory_mb": limits.memory_mb, "file_bytes": limits.file_bytes,
                "cpu_seconds": int(limits.total_seconds) + 5,
                "tests": [{k: t[k] for k in ("number", "stages", "scene", "render")}
                          | {"buffers": list(t["buffers"])} for t in pending]}

    try:
        pending = list(tests)
        by_number = {t["number"]: t for t in tests}
        restarts = 0
        while pending and import_error is None:
            if time.monotonic() >= deadline or restarts > len(tests):
                for t in pending:
                    runs[t["number"]] = TestRun(t["number"], "not_run", error={
                        "kind": "not_run", "message": "not run: the submission used up the "
                        f"total time budget of {limits.total_seconds:.0f} s"})
                pending = []
                break
            restarts += 1
            child = _Child(target, job_for(pending), limits, workdir)
            children += 1
            current, phase_end = None, min(time.monotonic() + limits.import_seconds, deadline)
            hello = False
            finished = False
            while True:
                kind, payload = child.get(phase_end - time.monotonic())
                if kind == "msg":
                    header, arrays = payload
                    typ = header.get("type")
                    if typ == "hello" and not hello:
                        hello = True
                        found = [s for s in header.get("found", []) if s in stages]
                        phase_end = min(time.monotonic() + limits.test_seconds, deadline)
                    elif typ == "import_error":
                        import_error = {k: str(header.get(k, ""))[:4000] for k in
                                        ("kind", "message", "traceback", "full_traceback")}
                    elif typ == "start" and header.get("test") in by_number:
                        current = header["test"]
                        phase_end = min(time.monotonic() + limits.test_seconds, deadline)
                    elif typ == "result" and header.get("test") in by_number:
                        number = header["test"]
                        if header.get("ok"):
                            problem = _check_buffers(arrays, by_number[number]["buffers"])
                            if problem:
                                runs[number] = TestRun(number, "error", error={
                                    "kind": "protocol", "message": problem})
                            else:
                                runs[number] = TestRun(number, "ok", buffers=arrays,
                                                       ms=float(header.get("ms", 0.0)))
                        else:
                            runs[number] = TestRun(number, "error", error={
                                k: str(header.get(k) or "")[:4000] for k in
                                ("kind", "stage", "message", "traceback")})
                        pending = [t for t in pending if t["number"] != number]
                        current = None
                        phase_end = min(time.monotonic() + limits.test_seconds, deadline)
                    elif typ == "done":
                        finished = True
                        break
                    continue
                # timeout, eof or protocol trouble: this child is finished.
                if kind == "timeout":
                    what = (f"timed out after {limits.test_seconds:g} s (an infinite loop, or "
                            f"far too slow?)" if time.monotonic() < deadline else
                            f"stopped: the total time budget of {limits.total_seconds:.0f} s ran "
                            f"out")
                    child.kill()
                else:
                    what = (payload if kind == "protocol" else None) or child.exit_description()
                    child.kill()
                if import_error is not None:
                    break
                if not hello:
                    import_error = {"kind": kind, "message": "importing your submission did not "
                                    f"finish: {what}", "traceback": ""}
                elif current is not None:
                    runs[current] = TestRun(current, "timeout" if kind == "timeout" else "crash",
                                            error={"kind": kind, "message": what})
                    pending = [t for t in pending if t["number"] != current]
                    notes.append(f"test {current}: {what}; a new process was started for the "
                                 f"remaining tests")
                break
            output += child.output[:max(0, limits.output_bytes - len(output))]
            dropped += child.dropped
            if finished and not pending:
                alive_after_tests = True
                break
            if not finished or pending:
                child.kill()
                child = None
        if import_error is not None:
            for t in tests:
                runs.setdefault(t["number"], TestRun(t["number"], "error", error={
                    "kind": "import", "message": "the submission could not be imported: "
                    + import_error["message"], "traceback": import_error.get("traceback", "")}))

        stories = {}
        requests = explain(runs) if explain and import_error is None else []
        if requests:
            if not alive_after_tests:
                child = _Child(target, job_for([]), limits, workdir)
                children += 1
                ok = False
                end = time.monotonic() + limits.import_seconds
                while True:
                    kind, payload = child.get(end - time.monotonic())
                    if kind != "msg":
                        break
                    if payload[0].get("type") == "done":
                        ok = True
                        break
                if not ok:
                    child.kill()
                    child = None
            if child is not None:
                child.send({"explain": [list(r) for r in requests],
                            "tests": [{k: by_number[n][k] for k in
                                       ("number", "stages", "scene", "render")}
                                      for n in sorted({r[0] for r in requests})]})
                end = time.monotonic() + limits.explain_seconds
                while True:
                    kind, payload = child.get(end - time.monotonic())
                    if kind != "msg":
                        notes.append("the pixel stories of your functions were not available "
                                     f"({kind})")
                        break
                    if payload[0].get("type") == "stories":
                        got = payload[0].get("stories")
                        stories = got if isinstance(got, dict) else {}
                        break
        elif child is not None:
            child.send({"explain": []})
        if child is not None:
            output += child.output[:max(0, limits.output_bytes - len(output))] \
                if not alive_after_tests else b""
            child.kill()
    finally:
        if child is not None:
            child.kill()
        shutil.rmtree(workdir, ignore_errors=True)
    return SandboxResult(runs=runs, found=found, import_error=import_error,
                         output=output.decode("utf-8", "replace"), output_dropped=dropped,
                         children=children, stories=stories, notes=notes)
