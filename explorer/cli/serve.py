"""``explorer serve``: the lesson app, fully offline (every file comes from the app's own
``/static``; no request leaves the machine).

    explorer serve                       # http://localhost:5006/app
    explorer serve --port 8000 --address 0.0.0.0 --lesson 06-lambert-cosine-law

Runs ``panel serve app.py`` (the project's thin ``app.py``) in this process's Python, replacing
this process (so signals reach the server); with ``--num-procs`` other than 1, as a child process
group that signals are passed on to (``supervise``). If app.py is not there (a non-editable
install), serves ``explorer.app.create_app`` with ``pn.serve``.
"""
from __future__ import annotations

import errno
import os
import socket
import sys
from pathlib import Path

APP_FILE = Path(__file__).resolve().parents[2] / "app.py"
#: Run by the server before it takes sessions: the engine's compiled kernels warmed.
WARM_FILE = Path(__file__).resolve().parent / "warm.py"


def command(port: int, address: str, num_procs: int = 1, show: bool = False) -> list[str]:
    """The ``panel serve`` command line for app.py."""
    cmd = [sys.executable, "-m", "panel", "serve", str(APP_FILE), "--port", str(port),
           "--address", address, "--setup", str(WARM_FILE)]
    if address in ("0.0.0.0", "::"):
        cmd += ["--allow-websocket-origin", "*"]
    else:
        cmd += ["--allow-websocket-origin", f"{address}:{port}",
                "--allow-websocket-origin", f"localhost:{port}"]
    if num_procs != 1:
        cmd += ["--num-procs", str(num_procs)]
    if show:
        cmd.append("--show")
    return cmd


