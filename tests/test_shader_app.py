"""Lesson 14's shader editor without a browser: the app's path for a visitor's shader.

The component (``ShaderEditor``) runs synchronously outside a server, so these tests drive it as
the page does (preset menu, Run, the site selector) and read its panes. Each hostile shader is an
attack on the server: it must get a clear message in the page, leave the last good image, never
run in this process, and leave the editor able to run the next shader.
"""
from __future__ import annotations

import base64
import io
import os
import threading
import time

import numpy as np
import pytest
from PIL import Image

from explorer.app.lessons import load_lesson
from explorer.app.shader_lesson import (SandboxShader, ShaderEditor, ShaderRunError,
                                        user_code_enabled)
from explorer.app.state import LessonState
from explorer.shaders import load_preset, preset_source
from pipeline import render

SIDE = 64


@pytest.fixture
def state():
    st = LessonState.from_lesson(load_lesson("14-programmable-shading"))
    st.size = SIDE
    return st


@pytest.fixture
def editor(state):
    ed = ShaderEditor(state, user_code=True)
    yield ed
    ed.close()


def shown(pane) -> np.ndarray:
    src = pane.src
    assert src.startswith("data:image/png;base64,")
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1])))
                      .convert("RGB"))


def error_text(ed) -> str:
    return ed.message.object or ""


def run(ed, source):
    ed.editor.value = source       # what Ctrl+Enter does in the page


def expected(state, preset, mode=None):
    return render(state.scene, state.camera, mode=mode or state.mode, size=(SIDE, SIDE),
                  specular=state.specular, shader=load_preset(preset)).rgb8()


def test_default_shader_equals_the_builtin_and_toon_shows_its_bands(editor, state):
    editor.refresh()
    assert editor.version == 1 and editor.shader is not None
    builtin = state.render().rgb8()
    assert np.array_equal(shown(editor.shader_image), builtin)
    assert np.array_equal(shown(editor.builtin_image), builtin)
    assert shown(editor.diff_image)[state.frame.face >= 0].max() == 0
    run(editor, preset_source("toon"))
    assert error_text(editor) == ""
    assert np.array_equal(shown(editor.shader_image), expected(state, "toon"))
    assert shown(editor.diff_image).max() > 0


def test_sites_selector_runs_the_same_shader_per_face_vertex_and_pixel(editor, state):
    editor.preset.value = "toon"
    images = {}
    for mode in ("flat", "gouraud", "phong"):
        editor.sites.value = mode
        assert state.mode == mode
        images[mode] = shown(editor.shader_image)
        assert np.array_equal(images[mode], expected(state, "toon", mode))
        assert f"data-mode='{mode}'" in editor.status.object
    assert not np.array_equal(images["gouraud"], images["phong"])
    assert not np.array_equal(images["flat"], images["gouraud"])


def test_a_slider_change_reaches_the_shader(editor, state):
    from dataclasses import replace

    editor.preset.value = "lambert"
    before = shown(editor.shader_image)
    state.material = replace(state.material, kd=0.2)
    state.render()
    editor.refresh()
    after = shown(editor.shader_image)
    assert after.sum() < before.sum()
    assert np.array_equal(after, expected(state, "lambert"))


GOOD = preset_source("half_lambert")

HOSTILE = {
    "syntax": ("import numpy as np\n\ndef fragment(s)\n    return s.n\n", "line 3"),
    "no fragment": ("import numpy as np\n\ndef shade(s):\n    return s.n\n",
                    "defines no function fragment"),
    "raises": ("import numpy as np\n\ndef fragment(s):\n    k = len(s.P)\n    return s.n / 0 + "
               "undefined\n", "line 5"),
    "loop": ("def fragment(s):\n    while True:\n        pass\n", "longer than 2 s"),
    "memory": ("import numpy as np\n\ndef fragment(s):\n    big = np.ones(8 << 30, dtype=np.uint8)"
               "\n    return s.n\n", "MemoryError"),
    "sys.exit": ("import sys\n\ndef fragment(s):\n    sys.exit(0)\n", "sys.exit"),
    "os._exit": ("import os\n\ndef fragment(s):\n    os._exit(0)\n", "died"),
    "file write": ("def fragment(s):\n    open('/tmp/explorer-shader-attack', 'w').write('x')\n"
                   "    return s.n\n", "line 2"),
    "file read": ("def fragment(s):\n    open('/etc/shadow').read()\n    return s.n\n",
                  "line 2"),
    "project import": ("import pipeline\n\ndef fragment(s):\n    return s.n\n", "line 1"),
    "fork": ("import os\n\ndef fragment(s):\n    os.fork()\n    return s.n\n", "line 4"),
    "wrong shape": ("import numpy as np\n\ndef fragment(s):\n    return s.n[:, 0]\n", "shape"),
    "NaN": ("import numpy as np\n\ndef fragment(s):\n    return s.n * np.nan\n", "NaN"),
    "not an array": ("def fragment(s):\n    return {'rgb': 1}\n", "fragment"),
}


