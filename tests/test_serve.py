"""``explorer serve`` as a user runs it: it answers at /app, and stopping it stops the server,
with one server process or several (``--num-procs``).

(The server used to run as a child of ``explorer serve``; a SIGTERM to ``explorer serve`` then
left the child running and holding the port. With ``--num-procs 2``, Tornado's forking parent
died alone and left its two server processes serving.)"""
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import pytest


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def _tree(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            with open(f"/proc/{p}/task/{p}/children") as f:
                todo += [int(c) for c in f.read().split()]
        except OSError:
            pass
    return out


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(sys.platform != "linux", reason="POSIX signals, /proc")
@pytest.mark.parametrize("num_procs", [1, 2])
def test_serve_answers_and_sigterm_stops_the_server(num_procs):
    port = _free_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # The console script's entry point, in this interpreter.
    main = "import sys; from explorer.cli import main; sys.exit(main())"
    proc = subprocess.Popen([sys.executable, "-c", main, "serve", "--port", str(port),
                             "--num-procs", str(num_procs)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
    try:
        deadline, status = time.time() + 60, None
        while time.time() < deadline and status != 200:
            assert proc.poll() is None, proc.stdout.read().decode(errors="replace")
            try:
                # a long timeout: each retry makes the server build one more session
                with urllib.request.urlopen(f"http://localhost:{port}/app", timeout=30) as r:
                    status = r.status
            except OSError:
                time.sleep(0.5)
        assert status == 200, "the app did not answer at /app within 60 s"
        tree = _tree(proc.pid)
        # one server process; --num-procs 2: a parent and two forked servers
        assert len(tree) >= (1 if num_procs == 1 else 1 + num_procs), tree
        proc.send_signal(signal.SIGTERM)            # what a process manager sends
        proc.wait(timeout=20)
        deadline = time.time() + 10
        while _listening(port) and time.time() < deadline:
            time.sleep(0.2)
        assert not _listening(port), "a server still holds the port after SIGTERM"
        # (multiprocessing's resource tracker, if one started, follows within seconds)
        deadline = time.time() + 15
        while [p for p in tree if _running(p)] and time.time() < deadline:
            time.sleep(0.2)
        assert not [p for p in tree if _running(p)], "server processes left after SIGTERM"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
