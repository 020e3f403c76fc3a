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

import numpy as np
import pytest

from browser_harness import CHROMIUM, offline_guard, wait_until

pytestmark = pytest.mark.browser

if not os.path.exists(CHROMIUM):
    pytest.skip("Debian's chromium is not installed (apt-get install chromium)",
                allow_module_level=True)
pytest.importorskip("playwright.sync_api")


class Page:
    """A page in its own browser context, with offline guards and error collection."""

    def __init__(self, browser, url, width=1600, height=1300):
        self.url = url
        self.context = browser.new_context(viewport={"width": width, "height": height},
                                           accept_downloads=True)
        self.page = self.context.new_page()
        self.errors, self.external = offline_guard(self.page)

    def open(self, lesson, query=""):
        self.page.goto(f"{self.url}?lesson={lesson}{query}")
        self.page.locator(".pe-final img").wait_for(timeout=30000)
        self.wait(lambda: self.params() is not None)

    def open_workspace(self, lesson):
        """Open a lesson whose workspace (lesson 14's editor) takes the images' place."""
        self.page.goto(f"{self.url}?lesson={lesson}")
        self.page.locator(".pe-shader-image img").wait_for(timeout=60000)
        self.wait(lambda: int(self.page.locator(".pe-shader-status-line")
                              .get_attribute("data-version")) >= 1, 60)

    def select_lesson(self, name):
        from explorer.app.lessoncard import lesson_label
        from explorer.app.lessons import load_lesson

        self.page.locator(".pe-lesson-select select").select_option(
            label=lesson_label(load_lesson(name)))

    def wait(self, cond, timeout=20.0):
        wait_until(self.page, cond, timeout)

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


# -- a class's view: layout, honest controls, links, downloads ---------------------------------
CLASS_SIZES = [(1280, 800), (1440, 900)]


def box(page, css):
    b = page.page.locator(css).first.bounding_box()
    assert b is not None, f"{css} is not shown"
    return b


def assert_on_screen(page, css, vw, vh):
    b = box(page, css)
    assert b["x"] >= 0 and b["y"] >= 0 and b["x"] + b["width"] <= vw + 0.5 \
        and b["y"] + b["height"] <= vh + 0.5, f"{css} at {b} is not on the {vw}x{vh} screen"


# ---------------------------------------------------------------------------------------------
def test_every_lesson_loads_offline(chromium, app_server):
    """Every lesson opens offline, without an error, with its real first-frame stage times, and
    with the picture on the first screen of a 1280x800 laptop (``check_first_screen``)."""
    vw, vh = CLASS_SIZES[0]
    page = Page(chromium, app_server, vw, vh)
    try:
        _every_lesson(page, vw, vh)
    finally:
        page.close()


def _every_lesson(page, vw, vh):
    from explorer.app.lessons import lesson_names, load_lesson

    names = lesson_names()
    assert len(names) >= 3
    for name in names:
        lesson = load_lesson(name)
        if lesson.panel == "shader":
            page.open_workspace(name)
        else:
            page.open(name)
            # the first view shows the real work: every stage ran for this lesson's first frame
            status = page.page.locator(".pe-status-line")
            page.wait(lambda: "stages run: vertex, clip, project, rasterize, depth" in
                      status.inner_text())
        page.wait(lambda: lesson.title in page.page.locator(".pe-title h2").inner_text())
        assert not page.page.locator(".pe-alert").is_visible(), name
        check_first_screen(page, name, vw, vh)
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
    assert "passwd" not in page.page.locator(".pe-title h2").inner_text()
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
    handles = page.page.locator(".noUi-target:not([disabled]) .noUi-handle")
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


WORKSPACE_FIRST = (".pe-shader-editor", ".pe-shader-image img", ".pe-shader-run button",
                   ".pe-shader-preset select", ".pe-mode select", ".pe-ks .noUi-handle",
                   ".pe-reset button")
IMAGES_FIRST = (".pe-final img", ".pe-buffer img", ".pe-mode select", ".pe-ks .noUi-handle",
                ".pe-n .noUi-handle", ".pe-buffer-select select", ".pe-reset button")