@pytest.mark.parametrize("attack", list(HOSTILE))
def test_hostile_shader_is_contained_with_its_message(editor, state, attack):
    source, words = HOSTILE[attack]
    run(editor, GOOD)
    good = shown(editor.shader_image)
    version = editor.version
    if os.path.exists("/tmp/explorer-shader-attack"):
        os.remove("/tmp/explorer-shader-attack")
    t0 = time.perf_counter()
    run(editor, source)
    took = time.perf_counter() - t0
    msg = error_text(editor)
    assert "pe-shader-error" in msg and words in msg, msg
    assert editor.version == version                           # the last good image stays
    assert np.array_equal(shown(editor.shader_image), good)
    assert editor.good_source == GOOD
    assert not os.path.exists("/tmp/explorer-shader-attack")
    assert took < 10
    # the editor goes on: the next shader runs
    run(editor, preset_source("normals"))
    assert error_text(editor) == ""
    assert np.array_equal(shown(editor.shader_image), expected(state, "normals"))


def test_error_line_is_marked_in_the_editor(editor):
    run(editor, HOSTILE["raises"][0])
    (mark,) = editor.editor.annotations
    assert mark["row"] == 4 and mark["type"] == "error" and "NameError" in mark["text"]
    run(editor, GOOD)
    assert editor.editor.annotations == []


def test_visitor_code_never_runs_in_the_server_process(editor):
    marker = "import os\n\ndef fragment(s):\n    return s.n * 0 + os.getpid()\n"
    run(editor, marker)
    # the colour is clamped, but the proxy saw the raw answer: the sandbox's pid, not ours
    proxy = editor.shader
    assert isinstance(proxy, SandboxShader)
    raw = proxy._box.call("fragment", ({"n": np.zeros((1, 3))},), timeout=2.0)
    assert int(np.asarray(raw)[0, 0]) != os.getpid()


def test_a_looping_session_does_not_stop_another(state):
    other_state = LessonState.from_lesson(load_lesson("14-programmable-shading"))
    other_state.size = SIDE
    hostile, fine = ShaderEditor(state, user_code=True), ShaderEditor(other_state, user_code=True)
    try:
        done = {}

        def attack():
            hostile.editor.value = HOSTILE["loop"][0]
            done["hostile"] = time.perf_counter()

        t = threading.Thread(target=attack)
        t.start()
        time.sleep(0.3)
        fine.editor.value = preset_source("toon")
        done["fine"] = time.perf_counter()
        t.join(30)
        assert done["fine"] < done["hostile"]
        assert error_text(fine) == ""
        assert np.array_equal(shown(fine.shader_image), expected(other_state, "toon"))
        assert "longer than 2 s" in error_text(hostile)
    finally:
        hostile.close()
        fine.close()


def test_close_stops_the_sandbox(editor):
    run(editor, GOOD)
    box = editor.shader._box
    assert box.alive
    editor.close()
    assert not box.alive


def test_no_user_code_runs_presets_only(state, monkeypatch):
    monkeypatch.setenv("EXPLORER_NO_USER_CODE", "1")
    assert not user_code_enabled()
    ed = ShaderEditor(state)
    try:
        assert ed.editor.readonly and ed.run_button.disabled
        ed.preset.value = "gooch"
        assert np.array_equal(shown(ed.shader_image), expected(state, "gooch"))
        ed.request("def fragment(s):\n    return s.n\n", force=True)
        assert "turned off" in error_text(ed)
        assert np.array_equal(shown(ed.shader_image), expected(state, "gooch"))
    finally:
        ed.close()


