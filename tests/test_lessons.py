"""Lesson files and the app's logic without a browser: every lesson parses and validates, every
check's answer is computed from the engine and agrees with the value its author expects, broken
lessons and hostile names give clear errors, and shading-only changes re-run only shading."""
from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest

from explorer.app import lessons as L
from explorer.app.checks import compute_answer, grade, parse_number
from explorer.app.state import LessonState

NAMES = L.lesson_names()
TOPICS = ("minimal", "z-buffer", "flat", "gouraud", "phong-shading", "lambert", "local",
          "phong-specular", "blinn", "lobe", "multiple-lights", "ambient", "together")


def test_a_lesson_per_lecture_topic():
    for topic in TOPICS:
        assert any(topic in n for n in NAMES), f"no lesson about {topic}"


@pytest.mark.parametrize("name", NAMES)
def test_lesson_parses_and_renders(name):
    lesson = L.load_lesson(name)
    assert lesson.title and lesson.text
    st = LessonState.from_lesson(lesson)
    frame = st.render(size=64)
    assert frame.color.shape == (64, 64, 3)
    assert (frame.face >= 0).any(), "the lesson's scene shows nothing"
    from explorer.visualize import buffer_names
    names = buffer_names(st.render())
    for b in lesson.buffers:
        assert b in names, f"{name}: buffer {b!r} not offered"


@pytest.mark.parametrize("name", [n for n in NAMES if L.load_lesson(n).checks])
def test_check_answers_come_from_the_engine_and_are_right(name):
    lesson = L.load_lesson(name)
    for check in lesson.checks:
        answer = compute_answer(lesson, check)
        assert check.expected is not None
        assert abs(answer - check.expected) <= check.tolerance, (check.question, answer)
        ok, _ = grade(answer, check, repr(check.expected))
        assert ok
        ok, msg = grade(answer, check, str(check.expected + 10 * check.tolerance + 1))
        assert not ok and msg


def test_cosine_law_half_the_light():
    lesson = L.load_lesson("06-lambert-cosine-law")
    assert compute_answer(lesson, lesson.checks[0]) == pytest.approx(0.5, abs=1e-9)


def test_parse_number():
    assert parse_number("1/2") == 0.5 and parse_number("50%") == 0.5
    assert parse_number(" 0,5 ") == 0.5
    with pytest.raises(ValueError, match="not a number"):
        parse_number("half")


GOOD = """+++
title = "t"
scene = "cube"
+++
text
"""


@pytest.mark.parametrize("source, message", [
    ("no front matter", "must start with a '+++'"),
    ("+++\ntitle = 'x'\n", "not closed"),
    ("+++\ntitle = \n+++\n", "not valid TOML"),
    ("+++\nscene = 'cube'\n+++\n", "needs a title"),
    ("+++\ntitle='t'\nscene = 'teapot'\n+++\n", "scene must be one of"),
    ("+++\ntitle='t'\nmode = 'raytrace'\n+++\n", "mode must be one of"),
    ("+++\ntitle='t'\nwobble = 1\n+++\n", "unknown key 'wobble'"),
    ("+++\ntitle='t'\n[material]\nks = 'shiny'\n+++\n", "material.ks must be a number"),
    ("+++\ntitle='t'\n[[lights]]\ntype = 'point'\n+++\n", "needs a position"),
    ("+++\ntitle='t'\nscene = 'mesh:../../etc/passwd'\n+++\n", "not a valid name"),
    ("+++\ntitle='t'\n[[checks]]\nquestion = 'q'\n[checks.answer]\nprobe = {value='magic'}\n+++\n",
     "value must be one of"),
    ("+++\ntitle='t'\n[[checks]]\nquestion = 'q'\n+++\n", "needs [checks.answer]"),
])
def test_broken_lessons_give_clear_errors(source, message):
    with pytest.raises(L.LessonError, match=re.escape(message)):
        L.parse_lesson(source, "broken")
    assert L.parse_lesson(GOOD, "good").setup["scene"] == "cube"


@pytest.mark.parametrize("name", ["../secret", "/etc/passwd", "..", ".hidden", "a/b", "a\\b",
                                  "x" * 200, ""])
def test_names_cannot_leave_the_folders(name):
    with pytest.raises(L.LessonError):
        L.load_lesson(name)
    with pytest.raises(L.LessonError):
        L.mesh_path(name)


def test_meshes_folder():
    files = L.mesh_files()
    assert "capsule.ply" in files
    assert L.mesh_path("capsule.ply").parent == L.MESH_DIR.resolve()


def test_shading_only_change_reruns_only_shading():
    st = LessonState.from_lesson(L.load_lesson("05-phong-shading"))
    st.render()
    st.material = replace(st.material, ks=0.9)
    frame = st.render()
    ran = [r.name for r in frame.stages if r.skipped is None]
    assert ran == ["shade", "output"], ran


