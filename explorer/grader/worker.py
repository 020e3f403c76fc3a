"""The sandboxed child: ``python -m explorer.grader.worker RESULT_FD`` (started by sandbox.py).

It is the ONLY process that runs student code. It

1. lowers its own resource limits (address space, CPU time, file size, no core dumps) before
   touching the submission;
2. reads the job from stdin (a pickle from the trusted parent: test scenes, cameras, options);
3. imports the submission and reports which stage functions it defines;
4. renders every test scene with ``render(..., overrides={student functions}, cache=False)``,
   each inside its own try/except (``BaseException``: ``sys.exit`` costs one test too), and
   sends back ONLY the student's buffers — plain numeric arrays over the result pipe in the
   format of protocol.py (never pickle);
5. then answers "explain pixel (x, y) of test T" requests with the student's pixel stories.

It never sees the expected outputs: they are computed in the parent. Student prints go to this
process's stdout/stderr, which the parent reads into a bounded buffer.
"""
from __future__ import annotations

import os
import pickle
import struct
import sys
import time
import traceback


def set_limits(memory_mb: int, cpu_seconds: int, file_bytes: int) -> None:
    import resource

    def lower(kind, value):
        soft, hard = resource.getrlimit(kind)
        value = int(value)
        if hard != resource.RLIM_INFINITY:
            value = min(value, hard)
        resource.setrlimit(kind, (value, value if hard == resource.RLIM_INFINITY else hard))

    lower(resource.RLIMIT_AS, memory_mb << 20)
    lower(resource.RLIMIT_CPU, cpu_seconds)
    lower(resource.RLIMIT_FSIZE, file_bytes)
    lower(resource.RLIMIT_CORE, 0)


def _read_job(stream):
    raw = stream.read(8)
    (n,) = struct.unpack("<Q", raw)
    return pickle.loads(stream.read(n))


def student_traceback(exc: BaseException, path: str, limit: int = 6) -> str:
    """The traceback lines that are in the student's file (the engine's frames left out)."""
    cause = exc
    while getattr(cause, "__cause__", None) is not None:
        cause = cause.__cause__
    frames = [f for f in traceback.extract_tb(cause.__traceback__)
              if os.path.abspath(f.filename) == path]
    if not frames:
        return ""
    return "".join(traceback.format_list(frames[-limit:])).rstrip()


def describe_error(exc: BaseException, path: str) -> dict:
    from pipeline.stages import StageError

    stage = None
    if isinstance(exc, StageError):
        stage = exc.stage
    root = exc
    while getattr(root, "__cause__", None) is not None:
        root = root.__cause__
    if isinstance(exc, SystemExit):
        kind, message = "exit", f"your code called sys.exit({exc.code!r}) (or raised SystemExit)"
    elif isinstance(root, MemoryError) or isinstance(exc, MemoryError):
        kind, message = "memory", f"{exc} — MemoryError: the memory limit was exceeded"
    elif isinstance(root, NotImplementedError):
        kind, message = "not_implemented", str(exc)
    else:
        kind, message = "exception", f"{type(exc).__name__}: {exc}" if stage is None else str(exc)
    return {"kind": kind, "stage": stage, "message": message[:2000],
            "traceback": student_traceback(exc, path)[:4000]}


def _quit(code: int = 0):
    """Flush the student's prints, then leave at once (no atexit handlers of theirs)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:
            pass
    os._exit(code)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = os.fdopen(int(argv[0]), "wb", buffering=0)
    stdin = sys.stdin.buffer
    job = _read_job(stdin)
    set_limits(job["memory_mb"], job["cpu_seconds"], job["file_bytes"])

    import numpy as np

    from explorer.grader.protocol import encode
    from pipeline import render

    def send(header, arrays=None):
        out.write(encode(header, arrays))

    path = os.path.abspath(job["submission"])
    module = None
    try:
        import importlib.util

        spec = importlib.util.spec_from_file_location("submission", path)
        module = importlib.util.module_from_spec(spec)
        sys.modules["submission"] = module
        spec.loader.exec_module(module)
    except BaseException as exc:  # noqa: BLE001 — anything the import does is the student's
        info = describe_error(exc, path)
        send({"type": "import_error", **info,
              "full_traceback": "".join(traceback.format_exception(exc))[-4000:]})
        _quit()
    found = [name for name in job["stages"] if callable(getattr(module, name, None))]
    send({"type": "hello", "found": found})

    frames = {}

    def run(test):
        overrides = {name: getattr(module, name) for name in test["stages"]}
        scene, camera = test["scene"]
        return render(scene, camera, overrides=overrides, cache=False, **test["render"])

    for test in job["tests"]:
        number = test["number"]
        send({"type": "start", "test": number})
        missing = [s for s in test["stages"] if s not in found]
        if missing:
            send({"type": "result", "test": number, "ok": False, "kind": "missing",
                  "stage": missing[0], "traceback": "",
                  "message": "your submission does not define " +
                             ", ".join(f"`{m}`" for m in missing)})
            continue
        t0 = time.perf_counter()
        try:
            frame = run(test)
            arrays = {}
            for name in test["buffers"]:
                if name == "color":
                    arrays[name] = frame.rgb8()
                elif name in ("coverage", "face", "mesh", "depth", "bary", "position",
                              "normal"):
                    arrays[name] = np.asarray(getattr(frame, name))
                else:
                    arrays[name] = np.asarray(frame.terms[name])
            frames[number] = frame
        except BaseException as exc:  # noqa: BLE001
            send({"type": "result", "test": number, "ok": False, **describe_error(exc, path)})
            continue
        send({"type": "result", "test": number, "ok": True,
              "ms": (time.perf_counter() - t0) * 1e3}, arrays)
    send({"type": "done"})

    # Explain requests: [[test number, x, y], ...] (one pickle from the parent), then exit.
    try:
        request = _read_job(stdin)
    except Exception:
        _quit()
    stories = {}
    by_number = {t["number"]: t for t in request.get("tests", [])}
    for number, x, y in request.get("explain", []):
        key = f"{number}:{x}:{y}"
        try:
            frame = frames.get(number)
            if frame is None:
                frame = frames[number] = run(by_number[number])
            stories[key] = _jsonable(frame.explain(x, y).to_dict())
        except BaseException as exc:  # noqa: BLE001
            stories[key] = {"error": describe_error(exc, path)["message"]}
    send({"type": "stories", "stories": stories})
    _quit()


def _jsonable(obj):
    import math

    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else str(obj)
    if isinstance(obj, (bool, int, str)) or obj is None:
        return obj
    try:
        return _jsonable(obj.tolist())
    except AttributeError:
        return str(obj)


if __name__ == "__main__":
    sys.exit(main())