def test_unlit_mode_disables_the_sites_and_says_why(editor, state):
    editor.refresh()
    state.mode = "zbuffer"
    state.render()
    editor.refresh()
    assert editor.sites.disabled and editor.sites_note.visible
    assert "No shader runs in zbuffer mode" in editor.sites_note.object
    state.mode = "gouraud"
    state.render()
    editor.refresh()
    assert not editor.sites.disabled and not editor.sites_note.visible
    assert editor.sites.value == "gouraud"


def test_proxy_error_without_sandbox_message_is_the_engines(state):
    from explorer.app.shader_lesson import engine_message

    err = engine_message(ValueError("stage 'shader': fragment returned shape (5,)"), None)
    assert isinstance(err, ShaderRunError) and "shape (5,)" in err.message


def test_difference_is_the_metrics_heatmap():
    from explorer.app.shader_lesson import AMPLIFY, difference
    from explorer.metrics import error_heatmap

    rng = np.random.default_rng(3)
    a = rng.integers(0, 256, (40, 30, 3), dtype=np.uint8)
    b = np.clip(a.astype(int) + rng.integers(-90, 90, a.shape), 0, 255).astype(np.uint8)
    mask = rng.random((40, 30)) > 0.3
    heat, worst, n = difference(a, b, mask)
    assert np.array_equal(heat, error_heatmap(a, b, AMPLIFY, mask))
    d = np.abs(a.astype(int) - b).max(axis=2)
    assert worst == d[mask].max() and n == (d[mask] > 0).sum()


def test_serve_no_user_code_reaches_the_server_environment(monkeypatch):
    import explorer.cli.serve as serve
    from explorer.cli import build_parser

    seen = {}

    class Exec(Exception):
        pass

    def fake_execve(path, argv, env):
        seen["env"] = env
        raise Exec

    monkeypatch.setattr(serve.os, "execve", fake_execve)
    for argv, want in ((["serve", "--no-user-code"], "1"), (["serve"], None)):
        args = build_parser().parse_args(argv)
        monkeypatch.delenv("EXPLORER_NO_USER_CODE", raising=False)
        with pytest.raises(Exec):
            args.func(args)
        assert seen["env"].get("EXPLORER_NO_USER_CODE") == want


def test_lesson_14_in_the_lesson_app(monkeypatch):
    """The app's hook: lesson 14 (``panel = "shader"``) gets the editor as its workspace (in the
    images' place), the sidebar drives it, its site selector drives the app's mode, and opening
    another lesson closes its sandbox."""
    from explorer.app import shader_lesson, views

    made = []

    class Recorded(shader_lesson.ShaderEditor):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(shader_lesson, "ShaderEditor", Recorded)
    app = views.LessonApp("14-programmable-shading")
    (ed,) = made
    assert app.workspace.visible and app.workspace.objects == [ed.panel]
    assert not app.images.visible and not app.extra.visible
    assert ed.version >= 1 and ed.state is app.state
    box = ed.shader._box
    before = ed.version
    app.ks.value = 0.1                                  # a sidebar slider: the shader follows
    assert ed.version > before and ed.state.material.ks == 0.1
    ed.sites.value = "gouraud"                          # the site selector: the app's mode
    assert app.mode.value == "gouraud" and app.state.mode == "gouraud"
    assert "data-mode='gouraud'" in ed.status.object
    assert box.alive
    app.lesson_select.value = "05-phong-shading"
    assert not app.workspace.visible and app.images.visible
    assert not box.alive                                # its sandbox closed with the panel


# -- lesson 14 as a workspace ------------------------------------------------------------------
BROKEN = GOOD.replace("return", "return undefined_name +", 1)


