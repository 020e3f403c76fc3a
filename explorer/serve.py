"""``explorer serve``: the lesson app, fully offline (every file comes from the app's own
``/static``; no request leaves the machine).

    explorer serve                       # http://localhost:5006/app
    explorer serve --port 8000 --address 0.0.0.0 --lesson 06-lambert-cosine-law

Runs ``panel serve app.py`` (the project's thin ``app.py``) in this process's Python, replacing
this process (so signals reach the server); if that
file is not there (a non-editable install), serves ``explorer.app.create_app`` with ``pn.serve``.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

APP_FILE = Path(__file__).resolve().parents[1] / "app.py"


def command(port: int, address: str, num_procs: int = 1, show: bool = False) -> list[str]:
    """The ``panel serve`` command line for app.py."""
    cmd = [sys.executable, "-m", "panel", "serve", str(APP_FILE), "--port", str(port),
           "--address", address]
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
    if args.no_user_code:  # lesson 14's editor off: no visitor code runs (shader_lesson.py)
        env["EXPLORER_NO_USER_CODE"] = "1"
    host = "localhost" if args.address in ("0.0.0.0", "::", "127.0.0.1") else args.address
    print(f"Lesson app: open http://{host}:{args.port}/app  (Ctrl+C stops it)", flush=True)
    if APP_FILE.is_file():
        # Become the server (exec, not a child process): a SIGTERM or Ctrl+C sent to
        # ``explorer serve`` then stops the server itself, instead of leaving it orphaned and
        # holding the port.
        cmd = command(args.port, args.address, args.num_procs, args.show)
        sys.stdout.flush()
        sys.stderr.flush()
        os.execve(cmd[0], cmd, env)
    import panel as pn

    from explorer.app import create_app

    os.environ.update(env)
    pn.serve({"app": create_app}, port=args.port, address=args.address, show=args.show,
             websocket_origin=[f"{host}:{args.port}", f"{args.address}:{args.port}"])
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("serve", help="serve the lesson app in the browser (offline)")
    p.add_argument("--port", type=int, default=5006, help="port (default 5006)")
    p.add_argument("--address", default="localhost",
                   help="address to listen on (default localhost; 0.0.0.0 for every interface)")
    p.add_argument("--lesson", help="lesson to open by default (file name in lessons/, no .md)")
    p.add_argument("--num-procs", type=int, default=1,
                   help="server processes (Panel's --num-procs; 0 = one per core)")
    p.add_argument("--show", action="store_true", help="open a browser")
    p.add_argument("--no-user-code", action="store_true",
                   help="turn off the shader editor (lesson 14): visitors cannot run code, only "
                        "the preset shaders")
    p.set_defaults(func=cmd_serve)
