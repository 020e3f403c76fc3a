"""The real browser of ``python -m explorer.bench.classroom --browser``: one Chromium session.

Debian's Chromium through Playwright presses ArrowRight/ArrowLeft on the lesson app's k_s slider
at the light clients' pace; the page records each ``keydown`` and, for each image, the animation
frame after its ``load`` and the k_s of the status line sent with it, so that its presses are
matched with images as the light clients' are (``classroom.analyse``).
"""
from __future__ import annotations

import json
import threading
import time

CHROMIUM = "/usr/bin/chromium"
LAUNCH_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync"]


_JS_ARM = """(img) => {
  // keydown times, and for every image shown (the frame after its load) the k_s it was
  // rendered with, from the status line (in a shadow root; sent with the image)
  const deep = (root) => {
    if (root.querySelector('.pe-status-line')) return root;
    for (const n of root.querySelectorAll('*')) {
      if (n.shadowRoot) { const f = deep(n.shadowRoot); if (f) return f; }
    }
    return null;
  };
  window.__pe = {keys: [], images: [], root: null};
  document.addEventListener('keydown', () => { window.__pe.keys.push(performance.now()); },
                            true);
  img.addEventListener('load', () => {
    requestAnimationFrame(() => {
      const now = performance.now();
      let el = window.__pe.root && window.__pe.root.querySelector('.pe-status-line');
      if (!el) { window.__pe.root = deep(document); el = window.__pe.root &&
                 window.__pe.root.querySelector('.pe-status-line'); }
      const ks = el ? JSON.parse(el.dataset.params).ks : null;
      window.__pe.images.push([now, ks]);
    });
  });
}"""


def browser_session(url: str, seconds: float, period: float, lesson: str,
                    ready: threading.Event | None = None, go: threading.Event | None = None,
                    pace=(0.01, 0.30, 0.70, 5.0)):
    """One Chromium session pressing ArrowRight/ArrowLeft on k_s every ``period`` s, between
    ``pace`` = (step, low, high, timeout) like the light clients. Returns {"presses": [(t,
    value)], "images": [(t, ks, None)] (page clock, seconds), "count", "sent": the frames the
    page sent for one press}. Each keydown is matched like a light client's press
    (``classroom.analyse``): with the first image shown, at the animation frame after its
    ``load``, whose status line carries the press's value or a later one."""
    STEP, LOW, HIGH, TIMEOUT = pace
    from playwright.sync_api import sync_playwright

    sent = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.route("**/*", lambda r: r.continue_() if r.request.url.startswith(
                ("http://127.0.0.1", "data:", "blob:")) else r.abort())
            page.on("websocket", lambda ws: ws.on(
                "framesent", lambda payload: sent.append(payload)))
            page.goto(f"{url}/app?lesson={lesson}")
            img = page.locator(".pe-final img")
            img.wait_for(timeout=60000)
            deadline = time.time() + 60     # (the image sits in a shadow root: poll it)
            while not img.evaluate("e => e.complete && e.naturalWidth > 0"):
                if time.time() > deadline:
                    raise RuntimeError("the page never showed its first image")
                page.wait_for_timeout(50)
            img.evaluate(_JS_ARM)
            handle = page.locator(".pe-ks .noUi-handle")
            handle.focus()
            if ready is not None:
                ready.set()
            if go is not None:
                go.wait(120)
            n_sent = len(sent)
            value = _status_ks(page)
            values, t0, i, up, one_press = [], time.perf_counter(), 0, True, None
            while time.perf_counter() - t0 < seconds:
                wait = t0 + i * period - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
                if up and value + STEP > HIGH + 1e-9 or not up and value - STEP < LOW - 1e-9:
                    up = not up
                handle.press("ArrowRight" if up else "ArrowLeft")
                value = round(value + (STEP if up else -STEP), 4)
                values.append(value)
                if one_press is None:
                    time.sleep(0.05)
                    one_press = [s for s in sent[n_sent:] if "ModelChanged" in str(s)]
                i += 1
            deadline = time.time() + TIMEOUT     # until the last value is shown
            while time.time() < deadline and abs(_status_ks(page) - value) > 1e-6:
                page.wait_for_timeout(50)
            page.wait_for_timeout(300)
            got = page.evaluate("window.__pe")
        finally:
            browser.close()
    keys = got["keys"][:len(values)]
    return {"presses": [(t / 1e3, v) for t, v in zip(keys, values)],
            "images": [(t / 1e3, float(ks), None) for t, ks in got["images"] if ks is not None],
            "count": i, "sent": one_press or []}


def _status_ks(page) -> float:
    raw = page.locator(".pe-status-line").get_attribute("data-params")
    return float(json.loads(raw)["ks"])