def test_an_error_stays_until_a_run_succeeds(editor, state):
    from dataclasses import replace

    run(editor, GOOD)
    run(editor, BROKEN)
    assert "pe-shader-error" in error_text(editor) and "undefined_name" in error_text(editor)
    version = editor.version
    # a slider move: the picture follows it, made by the last good code, and the page says so
    state.material = replace(state.material, kd=0.3)
    state.render()
    editor.refresh()
    assert editor.version == version + 1
    assert np.array_equal(shown(editor.shader_image), expected(state, "half_lambert"))
    msg = error_text(editor)
    assert "undefined_name" in msg and "data-stale='1'" in msg
    assert "last code that ran without an error" in msg
    assert editor.editor.annotations, "the error line is still marked"
    run(editor, GOOD)                  # back to the good code: a Run that works clears it
    assert error_text(editor) == "" and editor.editor.annotations == []


def test_one_run_per_run_press(editor):
    editor.refresh()
    runs = editor.runs
    text = preset_source("toon")
    # pressing Run: the editor first commits its text as it loses the focus, then the click
    editor.editor.value_input = text
    editor.editor.value = text
    editor._on_run()
    assert editor.runs == runs + 1
    box = editor.shader._box
    editor._on_run()                                    # the same press's echo: no new run
    assert editor.runs == runs + 1 and editor.shader._box is box
    editor._requested_at -= 5                           # a real second press runs again
    editor._on_run()
    assert editor.runs == runs + 2
    # Ctrl+Enter after an edit: one run; leaving the editor afterwards: none
    other = preset_source("gooch")
    editor.editor.value = other
    assert editor.runs == runs + 3
    editor.editor.param.trigger("value")
    assert editor.runs == runs + 3


def test_the_preset_menu_names_the_code_in_the_editor(editor):
    from explorer.app.shader_lesson import CUSTOM

    editor.refresh()
    assert editor.preset.value == "blinn_phong"
    mine = preset_source("toon").replace("BANDS = 4", "BANDS = 3")
    run(editor, mine)
    assert editor.preset.value == CUSTOM
    editor.preset.value = "gooch"
    assert editor.editor.value == preset_source("gooch")
    editor.preset.value = CUSTOM                        # your own code comes back
    assert editor.editor.value == mine and editor.good_source == mine
    run(editor, preset_source("rim"))
    assert editor.preset.value == "rim"


def test_print_output_is_shown_escaped_and_bounded(editor):
    from explorer.app.shader_link import OUTPUT_LINES

    source = ("import numpy as np\nprint('loading')\n\n"
              "def fragment(s):\n    for i in range(99):\n        print('line', i)\n"
              "    print('<script>alert(1)</script>')\n    return s.n * 0.5 + 0.5\n")
    run(editor, source)
    out = editor.output.object
    assert "&lt;script&gt;" in out and "<script>" not in out
    assert "line 98" in out and "line 10\n" not in out and "loading" not in out
    assert out.count("line ") == OUTPUT_LINES - 1 and "of 101" in out
    from dataclasses import replace

    editor.state.material = replace(editor.state.material, kd=0.2)
    editor.refresh()                    # a second render adds its lines to the same Run's
    assert "of 201" in editor.output.object
    run(editor, GOOD)                   # a new Run starts afresh
    assert editor.output.object == ""


def test_what_a_failing_load_printed_is_shown_not_the_last_shaders(editor):
    run(editor, "import numpy as np\n\ndef fragment(s):\n    print('old shader')\n"
                "    return s.n * 0.5 + 0.5\n")
    assert "old shader" in editor.output.object
    run(editor, "print('checking <b>', 42)\nraise ValueError('at the top')\n")
    assert "at the top" in editor.message.object
    out = editor.output.object
    assert "checking &lt;b&gt; 42" in out and "old shader" not in out


def test_download_and_open_a_shader_file(editor, state):
    editor.refresh()
    editor.editor.value_input = "# typed, not yet run\n" + GOOD
    assert editor.download.callback().getvalue().decode() == editor.editor.value_input
    assert editor.download.filename == "shader.py"
    editor.open_file.filename = "mine.py"
    editor.open_file.value = preset_source("normals").encode()
    assert editor.editor.value == preset_source("normals")
    assert np.array_equal(shown(editor.shader_image), expected(state, "normals"))
    editor.open_file.value = b"\xff\xfe not utf-8"
    assert "cannot open" in error_text(editor)


