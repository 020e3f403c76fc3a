"""``explorer sandbox check``: which walls stand on this machine, shown by trying them.

    explorer sandbox check            # the walls, then each one tried from inside a real box
    explorer sandbox check --json     # the same as JSON (what the grader puts in results.json)

It starts one box with the audit hook switched off (so that only the operating system answers)
and tries, from inside, what each wall must stop: signalling and renicing other processes,
opening a socket, seeing the project, /etc or other processes, writing outside its folder,
forking. Exit status 0 when namespaces and the system-call filter stand and every try was
stopped; 1 otherwise (the lines say what is missing and why).
"""
from __future__ import annotations

import json
import os
import sys

PROBE = '''
import errno, os

def _try(fn):
    try:
        fn()
        return "allowed"
    except OSError as exc:
        return errno.errorcode.get(exc.errno, str(exc.errno))
    except ImportError:
        return "cannot import"

def probe(parent, project):
    def fork():
        if os.fork() == 0:
            os._exit(0)
    def socket():
        import socket as s
        s.socket()
    return {
        "signal another process": _try(lambda: os.kill(parent, 0)),
        "pidfd of another process": _try(lambda: os.pidfd_open(parent)),
        "renice another process": _try(lambda: os.setpriority(os.PRIO_PROCESS, parent, 19)),
        "open a socket": _try(socket),
        "fork": _try(fork),
        "see the project": _try(lambda: os.stat(project)),
        "see /etc/shadow": _try(lambda: os.stat("/etc/shadow")),
        "see other processes (/proc)": _try(lambda: os.listdir("/proc")),
        "write outside its folder": _try(lambda: open(project + "/x", "w")),
        "write in its folder": _try(lambda: open("probe.txt", "w").close()),
    }
'''
#: What each try must answer for the wall to stand (any refusal counts, but the last must work).
MUST_WORK = ("write in its folder",)


def run_probe() -> dict:
    """{try: errno name or "allowed"} from inside a real box (the hook off), plus what the
    kernel shows of that box (``Sandbox.walls``)."""
    from . import Sandbox, SandboxLimits

    project = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    with Sandbox(PROBE, filename="probe.py", limits=SandboxLimits(import_seconds=30),
                 _guard=False) as box:
        tried = box.call("probe", (os.getpid(), project))
        return {"tried": tried, "observed": box.walls}


def cmd_check(args) -> int:
    from . import SandboxError, current_walls

    w = current_walls()
    try:
        probe = run_probe()
    except SandboxError as exc:
        probe = {"error": str(exc)}
    held = "tried" in probe and all(
        (v == "allowed") == (k in MUST_WORK) for k, v in probe["tried"].items())
    ok = w.strong and held
    if args.json:
        print(json.dumps({"walls": w.summary(), "probe": probe, "ok": ok}, indent=1))
        return 0 if ok else 1
    print("\n".join(w.lines()))
    if "error" in probe:
        print(f"  probe: a box could not be started: {probe['error']}")
    else:
        print("  tried from inside a box (the audit hook off, the kernel alone):")
        for what, answer in probe["tried"].items():
            good = (answer == "allowed") == (what in MUST_WORK)
            print(f"    {'ok ' if good else 'NO '} {what}: {answer}")
    print("all walls stand" if ok else "NOT every wall stands: see above (docs/grading.md, "
          "'How an operator checks the walls')")
    sys.stdout.flush()
    return 0 if ok else 1


def register(subparsers) -> None:
    p = subparsers.add_parser("sandbox", help="the sandbox for untrusted code: check its walls",
                              description="The sandbox that runs visitors' shaders and "
                                          "students' homework (docs/grading.md).")
    sub = p.add_subparsers(dest="sandbox_command", required=True)
    c = sub.add_parser("check", help="show which walls stand on this machine, by trying them",
                       description=__doc__.split("\n\n", 1)[1])
    c.add_argument("--json", action="store_true", help="print the report as JSON")
    c.set_defaults(func=cmd_check)
