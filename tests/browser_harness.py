"""What the real-browser tests share: Debian's Chromium driven by Playwright, and the lesson app
served in a thread on a free port (so it works under pytest-xdist).

Launch flags per ../shared/panel-facts.md: headless, no sandbox (root in CI), no GPU, and none of
Chromium's own network traffic (the tests abort every non-localhost request and fail on any).
"""
from __future__ import annotations

import socket
import time
from contextlib import contextmanager

CHROMIUM = "/usr/bin/chromium"
LAUNCH_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def served_app():
    """The lesson app on 127.0.0.1 in a server thread; yields its /app address once it answers."""
    import urllib.request

    import panel as pn

    from explorer.app import create_app

    port = free_port()
    server = pn.serve({"app": create_app}, port=port, address="127.0.0.1", threaded=True,
                      show=False, websocket_origin=[f"127.0.0.1:{port}"])
    url = f"http://127.0.0.1:{port}/app"
    for _ in range(100):
        try:
            urllib.request.urlopen(url, timeout=5).read()
            break
        except OSError:
            time.sleep(0.1)
    try:
        yield url
    finally:
        server.stop()


@contextmanager
def launched_chromium():
    """One headless Chromium (a Playwright Browser)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
        try:
            yield browser
        finally:
            browser.close()


def offline_guard(page, local=("http://127.0.0.1", "http://localhost", "data:", "blob:")):
    """Abort every request of ``page`` that would leave the machine and collect what goes wrong.

    Returns ``(errors, external)``, two lists that fill as the page runs: console errors, page
    errors and failed requests; the addresses of aborted requests and non-local websockets."""
    errors, external = [], []

    def route(r):
        if r.request.url.startswith(local):
            r.continue_()
        else:
            external.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    page.on("console", lambda m: errors.append(f"console {m.type}: {m.text}")
            if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
    page.on("requestfailed", lambda r: errors.append(f"request failed: {r.url} {r.failure}"))
    page.on("websocket", lambda ws: None if ws.url.startswith(("ws://127.0.0.1", "ws://localhost"))
            else external.append(ws.url))
    return errors, external