def test_the_shader_is_in_the_address_and_a_link_brings_it_back():
    from explorer.app import shader_lesson, views  # noqa: F401

    app = views.LessonApp("14-programmable-shading")
    try:
        assert "shader" not in app.query()              # the lesson's own code: not written
        ed = app.extra_handle.editor
        mine = preset_source("toon").replace("BANDS = 4", "BANDS = 5")
        ed.editor.value = mine
        q = app.query()
        assert q["shader"].startswith("z:") and len(q["shader"]) < 1500
        ed.preset.value = "gooch"
        assert app.query()["shader"] == "gooch"
    finally:
        app.close()
    again = views.LessonApp("14-programmable-shading", query={"shader": q["shader"],
                                                              "ks": "0.2"})
    try:
        ed = again.extra_handle.editor
        assert ed.editor.value == mine and ed.good_source == mine
        assert again.state.material.ks == 0.2 and not again.alert.visible
    finally:
        again.close()
    bad = views.LessonApp("14-programmable-shading", query={"shader": "z:%%%"})
    try:
        assert bad.alert.visible and "shader=" in bad.alert.object
        assert bad.extra_handle.editor.good_source == preset_source("blinn_phong")
    finally:
        bad.close()


def test_a_link_is_decoded_within_bounds():
    import base64
    import zlib

    from explorer.app import shader_link as link

    source = preset_source("toon")
    assert link.decode(link.encode(source)) == source
    assert link.encode(source) == "toon"
    mine = "def fragment(s):\n    return s.n  # é ✓\n"
    assert link.decode(link.encode(mine)) == mine
    assert link.encode("#" * (link.LINK_SOURCE_BYTES + 1)) is None

    def packed(raw: bytes) -> str:
        return "z:" + base64.urlsafe_b64encode(zlib.compress(raw, 9)).decode().rstrip("=")

    for value, words in ((packed(b"\0" * 5_000_000), "more than"),        # a zip bomb
                         ("z:" + "A" * (link.LINK_CHARS + 1), "characters long"),
                         (packed("x = 1\x00".encode()), "NUL"),
                         (packed(b"\xff\xfe"), "UTF-8"),
                         ("z:not*base64", "not a valid"),
                         (packed(b"abc")[:-4], "cut off"),
                         ("../../etc/passwd", "neither a preset")):
        with pytest.raises(link.LinkError, match=words):
            link.decode(value)


def test_reset_keeps_the_students_code():
    from explorer.app import shader_lesson, views  # noqa: F401

    app = views.LessonApp("14-programmable-shading")
    try:
        mine = preset_source("toon").replace("BANDS = 4", "BANDS = 6")
        app.extra_handle.editor.editor.value = mine
        old_box = app.extra_handle.editor.shader._box
        app.ks.value = 0.9
        app.reset_lesson()
        ed = app.extra_handle.editor
        assert app.state.material.ks == 0.5                # the lesson's settings again
        assert ed.editor.value == mine and ed.good_source == mine
        assert "kept your code" in ed.notice.object
        assert not old_box.alive and ed.shader._box.alive
    finally:
        app.close()
    assert not ed.shader or not ed.shader._box


def test_a_click_on_the_shaders_image_tells_its_story_in_the_dock():
    from explorer.app import shader_lesson, views  # noqa: F401

    app = views.LessonApp("14-programmable-shading")
    try:
        ed = app.extra_handle.editor
        ed.preset.value = "toon"
        ed.shader_image.clicked = [150, 140, 1]
        assert app.dock.visible and "of your shader" in app.dock_title.object
        assert "your shader returned" in app.inspector.object
        story = ed.story
        assert (story.x, story.y) == (150, 140) and f"{story.rgb8}" in app.inspector.object
        assert "shader" in story.terms
        text = app.dl_story.callback().getvalue().decode()
        assert "shader fragment ran per pixel" in text
        ed.builtin_image.clicked = [150, 140, 2]
        assert "built-in model" in app.dock_title.object and "n·l" in app.inspector.object
    finally:
        app.close()
