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


def wait_until(page, cond, timeout: float = 30.0):
    """Poll ``cond()`` (exceptions count as not yet) every 50 ms of the page's clock until it is
    true; AssertionError (the test fails) after ``timeout`` seconds."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        try:
            if cond():
                return
        except Exception:
            pass
        page.wait_for_timeout(50)
    raise AssertionError("timed out waiting for the page")


def largest_blank(png: bytes, region=None, cell: int = 8, background=(255, 255, 255)):
    """(width, height) in pixels of the largest rectangle of a screenshot that is only page
    background (cells of ``cell`` px that are all ``background``), inside ``region`` (x0, y0,
    x1, y1) of the screenshot (default: all of it); the largest by area."""
    import io

    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    if region is not None:
        x0, y0, x1, y1 = region
        img = img[y0:y1, x0:x1]
    h, w = (img.shape[0] // cell) * cell, (img.shape[1] // cell) * cell
    blank = (img[:h, :w] == background).all(axis=-1)
    cells = blank.reshape(h // cell, cell, w // cell, cell).all(axis=(1, 3))
    best, heights = (0, 0), np.zeros(cells.shape[1], dtype=int)
    for row in cells:                      # largest rectangle in a histogram, row by row
        heights = np.where(row, heights + 1, 0)
        stack = []
        for i, hgt in enumerate(list(heights) + [0]):
            start = i
            while stack and stack[-1][1] >= hgt:
                start, top = stack.pop()
                if (i - start) * top > best[0] * best[1]:
                    best = (i - start, top)
            stack.append((start, hgt))
    return best[0] * cell, best[1] * cell
