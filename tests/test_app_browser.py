"""The lesson app in a real browser: Debian's Chromium (/usr/bin/chromium) driven by Playwright.

One Panel server per test process (session fixture, free port, so it works under pytest-xdist),
one Chromium per process. Every page routes non-localhost requests to abort() and the test fails
on any console error, page error or failed request: that is the proof the app works offline.
"""
from __future__ import annotations

import base64
import io
import json
import os
import socket
import time

import numpy as np
import pytest

pytestmark = pytest.mark.browser

CHROMIUM = "/usr/bin/chromium"
LAUNCH_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync"]

if not os.path.exists(CHROMIUM):
    pytest.skip("Debian's chromium is not installed (apt-get install chromium)",
                allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def app_server():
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
    yield url
    server.stop()


@pytest.fixture(scope="session")
def chromium():
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
        yield browser
        browser.close()


class Page:
    """A page in its own browser context, with offline guards and error collection."""

    def __init__(self, browser, url):
        self.url = url
        self.context = browser.new_context(viewport={"width": 1600, "height": 1300})
        self.errors, self.external = [], []
        self.page = self.context.new_page()
        self.page.route("**/*", self._route)
        self.page.on("console", lambda m: self.errors.append(f"console {m.type}: {m.text}")
                     if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(f"page error: {e}"))
        self.page.on("requestfailed", lambda r: self.errors.append(
            f"request failed: {r.url} {r.failure}"))
        self.page.on("websocket", lambda ws: None if ws.url.startswith("ws://127.0.0.1")
                     else self.external.append(ws.url))

    def _route(self, route):
        u = route.request.url
        if u.startswith(("http://127.0.0.1", "http://localhost", "data:", "blob:")):
            route.continue_()
        else:
            self.external.append(u)
            route.abort()

    def open(self, lesson):
        self.page.goto(f"{self.url}?lesson={lesson}")
        self.page.locator(".pe-final img").wait_for(timeout=30000)
        self.wait(lambda: self.params() is not None)

    def wait(self, cond, timeout=20.0):
        t0 = time.time()
        while time.time() - t0 < timeout:
            try:
                if cond():
                    return
            except Exception:
                pass
            self.page.wait_for_timeout(50)
        raise AssertionError("timed out waiting for the page")

    def status(self):
        el = self.page.locator(".pe-status-line")
        return int(el.get_attribute("data-version")), json.loads(el.get_attribute("data-params"))

    def params(self):
        return self.status()[1]

    def image(self, css=".pe-final img") -> np.ndarray:
        """The PNG the page shows, decoded: (H, W, 3) uint8."""
        from PIL import Image

        src = self.page.locator(css).get_attribute("src")
        assert src.startswith("data:image/png;base64,")
        return np.asarray(Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1])))
                          .convert("RGB"))

    def press_slider(self, css, key="ArrowRight", times=1):
        handle = self.page.locator(f"{css} .noUi-handle")
        handle.focus()
        for _ in range(times):
            handle.press(key)

    def click_pixel(self, css, x, y):
        """Click the centre of image pixel (x, y) (the image is shown at its natural size)."""
        self.page.locator(css).click(position={"x": x + 0.5, "y": y + 0.5})

    def check_clean(self):
        assert not self.external, f"external requests: {self.external}"
        assert not self.errors, "\n".join(self.errors)

    def close(self):
        self.context.close()


@pytest.fixture
def app_page(chromium, app_server):
    p = Page(chromium, app_server)
    yield p
    p.close()


def engine_image(lesson_name, params):
    from explorer.app.lessons import load_lesson
    from explorer.app.state import LessonState

    st = LessonState.from_params(load_lesson(lesson_name), params)
    return st, st.render()


# ---------------------------------------------------------------------------------------------
def test_every_lesson_loads_offline(app_page):
    page = app_page
    from explorer.app.lessons import lesson_names, load_lesson

    names = lesson_names()
    assert len(names) >= 3
    for name in names:
        page.open(name)
        title = load_lesson(name).title
        page.wait(lambda: title in page.page.locator(".pe-lesson-text h1").inner_text())
        assert not page.page.locator(".pe-alert").is_visible(), name
        page.page.wait_for_load_state("networkidle")
        page.check_clean()


def test_ks_changes_the_image_exactly(app_page):
    page = app_page
    lesson = "05-phong-shading"
    page.open(lesson)
    v0, p0 = page.status()
    before = page.image()
    page.press_slider(".pe-ks", "ArrowRight", 5)
    target = round(p0["ks"] + 0.05, 6)
    page.wait(lambda: abs(page.params()["ks"] - target) < 1e-9 and page.status()[0] > v0)
    page.page.wait_for_timeout(300)  # let any merged events settle
    params = page.params()
    shown = page.image()
    assert not np.array_equal(shown, before), "moving k_s did not change the image"
    _, frame = engine_image(lesson, params)
    assert np.array_equal(shown, frame.rgb8()), "the page's image is not the engine's image"
    page.check_clean()


