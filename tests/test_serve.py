"""``explorer serve`` as a user runs it: it answers at /app, and stopping it stops the server.

(The server used to run as a child of ``explorer serve``; a SIGTERM to ``explorer serve`` then
left the child running and holding the port.)"""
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


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_serve_answers_and_sigterm_stops_the_server():
    port = _free_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # The console script's entry point, in this interpreter.
    main = "import sys; from explorer.cli import main; sys.exit(main())"
    proc = subprocess.Popen([sys.executable, "-c", main, "serve", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
    try:
        deadline, status = time.time() + 60, None
        while time.time() < deadline and status != 200:
            assert proc.poll() is None, proc.stdout.read().decode(errors="replace")
            try:
                with urllib.request.urlopen(f"http://localhost:{port}/app", timeout=5) as r:
                    status = r.status
            except OSError:
                time.sleep(0.5)
        assert status == 200, "the app did not answer at /app within 60 s"
        proc.send_signal(signal.SIGTERM)            # what a process manager sends
        proc.wait(timeout=20)
        deadline = time.time() + 10
        while _listening(port) and time.time() < deadline:
            time.sleep(0.2)
        assert not _listening(port), "a server still holds the port after SIGTERM"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