def test_sessions_have_their_own_scenes():
    lesson = L.load_lesson("05-phong-shading")
    a, b = LessonState.from_lesson(lesson), LessonState.from_lesson(lesson)
    assert a.scene is not b.scene
    a.material = replace(a.material, ks=1.0)
    fa, fb = a.render(), b.render()
    assert not np.array_equal(fa.rgb8(), fb.rgb8())
    assert b.material.ks == lesson.setup["material"]["ks"]


def test_params_roundtrip():
    lesson = L.load_lesson("11-multiple-lights")
    st = LessonState.from_lesson(lesson)
    st.azimuth, st.ambient = 30.0, (0.2, 0.2, 0.2)
    again = LessonState.from_params(lesson, st.params())
    assert np.array_equal(st.render().rgb8(), again.render().rgb8())


# -- the page object, without a browser -------------------------------------------------------
def test_app_shows_a_message_for_a_broken_lesson(tmp_path, monkeypatch):
    from explorer.app import views

    (tmp_path / "01-good.md").write_text(GOOD)
    (tmp_path / "02-broken.md").write_text("+++\ntitle = 'x'\nmode = 'raytrace'\n+++\n")
    monkeypatch.setattr(L, "LESSON_DIR", tmp_path)
    app = views.LessonApp("01-good")
    assert not app.alert.visible and app.image.src.startswith("data:image/png")
    app.lesson_select.value = "02-broken"
    assert app.alert.visible and "mode must be one of" in app.alert.object
    assert "could not be loaded" in app.text.object
    app.lesson_select.value = "01-good"
    assert not app.alert.visible


def test_app_bad_mesh_file_gives_a_message(tmp_path, monkeypatch):
    from explorer.app import views

    (tmp_path / "broken.ply").write_text("ply\nthis is not a mesh\n")
    monkeypatch.setattr(L, "MESH_DIR", tmp_path)
    app = views.LessonApp("05-phong-shading")
    app.scene_select.options = app.scene_select.options + ["mesh:broken.ply"]
    app.scene_select.value = "mesh:broken.ply"
    assert app.alert.visible and "broken.ply" in app.alert.object
    assert app.state.scene_name == "sphere"  # the previous scene stays


def test_app_controls_update_the_state_and_image():
    from explorer.app import views

    app = views.LessonApp("05-phong-shading")
    src = app.image.src
    app.ks.value = 0.9
    assert app.state.material.ks == 0.9 and app.image.src != src
    app.add_new_light()
    assert len(app.state.lights) == 2 and len(app.light_cards) == 2
    app.light_cards[1].type.value = "point"
    app.light_cards[1].vector.value = "0, 2, 3"
    assert app.state.lights[1].type == "point" and app.state.lights[1].vector == (0, 2, 3)
    app.light_cards[1].vector.value = "oops"
    assert app.alert.visible and "three numbers" in app.alert.object
    app.remove_light(1)
    assert len(app.state.lights) == 1
    app.image.clicked = [100, 100, 1]
    assert "pe-story" in app.inspector.object
    app.check(0, "0.887", app.checks_box.objects[0].objects[-1])
    assert "Correct" in app.checks_box.objects[0].objects[-1].object


def test_app_mesh_upload_good_and_bad():
    from explorer.app import views

    app = views.LessonApp("05-phong-shading")
    before = app.image.src
    app.upload.filename = "evil.ply"
    app.upload.value = b"ply\nformat ascii 1.0\nelement vertex 9999999\nend_header\n1 2\n"
    assert app.alert.visible and "evil.ply" in app.alert.object
    assert app.state.scene_name == "sphere" and app.image.src == before
    app.upload.filename = "../../etc/passwd"
    app.upload.value = b"root:x:0:0"
    assert app.alert.visible and "use a .ply" in app.alert.object
    app.upload.filename = "capsule.ply"
    app.upload.value = (L.MESH_DIR / "capsule.ply").read_bytes()
    assert not app.alert.visible, app.alert.object
    assert app.state.scene_name == "upload" and app.image.src != before
    assert (app.state.frame.face >= 0).any()


@pytest.mark.reference
def test_reference_does_not_evict_the_main_cache():
    st = LessonState.from_lesson(L.load_lesson("05-phong-shading"))
    st.size = 96
    st.render()
    ref, eng = st.reference()
    assert ref.color.shape == (96, 96, 3) and eng.options["conventions"] == "vtk"
    st.material = replace(st.material, ks=0.8)
    ran = [r.name for r in st.render().stages if r.skipped is None]
    assert ran == ["shade", "output"], ran


# -- every number a lesson states is the engine's --------------------------------------------
#: A decimal number in a lesson's prose (text, prompts, questions, hints): 0.5, 6.7, 2.5e5.
DECIMAL = re.compile(r"(?<![\w.])\d+\.\d+(?:e[+-]?\d+)?(?!\w|\.\d)|(?<![\w.])\d+e[+-]?\d+(?!\w|\.\d)")
DIGITS = {"three decimals": 3, "four decimals": 4, "two decimals": 2}