def check_first_screen(page, name, vw, vh):
    """The final image and the buffer (lesson 14: the editor and its image) on the first
    screen, the controls that change them in view, nothing wider than the window; from 1400 px
    the lesson text stands beside them."""
    from explorer.app.lessons import load_lesson

    workspace = load_lesson(name).panel == "shader"
    if not workspace:
        page.wait(lambda: page.page.locator(".pe-buffer img").get_attribute("src"))
    for css in WORKSPACE_FIRST if workspace else IMAGES_FIRST:
        assert_on_screen(page, css, vw, vh)
    width = page.page.evaluate("() => document.documentElement.scrollWidth")
    assert width <= vw, f"{name}: the page is {width} px wide in a {vw} px window"
    right = (".pe-lesson", ".pe-tabs") + (() if workspace else (".pe-downloads",
                                                                 ".pe-status-line"))
    for css in right:
        b = box(page, css)
        assert b["x"] + b["width"] <= vw + 0.5, f"{name}: {css} is cut off at the right"
    if vw >= 1440:
        text = box(page, ".pe-lesson")
        work = box(page, ".pe-shader-image img" if workspace else ".pe-buffer img")
        assert text["x"] >= work["x"] + work["width"] and text["y"] < vh / 3, \
            f"{name}: the lesson text is not beside the images"


def test_the_picture_comes_first_on_a_wide_screen(chromium, app_server):
    """1440x900 (every lesson is checked at 1280x800 by test_every_lesson_loads_offline)."""
    vw, vh = CLASS_SIZES[1]
    page = Page(chromium, app_server, vw, vh)
    try:
        for name in ("01-minimal-pipeline", "08-phong-specular", "11-multiple-lights",
                     "13-putting-it-together"):
            page.open(name)
            check_first_screen(page, name, vw, vh)
        page.check_clean()
    finally:
        page.close()


def test_nothing_is_clipped_at_1280_and_the_story_shows_beside_the_image(chromium, app_server):
    """At 1280x800: a clicked pixel's story opens in the dock pinned to the window, on screen
    with the image, without scrolling, its n·l / n·h / v·r columns in view without a sideways
    scroll; the Reference tab's three images and text fit the window; the lobe plot is shown at
    its natural size (text >= 12 px)."""
    vw, vh = CLASS_SIZES[0]
    page = Page(chromium, app_server, vw, vh)
    try:
        page.open("11-multiple-lights")
        # the sidebar scrolls on its own: the last light's controls and the image at once
        vector = page.page.locator(".pe-light-vector input").last
        vector.scroll_into_view_if_needed()
        assert_on_screen(page, ".pe-final img", vw, vh)
        b = vector.bounding_box()
        assert 0 <= b["y"] and b["y"] + b["height"] <= vh
        page.click_pixel(".pe-final img", 192, 192)
        page.page.locator(".pe-story[data-x='192']").wait_for(timeout=20000)
        main_scroll = "() => document.querySelector('#main').scrollTop"
        assert page.page.evaluate(main_scroll) == 0, "the story made the page scroll"
        dock = box(page, ".pe-dock")
        img = box(page, ".pe-final img")
        assert dock["y"] + dock["height"] <= vh + 0.5 and dock["y"] >= img["y"] + 300, \
            f"the dock {dock} is not on screen under the image {img}"
        for head in ("n·l", "n·h", "v·r", "specular"):
            th = page.page.locator(".pe-lights th", has_text=head).first.bounding_box()
            assert th["x"] + th["width"] <= vw and th["y"] + th["height"] <= vh, head
        host = page.page.locator(".pe-inspector").first
        assert host.evaluate("e => e.scrollWidth <= e.clientWidth + 1"), "a sideways scroll"
        # the dock folds to its title line, and closes
        page.page.locator(".pe-dock-fold button").click()
        page.wait(lambda: not page.page.locator(".pe-story").is_visible())
        page.page.locator(".pe-dock-close button").click()
        page.wait(lambda: not page.page.locator(".pe-dock").is_visible())

        page.page.locator(".bk-tab", has_text="Reference").click()
        page.page.locator(".pe-show-ref input").check()
        page.page.locator(".pe-metrics").wait_for(timeout=30000)
        page.page.locator(".pe-ref-which button", has_text="engine").click()
        page.page.locator(".pe-ref-engine img").wait_for(timeout=20000)
        assert not page.page.locator(".pe-ref img").is_visible()
        for css in (".pe-ref-engine img", ".pe-ref-heat img", ".pe-ref-metrics"):
            el = page.page.locator(css).first
            el.scroll_into_view_if_needed()
            b = el.bounding_box()
            assert b["x"] >= 0 and b["x"] + b["width"] <= vw, f"{css} is cut off: {b}"

        page.open("10-shininess-lobe")
        img = page.page.locator(".pe-lobe img")
        img.wait_for(timeout=20000)
        natural, shown = img.evaluate("e => [e.naturalWidth, e.getBoundingClientRect().width]")
        assert natural == shown, "the lobe plot is scaled (its text would shrink below 12 px)"
        b = page.page.locator(".pe-tabs").first.bounding_box()
        assert b["x"] + b["width"] <= vw
        page.check_clean()
    finally:
        page.close()


