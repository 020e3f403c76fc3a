"""Screenshots of the lesson app as a class sees it, for docs/screenshots/ (and for looking at).

    python scripts/screenshots.py                      # every lesson at 1280x800 and 1440x900,
                                                       # lesson 14 after a Run and after a click
    python scripts/screenshots.py --lessons 06 14 --sizes 1024x768 --out /tmp/shots

Serves the app in this process (``pn.serve`` in a thread, as the browser tests do), opens each
lesson in Debian's Chromium (Playwright; every non-localhost request is aborted) and saves the
first screen (the viewport, not the whole page: what a student sees without scrolling) as a
compact palette PNG. Slow (a minute or two): not part of the test run.
"""
from __future__ import annotations

import argparse
import io
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))

SIZES = ((1280, 800), (1440, 900))
TOON = "toon"


#: The main area of the page (right of the 310-px sidebar, under the 64-px header).
MAIN = (310, 64)


def save(page, path: Path, colours: int = 256) -> int:
    """The viewport as a palette PNG (``colours`` colours, no dithering): bytes written. Prints
    the largest blank rectangle of the main area."""
    from browser_harness import largest_blank
    from PIL import Image

    shot = page.screenshot()
    vw, vh = page.viewport_size["width"], page.viewport_size["height"]
    bw, bh = largest_blank(shot, (*MAIN, vw, vh))
    print(f"  largest blank area {bw}x{bh} px", flush=True)
    img = Image.open(io.BytesIO(shot)).convert("RGB")
    img = img.quantize(colours, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    img.save(path, optimize=True)
    return path.stat().st_size


def wait(page, cond, timeout=30.0):
    from browser_harness import wait_until

    wait_until(page, cond, timeout)


def open_lesson(page, url, name):
    page.goto(f"{url}?lesson={name}")
    if name.startswith("14"):
        page.locator(".pe-shader-image img").wait_for(timeout=60000)
        wait(page, lambda: int(page.locator(".pe-shader-status-line")
                               .get_attribute("data-version")) >= 1, 60)
    else:
        page.locator(".pe-final img").wait_for(timeout=60000)
        wait(page, lambda: page.locator(".pe-status-line").get_attribute("data-params"))
    page.wait_for_load_state("networkidle")
    page.wait_for_timeout(400)


def shader_shots(page, url, out: Path, size, name) -> list[Path]:
    """Lesson 14 after a Run of the toon preset's code typed in, and after a click on the
    shader's image."""
    from explorer.shaders import preset_source

    w, h = size
    open_lesson(page, url, name)
    status = page.locator(".pe-shader-status-line")
    v0 = int(status.get_attribute("data-version"))
    page.locator(".pe-shader-editor .ace_text-input").focus()
    page.keyboard.press("Control+a")
    page.keyboard.insert_text(preset_source(TOON).replace("BANDS = 4", "BANDS = 3")
                              + "\nprint('bands:', BANDS)\n")
    page.locator(".pe-shader-run button").click()
    wait(page, lambda: int(status.get_attribute("data-version")) > v0, 60)
    page.wait_for_timeout(400)
    shots = [out / f"{name}-after-run-{w}x{h}.png"]
    save(page, shots[-1])
    img = page.locator(".pe-shader-image img")
    img.click(position={"x": 150.5, "y": 140.5})
    page.locator(".pe-story[data-x='150']").wait_for(timeout=30000)
    page.wait_for_timeout(400)
    shots.append(out / f"{name}-after-click-{w}x{h}.png")
    save(page, shots[-1])
    return shots


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "screenshots"))
    ap.add_argument("--lessons", nargs="*", help="lesson name prefixes (default: all)")
    ap.add_argument("--sizes", nargs="*", help="viewport sizes WxH (default 1280x800 1440x900)")
    args = ap.parse_args(argv)
    from browser_harness import launched_chromium, served_app

    from explorer.app.lessons import lesson_names

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes] if args.sizes else SIZES
    names = [n for n in lesson_names()
             if not args.lessons or any(n.startswith(p) for p in args.lessons)]
    total = 0
    with served_app() as url, launched_chromium() as browser:
        for w, h in sizes:
            ctx = browser.new_context(viewport={"width": w, "height": h})
            page = ctx.new_page()
            page.route("**/*", lambda r: r.continue_() if r.request.url.startswith(
                ("http://127.0.0.1", "data:", "blob:")) else r.abort())
            for name in names:
                open_lesson(page, url, name)
                path = out / f"{name}-{w}x{h}.png"
                total += save(page, path)
                print(f"{path} ({path.stat().st_size // 1024} KB)", flush=True)
                if name.startswith("14") and (w, h) in SIZES:
                    for p in shader_shots(page, url, out, (w, h), name):
                        total += p.stat().st_size
                        print(f"{p} ({p.stat().st_size // 1024} KB)", flush=True)
            ctx.close()
    print(f"{total / 1e6:.1f} MB in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
