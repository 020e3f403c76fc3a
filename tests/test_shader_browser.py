"""Lesson 14 in a real browser (Debian's Chromium via Playwright): type a shader, run it, see it;
and a hostile visitor does not stop another one.

Offline like the other browser tests: every non-localhost request is aborted and any console
error, page error or failed request fails the test (the code editor, Ace, must come from the
app's own /static).
"""
from __future__ import annotations

import base64
import io
import os
import time

import numpy as np
import pytest

from browser_harness import CHROMIUM, offline_guard, wait_until

pytestmark = pytest.mark.browser
LESSON = "14-programmable-shading"

if not os.path.exists(CHROMIUM):
    pytest.skip("Debian's chromium is not installed (apt-get install chromium)",
                allow_module_level=True)
pytest.importorskip("playwright.sync_api")

TOON_BY_HAND = '''import numpy as np

print("three <bands>")


def fragment(s):
    m = s.material
    C = np.asarray(m.color)
    rgb = np.zeros_like(s.P) + m.ka * s.ambient * C
    for light in s.lights:
        nl = np.maximum(np.sum(s.n * light.l, axis=1), 0)
        band = np.floor(3 * nl) / 2
        rgb += m.kd * np.minimum(band, 1)[:, None] * C * light.I
    return rgb
'''
LOOP = "def fragment(s):\n    while True:\n        pass\n"


class ShaderPage:
    def __init__(self, browser, url):
        self.context = browser.new_context(viewport={"width": 1280, "height": 800})
        self.page = self.context.new_page()
        self.errors, self.external = offline_guard(self.page)
        self.page.goto(f"{url}?lesson={LESSON}")
        self.wait(lambda: self.version() >= 1, 60)

    def wait(self, cond, timeout=20.0):
        try:
            wait_until(self.page, cond, timeout)
        except AssertionError:   # say what the page shows (an error, a server problem)
            raise AssertionError(f"timed out waiting for the page; it says: {self.message()!r}; "
                                 f"errors: {self.errors}") from None

    def status(self, key):
        return self.page.locator(".pe-shader-status-line").get_attribute(f"data-{key}")

    def version(self) -> int:
        return int(self.status("version"))

    def message(self) -> str:
        loc = self.page.locator(".pe-shader-error, .pe-shader-note")
        return loc.first.inner_text() if loc.count() else ""

    def image(self, css=".pe-shader-image img") -> np.ndarray:
        from PIL import Image

        src = self.page.locator(css).get_attribute("src")
        return np.asarray(Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1])))
                          .convert("RGB"))

    def type_shader(self, source: str, run="ctrl+enter"):
        box = self.page.locator(".pe-shader-editor .ace_text-input")
        box.focus()
        self.page.keyboard.press("Control+a")
        self.page.keyboard.insert_text(source)
        if run == "ctrl+enter":
            self.page.keyboard.press("Control+Enter")
        else:
            self.page.locator(".pe-shader-run button").click()

    def check_clean(self):
        assert not self.external, self.external
        assert not self.errors, "\n".join(self.errors)

    def close(self):
        self.context.close()


def expected(source, mode, side):
    from explorer.app.lessons import load_lesson
    from explorer.app.state import LessonState
    from explorer.shaders.load import compile_shader
    from pipeline import render

    st = LessonState.from_lesson(load_lesson(LESSON))
    return render(st.scene, st.camera, mode=mode, size=(side, side), specular=st.specular,
                  shader=compile_shader(source)).rgb8()


def test_type_a_shader_run_it_and_flip_the_sites(app_server, chromium, tmp_path):
    pg = ShaderPage(chromium, app_server)
    try:
        assert pg.status("max-levels") == "0"          # the default shader is the built-in
        side = pg.image().shape[0]
        v0 = pg.version()
        pg.type_shader(TOON_BY_HAND)
        pg.wait(lambda: pg.version() > v0)
        assert pg.message().strip() == ""
        assert np.array_equal(pg.image(), expected(TOON_BY_HAND, "phong", side))
        assert int(pg.status("max-levels")) > 0
        v1 = pg.version()
        pg.page.locator(".pe-shader-sites button", has_text="per vertex").click()
        pg.wait(lambda: pg.version() > v1 and pg.status("mode") == "gouraud")
        assert np.array_equal(pg.image(), expected(TOON_BY_HAND, "gouraud", side))
        # what it printed, escaped
        out = pg.page.locator(".pe-shader-output pre")
        pg.wait(lambda: "three <bands>" in out.inner_text())
        # an error: the message names the line, the last image stays; Run runs it once
        good = pg.image()
        v2, runs = pg.version(), int(pg.status("runs"))
        pg.type_shader(TOON_BY_HAND.replace("band = np.floor(3 * nl) / 2",
                                            "band = np.floor(3 * nl) / 2 + undefined"),
                       run="button")
        pg.wait(lambda: "line 12" in pg.message())
        assert "NameError" in pg.message()
        assert pg.version() == v2 and np.array_equal(pg.image(), good)
        # a slider move: a new picture from the last good code, and the error stays, saying so
        handle = pg.page.locator(".pe-ks .noUi-handle")
        handle.focus()
        handle.press("ArrowRight")
        pg.wait(lambda: pg.version() > v2)
        assert int(pg.status("runs")) == runs + 1, "one Run press, one run"
        error = pg.page.locator(".pe-shader-error")
        # (the new picture and the error's restatement are two updates of the page)
        pg.wait(lambda: error.get_attribute("data-stale") == "1")
        assert "NameError" in error.inner_text() and error.get_attribute("data-stale") == "1"
        assert "last code that ran without an error" in error.inner_text()
        # a click on the shader's image: its story in the dock, beside it, no scrolling
        pg.page.locator(".pe-shader-image img").click(position={"x": 150.5, "y": 140.5})
        pg.page.locator(".pe-story[data-x='150']").wait_for(timeout=20000)
        assert "your shader returned" in pg.page.locator(".pe-story").inner_text()
        dock = pg.page.locator(".pe-dock").bounding_box()
        assert dock["y"] + dock["height"] <= 800.5
        pg.check_clean()
    finally:
        pg.close()


def test_a_hostile_session_leaves_another_working(app_server, chromium):
    attacker, visitor = ShaderPage(chromium, app_server), ShaderPage(chromium, app_server)
    try:
        side = visitor.image().shape[0]
        v_before = visitor.version()
        attacker.type_shader(LOOP)
        t0 = time.time()
        attacker.page.wait_for_timeout(300)          # the loop is running now
        visitor.page.locator(".pe-shader-preset select").select_option(label="Toon (quantised n·l)")
        visitor.wait(lambda: visitor.version() > v_before)
        visitor_done = time.time() - t0
        from explorer.shaders import preset_source

        assert np.array_equal(visitor.image(), expected(preset_source("toon"), "phong", side))
        attacker.wait(lambda: "longer than 2 s" in attacker.message(), 30)
        attacker_done = time.time() - t0
        # served while the attacker's shader was still looping (it runs for the full 2 s)
        assert visitor_done < attacker_done
        attacker.check_clean()
        visitor.check_clean()
    finally:
        attacker.close()
        visitor.close()