def test_no_blank_area_over_200_px_at_1440_and_usable_at_1024(chromium, app_server):
    from browser_harness import largest_blank

    vw, vh = CLASS_SIZES[1]
    page = Page(chromium, app_server, vw, vh)
    try:
        for name in ("05-phong-shading", "11-multiple-lights", "13-putting-it-together",
                     "14-programmable-shading"):
            page.open_workspace(name) if name.startswith("14") else page.open(name)
            page.page.wait_for_timeout(300)
            for scroll in (0, 700):
                page.page.evaluate(f"() => document.querySelector('#main').scrollTo(0, {scroll})")
                page.page.wait_for_timeout(150)
                w, h = largest_blank(page.page.screenshot(), (310, 64, vw, vh))
                assert not (w > 200 and h > 200), f"{name}: a {w}x{h} blank area (scroll {scroll})"
        page.check_clean()
    finally:
        page.close()
    page = Page(chromium, app_server, 1024, 768)
    try:
        page.open("05-phong-shading")
        assert page.page.evaluate("() => document.documentElement.scrollWidth") <= 1024
        for css in (".pe-final img", ".pe-buffer img", ".pe-lesson"):
            el = page.page.locator(css).first
            el.scroll_into_view_if_needed()
            b = el.bounding_box()
            assert b["x"] >= 0 and b["x"] + b["width"] <= 1024, f"{css} at 1024 px: {b}"
        page.open_workspace("14-programmable-shading")
        assert page.page.evaluate("() => document.documentElement.scrollWidth") <= 1024
        for css in (".pe-shader-editor", ".pe-shader-image img", ".pe-shader-run button"):
            b = box(page, css)
            assert b["x"] >= 0 and b["x"] + b["width"] <= 1024, f"{css} at 1024 px: {b}"
        page.check_clean()
    finally:
        page.close()


def slider_value(page, css) -> float:
    """The value a slider's label shows ("k_s (specular): 0.60" -> 0.6)."""
    text = page.page.locator(f"{css} .bk-slider-title").first.inner_text()
    return float(text.rsplit(":", 1)[1])


def test_labels_show_the_values_in_use_after_a_lesson_switch(app_page):
    page = app_page
    page.open("11-multiple-lights")
    assert page.params()["n"] == 48
    page.select_lesson("12-ambient")
    page.wait(lambda: page.params()["scene"] == "torus")
    page.page.wait_for_timeout(300)
    p = page.params()
    assert p["n"] == 32
    n_label = page.page.locator(".pe-n").get_by_text("shininess").first.inner_text()
    assert n_label.endswith(": 32"), n_label
    for css, key in ((".pe-ka", "ka"), (".pe-kd", "kd"), (".pe-ks", "ks")):
        assert slider_value(page, css) == pytest.approx(p[key], abs=0.005), css
    # idle controls: disabled in the unlit modes, with the reason beside them
    page.page.locator(".pe-mode select").select_option("zbuffer")
    page.wait(lambda: page.params()["mode"] == "zbuffer")
    page.wait(lambda: page.page.locator(".pe-ks .noUi-target").get_attribute("disabled")
              is not None)
    assert "no effect in zbuffer mode" in page.page.locator(".pe-idle-note i").inner_text()
    assert page.page.locator(".pe-hint").first.is_visible()
    page.check_clean()