def prose(lesson):
    yield "text", lesson.text
    for i, p in enumerate(lesson.prompts):
        yield f"prompt {i}", p
    for i, c in enumerate(lesson.checks):
        yield f"check {i}", c.question
        yield f"hint {i}", c.hint


def answer(name, i):
    lesson = L.load_lesson(name)
    return compute_answer(lesson, lesson.checks[i])


def setting(name, what):
    st = LessonState.from_lesson(L.load_lesson(name))
    return {"ka": st.material.ka, "kd": st.material.kd, "ks": st.material.ks,
            "red": st.material.color[0], "I_a": float(np.mean(st.ambient))}[what]


def pixel_x_world(name, x, y):
    """World x of the visible surface at pixel (x, y), as the engine's position buffer has it."""
    frame = LessonState.from_lesson(L.load_lesson(name)).render()
    return float(frame.position[y, x, 0])


def half_width_deg(n):
    """The angle where the engine's cos^n falls to one half (bisection on shade.power)."""
    from pipeline import shade
    lo, hi = 0.0, 90.0
    for _ in range(60):
        mid = (lo + hi) / 2
        v = float(shade.power(np.array([np.cos(np.radians(mid))]), float(n))[0])
        lo, hi = (mid, hi) if v > 0.5 else (lo, mid)
    return lo


#: lesson -> {number as written: where it comes from}. A callable is an engine computation whose
#: value, rounded to the decimals written, must equal the number; a string is a number that is
#: not a claim about the engine (a value the student is asked to type, a figure number).
CLAIMS = {
    "02-z-buffer": {"0.9": "a depth range the student types", "1.0": "a depth range the student types"},
    "06-lambert-cosine-law": {"0.5": lambda: answer("06-lambert-cosine-law", 0),
                              "0.866": lambda: answer("06-lambert-cosine-law", 1)},
    "07-local-vs-directional": {"0.5": "a light position the student types",
                                "0.70": lambda: -pixel_x_world("07-local-vs-directional", 80, 192)},
    "08-phong-specular": {"0.6": lambda: setting("08-phong-specular", "ks")},
    "09-blinn-phong": {"0.572": lambda: answer("08-phong-specular", 0),
                       "2.5e5": "the format of an answer"},
    "10-shininess-lobe": {"6.7": lambda: half_width_deg(100), "16.9": "the lecture's figure number"},
    "12-ambient": {"0.2": lambda: setting("12-ambient", "ka"),
                   "0.5": lambda: setting("12-ambient", "I_a"),
                   "0.85": lambda: setting("12-ambient", "red")},
}


def decimals(literal: str) -> int:
    mantissa = literal.split("e")[0]
    return len(mantissa.split(".")[1]) if "." in mantissa else 0


@pytest.mark.parametrize("name", NAMES)
def test_every_number_a_lesson_states_is_the_engines(name):
    lesson = L.load_lesson(name)
    claims = CLAIMS.get(name, {})
    found = {m.group(0) for _, t in prose(lesson) for m in DECIMAL.finditer(t)}
    unexplained = found - set(claims)
    assert not unexplained, (f"{name} states {sorted(unexplained)}: add each to CLAIMS with the "
                             f"engine computation it comes from")
    assert not set(claims) - found, f"CLAIMS lists numbers {name} no longer states"
    for literal, source in claims.items():
        if callable(source):
            value = source()
            assert round(value, decimals(literal)) == pytest.approx(float(literal), abs=1e-12), \
                f"{name} says {literal}, the engine gives {value:.6g}"
        elif name == "02-z-buffer":  # a depth range: inside window depth [0, 1]
            assert 0.0 <= float(literal) <= 1.0


@pytest.mark.parametrize("name", [n for n in NAMES if L.load_lesson(n).checks])
def test_expected_answers_are_the_engines_to_the_digits_asked(name):
    """A question asking for three decimals expects the engine's answer rounded to three (0.572,
    not 0.573 for v·r = 0.5717)."""
    lesson = L.load_lesson(name)
    for check in lesson.checks:
        k = next((d for words, d in DIGITS.items() if words in check.question), None)
        if k is None:
            continue
        value = compute_answer(lesson, check)
        assert check.expected == pytest.approx(round(value, k), abs=1e-12), \
            (check.question, value)


def test_no_check_question_gives_away_another_checks_answer():
    for name in NAMES:
        lesson = L.load_lesson(name)
        answers = {f"{check.expected:g}" for check in lesson.checks
                   if check.expected is not None and check.expected % 1}
        for i, check in enumerate(lesson.checks):
            own = f"{check.expected:g}" if check.expected is not None else None
            stated = {m.group(0) for m in DECIMAL.finditer(check.question + " " + check.hint)}
            given = (stated & answers) - {own}
            assert not given, f"{name} check {i + 1} states {given}, another check's answer"
