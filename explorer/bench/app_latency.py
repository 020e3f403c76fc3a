"""Latency of the lesson app in a real browser: slider change -> new 512x512 image visible.

    python -m explorer.bench.app_latency [--changes 40] [--size 512]
                                         [--out docs/benchmarks/app-latency.md]

Serves the app in-process (``pn.serve``, threaded), opens it in Debian's Chromium via Playwright,
sets the image size, then presses ArrowRight/ArrowLeft on the k_s slider ``--changes`` times. For
each press, the page itself measures from the ``keydown`` event to the frame after the new image's
``load`` (a ``requestAnimationFrame`` callback after decode): what the user waits for. In the same
run it times the engine alone for the same change (``render`` of the shading-only update + PNG
encode) and reports the ratio. Writes a Markdown report.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import sys
import time
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

from .session import free_port

CHROMIUM = "/usr/bin/chromium"
LAUNCH_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync"]
LESSON = "05-phong-shading"

_JS_ARM = """(img) => {
  window.__pe = window.__pe || {times: [], t0: null};
  if (!window.__pe.armed) {
    document.addEventListener('keydown', () => { window.__pe.t0 = performance.now(); }, true);
    img.addEventListener('load', () => {
      requestAnimationFrame(() => {
        if (window.__pe.t0 !== null) {
          window.__pe.times.push(performance.now() - window.__pe.t0);
          window.__pe.t0 = null;
        }
      });
    });
    window.__pe.armed = true;
  }
}"""


def engine_only(size: int, repeats: int = 30) -> list[float]:
    """ms per shading-only change: render (cached geometry) + PNG encode, as the app does."""
    from explorer.app.lessons import load_lesson
    from explorer.app.state import LessonState
    from explorer.app.widgets import data_url

    st = LessonState.from_lesson(load_lesson(LESSON))
    st.size = size
    st.render()
    out = []
    for i in range(repeats):
        st.material = replace(st.material, ks=0.3 + 0.01 * (i % 2))
        t0 = time.perf_counter()
        frame = st.render()
        data_url(frame.rgb8())
        out.append((time.perf_counter() - t0) * 1e3)
    return out


@contextmanager
def app_page(lesson: str):
    """The lesson app served in this process and one Chromium page of ``lesson`` (1700x1300;
    every request not to this machine aborted); the server stops after."""
    import panel as pn
    from playwright.sync_api import sync_playwright

    from explorer.app import create_app

    port = free_port()
    server = pn.serve({"app": create_app}, port=port, address="127.0.0.1", threaded=True,
                      show=False, websocket_origin=[f"127.0.0.1:{port}"])
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
            page = browser.new_page(viewport={"width": 1700, "height": 1300})
            page.route("**/*", lambda r: r.continue_() if r.request.url.startswith(
                ("http://127.0.0.1", "data:", "blob:")) else r.abort())
            page.goto(f"http://127.0.0.1:{port}/app?lesson={lesson}")
            yield page
            browser.close()
    finally:
        server.stop()


def browser_latency(size: int, changes: int) -> list[float]:
    with app_page(LESSON) as page:
        img = page.locator(".pe-final img")
        img.wait_for(timeout=30000)
        page.locator(".pe-size select").select_option(str(size))
        t0 = time.time()
        while time.time() - t0 < 20:
            w = img.evaluate("e => e.naturalWidth")
            if w == size:
                break
            page.wait_for_timeout(50)
        else:
            raise RuntimeError("the image never reached the requested size")
        img.evaluate(_JS_ARM)
        handle = page.locator(".pe-ks .noUi-handle")
        handle.focus()
        for i in range(changes + 3):  # 3 warm-up presses
            n_before = page.evaluate("window.__pe.times.length")
            handle.press("ArrowRight" if i % 2 == 0 else "ArrowLeft")
            page.wait_for_function("(n) => window.__pe.times.length > n", arg=n_before,
                                   timeout=10000)
            page.wait_for_timeout(120)  # let the release callbacks finish
        times = page.evaluate("window.__pe.times")[3:]
    return times


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--changes", type=int, default=40)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--out", default="docs/benchmarks/app-latency.md")
    args = ap.parse_args(argv)
    if args.changes < 1:
        ap.error("--changes must be >= 1")
    load = os.getloadavg()
    eng = engine_only(args.size)
    times = browser_latency(args.size, args.changes)
    med = statistics.median(times)
    eng_med = statistics.median(eng)
    q = statistics.quantiles(times, n=10) if len(times) >= 10 else [float("nan")] * 9
    now = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    report = f"""# Lesson app latency: slider change to visible image

Command: `python -m explorer.bench.app_latency --changes {args.changes} --size {args.size}`

- date: {now}
- machine: {os.cpu_count()} cores, {platform.machine()}, Python {platform.python_version()},
  load average before the run {load[0]:.2f} (other work on the machine slows every number),
  Chromium from Debian (`/usr/bin/chromium`), headless, driven by Playwright
- lesson `{LESSON}` (UV sphere, Phong shading, one light) at {args.size}x{args.size}
- change: one key press on the k_s slider (shading-only: the engine re-runs the shade stage only)
- measured in the page: `keydown` to the first animation frame after the new PNG's `load`

| | median | p10 | p90 | n |
|---|---|---|---|---|
| browser, key press to visible image | **{med:.1f} ms** | {q[0]:.1f} ms | {q[-1]:.1f} ms | {len(times)} |
| engine only (render + PNG encode), same run | {eng_med:.1f} ms | | | {len(eng)} |

Target: <= 90 ms for shading-only changes. Panel debounces browser-to-server changes by 50 ms
on the server; the app's shading sliders opt out of it (``_priority_changes``: changes that
arrive while a render runs are still merged), so that budget goes to the render instead.
Result: **{'met' if med <= 90 else 'NOT met'}** (median {med:.1f} ms).
Browser / engine-only ratio in this run: {med / eng_med:.2f}.

Where the rest goes: the Python side of the update (status, Bokeh serialisation of the ~130 kB
data URL), the websocket, the DOM update, PNG decode and the next animation frame.
"""
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(report, encoding="utf-8")
    print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