def check_port(address: str, port: int) -> None:
    """A ValueError if another program listens on ``port`` at ``address`` (checked before
    anything is printed, so a busy port gives one clear line instead of an address to open)."""
    if not 0 <= port <= 65535:
        raise ValueError(f"--port {port}: must be 0..65535")
    try:
        infos = socket.getaddrinfo(address or None, port, type=socket.SOCK_STREAM,
                                   flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise ValueError(f"--address {address}: {exc.strerror}") from None
    for family, kind, proto, _, sockaddr in infos:
        with socket.socket(family, kind, proto) as s:
            # SO_REUSEADDR like Tornado: a port left in TIME_WAIT is free, a listening one not.
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(sockaddr)
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    raise ValueError(f"port {port} is already in use on {address} (another "
                                     f"server?): stop it or choose another --port") from None
                if exc.errno == errno.EACCES:
                    raise ValueError(f"port {port} needs more privileges: choose a port "
                                     "above 1023") from None
                if exc.errno in (errno.EADDRNOTAVAIL, errno.EAFNOSUPPORT):
                    continue  # e.g. ::1 on a machine without IPv6
                raise


def supervise(cmd: list[str], env: dict) -> int:
    """Run a multi-process server (``--num-procs``) in a process group of its own and pass
    SIGTERM, SIGINT and SIGHUP on to the whole group. (Tornado's forking parent, once replaced
    by exec, would die alone on a SIGTERM and leave its server processes holding the port.)"""
    import signal
    import subprocess

    proc = subprocess.Popen(cmd, env=env, start_new_session=True)

    def forward(signum, frame):
        try:
            os.killpg(proc.pid, signum)
        except ProcessLookupError:
            pass

    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(sig, forward)
    while True:
        try:
            return proc.wait()
        except KeyboardInterrupt:  # (a second Ctrl+C while the group shuts down)
            forward(signal.SIGINT, None)


def is_loopback(address: str) -> bool:
    """Only this machine can reach ``address`` (localhost, 127.x, ::1)."""
    import ipaddress

    if address in ("localhost", "localhost.localdomain"):
        return True
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        return False


def visitor_code_allowed(address: str, allow_weak: bool) -> bool:
    """Print which walls stand around visitors' shaders (lesson 14) and decide whether their
    code may run: always behind namespaces and the system-call filter; without them only on a
    loopback address, or when the operator says so (``--allow-weak-sandbox``)."""
    from explorer.sandbox import current_walls

    walls = current_walls()
    print("\n".join(walls.lines()), flush=True)
    if walls.strong or is_loopback(address) or allow_weak:
        return True
    print(f"visitor code is OFF: the sandbox's walls are incomplete on this machine "
          f"({walls.level}) and {address} is reachable from other machines; pass "
          f"--allow-weak-sandbox to run visitors' shaders anyway", flush=True)
    return False


def cmd_serve(args) -> int:
    from explorer.app.lessons import LessonError, lesson_names, safe_name

    env = dict(os.environ)
    if args.lesson:
        try:
            safe_name(args.lesson, "lesson")
        except LessonError as exc:
            raise ValueError(str(exc)) from None
        if args.lesson not in lesson_names():
            raise ValueError(f"no lesson {args.lesson!r}; lessons: {', '.join(lesson_names())}")
        env["EXPLORER_LESSON"] = args.lesson
    if args.num_procs < 0:
        raise ValueError(f"--num-procs {args.num_procs}: must be 0 (one per core) or more")
    check_port(args.address, args.port)
    if args.no_user_code:
        print("visitor code is off (--no-user-code): lesson 14 runs only the presets", flush=True)
    if args.no_user_code or not visitor_code_allowed(args.address, args.allow_weak_sandbox):
        env["EXPLORER_NO_USER_CODE"] = "1"  # lesson 14's editor off (shader_lesson.py)
    host = "localhost" if args.address in ("0.0.0.0", "::", "127.0.0.1") else args.address
    print(f"Lesson app: open http://{host}:{args.port}/app  (Ctrl+C stops it)", flush=True)
    if APP_FILE.is_file():
        cmd = command(args.port, args.address, args.num_procs, args.show)
        sys.stdout.flush()
        sys.stderr.flush()
        if args.num_procs == 1:
            # Become the server (exec, not a child process): a SIGTERM or Ctrl+C sent to
            # ``explorer serve`` then stops the server itself, instead of leaving it orphaned
            # and holding the port.
            os.execve(cmd[0], cmd, env)
        return supervise(cmd, env)
    import panel as pn

    from explorer.cli import warm  # noqa: F401 — the compiled kernels, before sessions come
    from explorer.app import create_app

    os.environ.update(env)
    pn.serve({"app": create_app}, port=args.port, address=args.address, show=args.show,
             num_procs=args.num_procs, websocket_origin=[f"{host}:{args.port}", f"{args.address}:{args.port}"])
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("serve", help="serve the lesson app in the browser (offline)",
                              description="Serve the lesson app (Panel): open the address it "
                                          "prints. Every file comes from this machine. For a "
                                          "class, see docs/deploy.md.")
    p.add_argument("--port", type=int, default=5006, help="port (default 5006)")
    p.add_argument("--address", default="localhost",
                   help="address to listen on (default localhost; 0.0.0.0 for every interface)")
    p.add_argument("--lesson", metavar="NAME",
                   help="lesson to open by default (file name in lessons/, no .md)")
    p.add_argument("--num-procs", type=int, default=1, metavar="N",
                   help="server processes (Panel's --num-procs, default 1; 0 = one per core): "
                        "sessions are shared out among them, each renders on its own core")
    p.add_argument("--show", action="store_true", help="open a browser")
    p.add_argument("--no-user-code", action="store_true",
                   help="turn off the shader editor (lesson 14): visitors cannot run code, only "
                        "the preset shaders")
    p.add_argument("--allow-weak-sandbox", action="store_true",
                   help="run visitors' shaders on a non-loopback --address even where the "
                        "sandbox has no namespaces or no system-call filter (explorer sandbox "
                        "check shows them; by default visitor code is then off)")
    p.set_defaults(func=cmd_serve)
