"""Latency of lesson 14 with a visitor's shader: slider change -> new shader image.

    python -m explorer.bench.shader_latency [--changes 40] [--size 384] [--no-browser]
                                    [--out docs/benchmarks/shader-latency.md]

Two measurements of the same change, a key press on the k_s slider (shading only), with the
toon preset typed in as if it were the visitor's own code (so it runs in the sandbox):

1. server side, no browser: the lesson app's work for one change — the built-in render and its
   PNG (the app's own update), then the shader editor's: ``render(..., shader=proxy)`` with the
   site arrays sent to the session's warm sandbox and the (K, 3) answer back, the comparison and
   three PNGs. In the same run, the same with the preset run in this process (what
   ``--no-user-code`` does) and with no shader at all: the ratios say what the sandbox costs.
2. in Debian's Chromium (Playwright), the app served in-process: ``keydown`` to the first
   animation frame after the new SHADER image's ``load`` — what the visitor waits for.

Target (issue 17): p95 <= 150 ms at 384x384 on 2 cores. Writes a Markdown report.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

LESSON = "14-programmable-shading"
PRESET = "toon"

_JS_ARM = """([shader, main]) => {
  // keydown -> the first animation frame after each image's next load
  window.__ps = {shader: [], main: [], t0: null, seen: {shader: true, main: true}};
  document.addEventListener('keydown', () => {
    window.__ps.t0 = performance.now();
    window.__ps.seen = {shader: false, main: false};
  }, true);
  for (const [name, img] of [['shader', shader], ['main', main]]) {
    img.addEventListener('load', () => {
      requestAnimationFrame(() => {
        if (window.__ps.t0 !== null && !window.__ps.seen[name]) {
          window.__ps[name].push(performance.now() - window.__ps.t0);
          window.__ps.seen[name] = true;
        }
      });
    });
  }
}"""


def p95(xs):
    return statistics.quantiles(xs, n=20)[-1] if len(xs) >= 20 else max(xs)


def server_side(size: int, repeats: int) -> dict:
    """ms per k_s change: {"sandbox": [...], "in_process": [...], "builtin_only": [...]}, the
    three kinds interleaved change by change (the machine's load hits all alike)."""
    from explorer.app.lessons import load_lesson
    from explorer.app.shader_lesson import ShaderEditor
    from explorer.app.state import LessonState
    from explorer.app.widgets import data_url
    from explorer.shaders import preset_source

    def make(user_code):
        st = LessonState.from_lesson(load_lesson(LESSON))
        st.size = size
        st.render()
        ed = ShaderEditor(st, user_code=user_code)
        if user_code:
            ed.editor.value = preset_source(PRESET) + "\n"   # the visitor's text: sandboxed
        else:
            ed.preset.value = PRESET                         # a preset, run in this process
        if ed.message.object:
            raise RuntimeError(f"the shader did not run: {ed.message.object}")
        return st, ed

    runs = {"sandbox": make(True), "in_process": make(False)}
    plain = LessonState.from_lesson(load_lesson(LESSON))
    plain.size = size
    plain.render()
    out = {k: [] for k in ("sandbox", "in_process", "builtin_only")}
    try:
        for i in range(repeats + 3):
            ks = 0.2 + 0.01 * i        # a new value every time (no cached result)
            for name, (st, ed) in runs.items():
                st.material = replace(st.material, ks=ks)
                t0 = time.perf_counter()
                data_url(st.render().rgb8())       # the app's own update
                ed.refresh(live=True)              # the editor's
                ms = (time.perf_counter() - t0) * 1e3
                if ed.message.object:
                    raise RuntimeError(f"the shader failed: {ed.message.object}")
                if i >= 3:
                    out[name].append(ms)
            plain.material = replace(plain.material, ks=ks)
            t0 = time.perf_counter()
            data_url(plain.render().rgb8())
            if i >= 3:
                out["builtin_only"].append((time.perf_counter() - t0) * 1e3)
    finally:
        for _, ed in runs.values():
            ed.close()
    return out


def browser_latency(size: int, changes: int) -> tuple[list[float], list[float]]:
    """ms from key press to the visible shader image, and to the visible main image (the
    app's own, the same-run peer), per k_s step."""
    from explorer.bench.app_latency import app_page
    from explorer.shaders import preset_source

    with app_page(LESSON) as page:
        img = page.locator(".pe-shader-image img")
        img.wait_for(timeout=60000)
        page.locator(".pe-size select").select_option(str(size))
        status = page.locator(".pe-shader-status-line")
        # the visitor's code: the toon preset typed into the editor, run with Ctrl+Enter
        page.locator(".pe-shader-editor .ace_text-input").focus()
        page.keyboard.press("Control+a")
        page.keyboard.insert_text(preset_source(PRESET) + "\n# mine\n")
        page.keyboard.press("Control+Enter")
        t0 = time.time()
        while time.time() - t0 < 30:
            if img.evaluate("e => e.naturalWidth") == size and \
                    status.get_attribute("data-runs") not in (None, "0"):
                break
            page.wait_for_timeout(50)
        else:
            raise RuntimeError("the shader image never reached the requested size")
        page.wait_for_timeout(500)
        # (lesson 14 shows the editor in the place of the app's own images: the peer is
        # the built-in model's picture, which the editor's update brings with the shader's)
        page.evaluate(_JS_ARM, [img.element_handle(),
                                page.locator(".pe-shader-builtin img").element_handle()])
        handle = page.locator(".pe-ks .noUi-handle")
        handle.focus()
        for i in range(changes + 3):  # 3 warm-up presses
            n_before = page.evaluate("window.__ps.shader.length")
            handle.press("ArrowLeft")         # a new k_s every time (no cached result)
            page.wait_for_function("(n) => window.__ps.shader.length > n", arg=n_before,
                                   timeout=10000)
            page.wait_for_timeout(150)
        times = page.evaluate("window.__ps.shader")[3:]
        main_times = page.evaluate("window.__ps.main")[3:]
    return times, main_times


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--changes", type=int, default=40)
    ap.add_argument("--size", type=int, default=384)
    ap.add_argument("--no-browser", action="store_true", help="server side only")
    ap.add_argument("--out", default="docs/benchmarks/shader-latency.md")
    args = ap.parse_args(argv)
    if args.changes < 1:
        ap.error("--changes must be >= 1")
    load = os.getloadavg()
    srv = server_side(args.size, args.changes)
    times, main_times = ([], []) if args.no_browser else browser_latency(args.size,
                                                                            args.changes)
    now = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    med = {k: statistics.median(v) for k, v in srv.items()}
    rows = "\n".join(
        f"| {label} | {med[k]:.1f} ms | {p95(srv[k]):.1f} ms | {len(srv[k])} |"
        for k, label in (("sandbox", "visitor's shader (sandbox): app update + shader update"),
                         ("in_process", "the same preset in this process (--no-user-code)"),
                         ("builtin_only", "no shader: the app's own update only")))
    browser = ""
    if times:
        browser = (f"| **browser: key press to visible shader image** | "
                   f"**{statistics.median(times):.1f} ms** | **{p95(times):.1f} ms** | "
                   f"{len(times)} |\n"
                   f"| browser, same presses: key press to the built-in model's image | "
                   f"{statistics.median(main_times):.1f} ms | {p95(main_times):.1f} ms | "
                   f"{len(main_times)} |\n")
    target = p95(times) if times else p95(srv["sandbox"])
    report = f"""# Lesson 14 latency: slider change with a visitor's shader

Command: `python -m explorer.bench.shader_latency --changes {args.changes} --size {args.size}"""\
        f"""{' --no-browser' if args.no_browser else ''}`

- date: {now}
- machine: {os.cpu_count()} cores, {platform.machine()}, Python {platform.python_version()},
  load average before the run {load[0]:.2f} (shared machine: other work slows every number)
- lesson `{LESSON}` (UV sphere, 10 bands, one light) at {args.size}x{args.size}, mode phong
  (one shader site per visible pixel), the `{PRESET}` preset as the visitor's code
- change: one k_s step (shading only), to a value not seen before (a value seen in one of the
  last two renders would come from the engine's stage cache)

| | median | p95 | n |
|---|---|---|---|
{browser}{rows}

Same-run ratios: sandbox / in-process {med['sandbox'] / med['in_process']:.2f}, sandbox / no
shader {med['sandbox'] / med['builtin_only']:.2f}.
Target: p95 <= 150 ms. Result: **{'met' if target <= 150 else 'NOT met'}** (p95
{target:.1f} ms{', browser' if times else ', server side'}).
"""
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(report, encoding="utf-8")
    print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