def test_one_style_whichever_way_a_lesson_is_opened(chromium, app_server):
    """Lesson 8 opened by its address and through the menu (after an unlit lesson, whose
    material sliders were disabled) looks the same: heading and text sizes, boxes, colours."""
    probes = {".pe-title h2": "fontSize", ".pe-lesson-text p": "fontSize",
              ".pe-prompts li": "fontSize", ".pe-ka .noUi-connect": "backgroundColor",
              ".pe-light-card": "backgroundColor", ".pe-check-input-0 input": "width"}

    def look(page):
        out = {}
        for css, prop in probes.items():
            out[css] = page.page.locator(css).first.evaluate(f"e => getComputedStyle(e).{prop}")
        for css in (".pe-final img", ".pe-buffer img", ".pe-lesson"):
            b = box(page, css)
            out[css] = (b["x"], b["y"], b["width"])
        return out

    def same(x, y):
        """The same styles, and the same boxes to within a pixel (a flex layout's fractional
        widths round either way)."""
        boxes = (".pe-final img", ".pe-buffer img", ".pe-lesson")
        return ({k: v for k, v in x.items() if k not in boxes}
                == {k: v for k, v in y.items() if k not in boxes}
                and all(abs(p - q) <= 1.0 for k in boxes for p, q in zip(x[k], y[k])))

    vw, vh = CLASS_SIZES[1]
    a, b = Page(chromium, app_server, vw, vh), Page(chromium, app_server, vw, vh)
    try:
        a.open("08-phong-specular")
        a.page.wait_for_timeout(300)
        b.open("01-minimal-pipeline")
        b.select_lesson("08-phong-specular")
        b.wait(lambda: b.params()["mode"] == "phong" and b.params()["scene"] == "sphere")
        b.page.wait_for_timeout(500)
        assert same(look(a), look(b)), (look(a), look(b))
        a.check_clean()
        b.check_clean()
    finally:
        a.close()
        b.close()


def test_the_address_is_a_link_to_the_state(chromium, app_server):
    lesson = "08-phong-specular"
    a = Page(chromium, app_server)
    b = Page(chromium, app_server)
    try:
        a.open(lesson, "&ks=0.8&n=64&buffer=normal")
        p = a.params()
        assert p["ks"] == 0.8 and p["n"] == 64
        assert slider_value(a, ".pe-ks") == 0.8
        assert a.page.locator(".pe-buffer-select select").input_value() == "normal"
        v0 = a.status()[0]
        a.press_slider(".pe-ks", "ArrowRight", 1)
        a.wait(lambda: a.status()[0] > v0 and "ks=0.81" in a.page.url)
        assert f"lesson={lesson}" in a.page.url and "n=64" in a.page.url
        link = a.page.url
        b.page.goto(link)
        b.page.locator(".pe-final img").wait_for(timeout=30000)
        b.wait(lambda: b.params() is not None and b.params()["ks"] == 0.81)
        assert b.params() == a.params()
        assert np.array_equal(b.image(), a.image())
        a.check_clean()
        b.check_clean()
    finally:
        a.close()
        b.close()


def test_downloads_are_the_pixels_shown(app_page):
    from PIL import Image

    page = app_page
    page.open("05-phong-shading")

    def download(css):
        with page.page.expect_download() as info:
            page.page.locator(f"{css} button").click()
        d = info.value
        return d.suggested_filename, open(d.path(), "rb").read()

    name, data = download(".pe-dl-final")
    assert name == "05-phong-shading-phong-final.png"
    shown = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    assert np.array_equal(shown, page.image())
    _, frame = engine_image("05-phong-shading", page.params())
    assert np.array_equal(shown, frame.rgb8())
    name, data = download(".pe-dl-buffer")
    assert np.array_equal(np.asarray(Image.open(io.BytesIO(data)).convert("RGB")),
                          page.image(".pe-buffer img"))
    page.click_pixel(".pe-final img", 150, 140)
    page.page.locator(".pe-story[data-x='150']").wait_for(timeout=20000)
    page.wait(lambda: page.page.locator(".pe-dl-story button").is_enabled())
    name, data = download(".pe-dl-story")
    assert name.endswith("pixel-150-140.txt")
    assert str(frame.explain(150, 140)) in data.decode("utf-8")
    page.check_clean()


def test_an_empty_obj_upload_says_so(app_page):
    page = app_page
    page.open("05-phong-shading")
    upload = page.page.locator(".pe-upload input[type=file]")
    upload.set_input_files([{"name": "bad.ply", "mimeType": "application/octet-stream",
                             "buffer": b"ply\nnonsense\n"}])
    alert = page.page.locator(".pe-alert")
    message = alert.locator("p").first
    page.wait(lambda: alert.is_visible() and "bad.ply" in message.inner_text())
    upload.set_input_files([{"name": "empty.obj", "mimeType": "text/plain", "buffer": b""}])
    page.wait(lambda: "empty.obj" in message.inner_text())
    text = message.inner_text()
    assert "empty" in text and "bad.ply" not in text
    assert page.params()["scene"] == "sphere"
    page.check_clean()