def test_click_shows_the_pixel_story(app_page):
    page = app_page
    lesson = "05-phong-shading"
    page.open(lesson)
    params = page.params()
    _, frame = engine_image(lesson, params)
    ys, xs = np.nonzero(frame.face >= 0)
    x, y = int(xs[len(xs) // 3]), int(ys[len(ys) // 3])
    page.click_pixel(".pe-final img", x, y)
    story = page.page.locator(".pe-story")
    try:
        page.wait(lambda: story.get_attribute("data-x") == str(x)
                  and story.get_attribute("data-y") == str(y))
    except AssertionError:
        raise AssertionError(f"clicked ({x}, {y}); the inspector shows "
                             f"({story.get_attribute('data-x')}, {story.get_attribute('data-y')})")
    from explorer.app.inspector import fmt

    expect = frame.explain(x, y)
    assert page.page.locator(".pe-face").inner_text() == str(expect.visible["face"])
    assert int(frame.face[y, x]) == expect.visible["face"]
    for term, value in expect.terms.items():
        cell = page.page.locator(f".pe-term[data-term='{term}']")
        assert cell.inner_text() == fmt(value), term
    text = page.page.locator(".pe-story").inner_text()
    for li in expect.sites[0]["lights"]:
        assert fmt(li["n.l"]) in text and fmt(li["r"]) in text
    page.check_clean()


def test_reference_pane_shows(app_page):
    page = app_page
    page.open("05-phong-shading")
    page.page.locator(".bk-tab", has_text="Reference").click()
    page.page.locator(".pe-show-ref input").check()
    metrics = page.page.locator(".pe-metrics")
    metrics.wait_for(timeout=30000)
    assert "compared" in metrics.inner_text()
    ref = page.image(".pe-ref img")
    assert ref.shape[:2] == (page.params()["size"],) * 2 and ref.max() > 0
    page.image(".pe-ref-heat img")
    page.check_clean()


def test_two_contexts_are_independent(chromium, app_server):
    a, b = Page(chromium, app_server), Page(chromium, app_server)
    try:
        lesson = "05-phong-shading"
        a.open(lesson)
        b.open(lesson)
        b_before, pb = b.image(), b.params()
        va, pa = a.status()
        a.press_slider(".pe-ks", "ArrowRight", 10)
        a.wait(lambda: a.status()[0] > va and abs(a.params()["ks"] - pa["ks"] - 0.1) < 1e-9)
        b.page.wait_for_timeout(300)
        assert b.params() == pb
        assert np.array_equal(b.image(), b_before)
        a.check_clean()
        b.check_clean()
    finally:
        a.close()
        b.close()


def test_bad_lesson_name_gives_a_message(app_page):
    page = app_page
    page.page.goto(f"{page.url}?lesson=../../etc/passwd")
    page.page.locator(".pe-final img").wait_for(timeout=30000)
    alert = page.page.locator(".pe-alert")
    page.wait(lambda: alert.is_visible()
              and "no lesson" in alert.locator("p").first.inner_text())
    assert "passwd" not in page.page.locator(".pe-lesson-text h1").inner_text()
    page.check_clean()


def test_check_question_is_verified_by_the_engine(app_page):
    page = app_page
    page.open("06-lambert-cosine-law")
    page.page.locator(".pe-check-input-0 input").fill("1/2")
    page.page.locator(".pe-check-button-0 button").click()
    verdict = page.page.locator(".pe-check-result-0 .pe-verdict")
    verdict.wait_for(timeout=20000)
    assert verdict.get_attribute("data-ok") == "1" and "0.5" in verdict.inner_text()
    page.page.locator(".pe-check-input-0 input").fill("0.7")
    page.page.locator(".pe-check-button-0 button").click()
    page.wait(lambda: verdict.get_attribute("data-ok") == "0")
    page.check_clean()


def test_every_slider_moves_without_error(app_page):
    page = app_page
    page.open("11-multiple-lights")
    handles = page.page.locator(".noUi-handle")
    count = handles.count()
    assert count >= 10  # k_a, k_d, k_s, n, I_a, 3 light intensities, 4 camera sliders
    for i in range(count):
        v0, p0 = page.status()
        handles.nth(i).focus()
        handles.nth(i).press("ArrowRight")
        page.wait(lambda: page.status()[0] > v0 and page.params() != p0)
    page.check_clean()
    # the pixel story follows the latest image
    page.click_pixel(".pe-final img", 192, 192)
    page.page.locator(".pe-story[data-x='192']").wait_for(timeout=20000)
    page.check_clean()
