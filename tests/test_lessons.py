"""Lesson files and the app's logic without a browser: every lesson parses and validates, every
check's answer is computed from the engine and agrees with the value its author expects (and its
tolerance rejects the typical wrong answer), every number and every claim a lesson makes about
its scene — directions, terms that are off, buffers shown, pixels it names — is checked against
the engine, the 50-minute lab path fits, broken lessons and hostile names give clear errors, and
shading-only changes re-run only shading."""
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
    assert "pe-story" in app.inspector.object and app.dock.visible
    app.check(0, "812", app.checks_box.objects[0].objects[-1])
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
DIGITS = {"three decimals": 3, "four decimals": 4, "two decimals": 2, "one decimal": 1}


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


def state_of(name, **overrides) -> LessonState:
    return LessonState.from_lesson(L.load_lesson(name), **overrides)


def setting(name, what):
    st = state_of(name)
    return {"ka": st.material.ka, "kd": st.material.kd, "ks": st.material.ks,
            "red": st.material.color[0], "green": st.material.color[1],
            "blue": st.material.color[2], "I_a": float(np.mean(st.ambient)),
            "near": st.camera.near}[what]


def pixel_x_world(name, x, y):
    """World x of the visible surface at pixel (x, y), as the engine's position buffer has it."""
    frame = state_of(name).render()
    return float(frame.position[y, x, 0])


def half_width_deg(n):
    from explorer.app.checks import half_width
    return half_width(n)


def grid_value(i):
    from explorer.app.panes import GRID_KS
    return GRID_KS[i]


#: lesson -> {number as written: where it comes from}. A callable is an engine computation whose
#: value, rounded to the decimals written, must equal the number; a string is a number that is
#: not a claim about the engine (a value the student is asked to type, a figure number).
CLAIMS = {
    "02-z-buffer": {"0.1": lambda: setting("02-z-buffer", "near"),
                    "0.9": "a depth range the student types",
                    "1.0": "a depth range the student types"},
    "04-gouraud-shading": {"0.5": lambda: answer("04-gouraud-shading", 0) * 0 +
                           state_of("04-gouraud-shading", mode="phong").render()
                           .terms["specular"][127, 127, 0]},
    "07-local-vs-directional": {"0.5": "a light position the student types",
                                "0.70": lambda: -pixel_x_world("07-local-vs-directional", 80, 192)},
    "08-phong-specular": {"0.6": lambda: setting("08-phong-specular", "ks")},
    "09-blinn-phong": {"0.572": lambda: answer("08-phong-specular", 0),
                       "2.5e5": "the format of an answer"},
    "10-shininess-lobe": {"6.7": lambda: half_width_deg(100), "16.9": "the lecture's figure number",
                          "0.1": lambda: grid_value(0), "0.4": lambda: grid_value(1),
                          "0.8": lambda: grid_value(2)},
    "11-multiple-lights": {"0.3": "a light direction the student types",
                           "0.5": "a light direction the student types"},
    "12-ambient": {"0.85": lambda: setting("12-ambient", "red"),
                   "0.55": lambda: setting("12-ambient", "green"),
                   "0.3": lambda: setting("12-ambient", "blue"),
                   "0.5": lambda: setting("12-ambient", "I_a"),
                   "0.8": "an I_a the student sets"},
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


@pytest.mark.parametrize("name", [n for n in NAMES if L.load_lesson(n).checks])
def test_tolerances_reject_the_typical_wrong_answers(name):
    """0 (a term forgotten, a number too small to see) is always wrong, and the tolerance is a
    few per cent of the answer at most (a count is exact: ±0.5), so a neighbouring wrong answer
    is not accepted."""
    lesson = L.load_lesson(name)
    for check in lesson.checks:
        value = compute_answer(lesson, check)
        ok, _ = grade(value, check, "0")
        assert not ok, f"{name}: {check.question!r} accepts 0"
        exact_count = float(value).is_integer() and check.tolerance <= 0.5
        assert exact_count or check.tolerance <= 0.05 * abs(value), \
            (check.question, check.tolerance, value)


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


def test_no_prompt_states_a_check_answer():
    """A prompt that names a check's answer gives it away (lesson 6 once said both)."""
    for name in NAMES:
        lesson = L.load_lesson(name)
        for check in lesson.checks:
            value = compute_answer(lesson, check)
            for p in lesson.prompts:
                for m in DECIMAL.finditer(p):
                    assert float(m.group(0)) != pytest.approx(value, abs=check.tolerance), \
                        f"{name}: a prompt states {m.group(0)}, the answer of {check.question!r}"


# -- what a lesson says about its scene ----------------------------------------------------------
def sentences(text: str):
    """Sentences of a lesson's Markdown (Markdown emphasis and code marks removed)."""
    plain = re.sub(r"[*`]", "", text)
    for part in re.split(r"(?<=[.!?])\s+|\n\s*\n", plain):
        if part.strip():
            yield " ".join(part.split())


VEC = r"(-?\d+(?:\.\d+)?),\s*(-?\d+(?:\.\d+)?),\s*([−-]?\d+(?:\.\d+)?)"


def _vec(groups):
    return np.array([float(g.replace("−", "-")) for g in groups])


@pytest.mark.parametrize("name", NAMES)
def test_directions_are_true_for_the_lessons_camera(name):
    """"direction of travel a, b, c … towards / away from the viewer", "… from behind": checked
    against the lesson's own camera (travelling towards the viewer: d · (eye − target) > 0)."""
    lesson = L.load_lesson(name)
    cam = state_of(name).camera
    to_eye = np.subtract(cam.eye, cam.target)
    seen = 0
    for _, text in prose(lesson):
        for sent in sentences(text):
            m = re.search(r"direction of travel (?:to |becomes |is )?" + VEC, sent)
            if not m:
                continue
            d = _vec(m.groups())
            toward = float(d @ to_eye)
            if "towards the viewer" in sent or "from behind" in sent:
                seen += 1
                assert toward > 0, f"{name}: {sent!r} — travels away from this camera"
            if "away from the viewer" in sent or "from the front" in sent:
                seen += 1
                assert toward < 0, f"{name}: {sent!r} — travels towards this camera"
    if name == "06-lambert-cosine-law":
        assert seen, "lesson 6 no longer says where its turned-around light comes from"


#: The words that describe a term as visible, and what says that it is off in a sentence.
TERM_WORDS = {"specular": ("highlight", "specular"), "ambient": ("ambient",),
              "diffuse": ("diffuse",)}
OFF_WORDS = ("off", "= 0", " no ", "not ", "without", "would", "set k_", "raise", "to 0")


def terms_off(st: LessonState) -> set:
    m = st.material
    if st.mode in ("minimal", "zbuffer"):
        return {"ambient", "diffuse", "specular"}
    out = set()
    if m.ka == 0 or not any(st.ambient):
        out.add("ambient")
    if m.kd == 0 or not any(li.on for li in st.lights):
        out.add("diffuse")
    if m.ks == 0 or not any(li.on for li in st.lights):
        out.add("specular")
    return out


@pytest.mark.parametrize("name", NAMES)
def test_a_term_that_is_off_is_not_described_as_visible(name):
    """k_s = 0 (lesson 7) and no highlight; k_a = 0 and the text does not call it "only
    ambient switched off" while specular is off too; an off term's buffer is not offered
    first."""
    lesson = L.load_lesson(name)
    st = state_of(name)
    off = terms_off(st)
    for term in off:
        assert not [b for b in lesson.buffers if b.split("[")[0] == term], \
            f"{name} shows the {term} buffer, but the {term} term is off"
        for where, text in list(prose(lesson))[:1 + len(lesson.prompts)]:
            for sent in sentences(text):
                low = f" {sent.lower()} "
                if any(w in low for w in TERM_WORDS[term]):
                    assert any(w in low for w in OFF_WORDS), \
                        f"{name} {where}: {sent!r} describes the {term} term, which is off"
    if st.mode not in ("minimal", "zbuffer"):   # and a lesson says which are off
        for term in off:
            assert any(term in s.lower() and any(w in f" {s.lower()} " for w in OFF_WORDS)
                       for s in sentences(lesson.text)), \
                f"{name}: the {term} term is off and the text does not say so"


@pytest.mark.parametrize("name", NAMES)
def test_the_buffers_a_lesson_shows_show_something(name):
    """Every buffer a lesson offers first has content on its scene (a term that is not zero
    everywhere, a depth that is not one value), and every buffer the prose names is offered."""
    from explorer.app.bufferview import buffer_view

    lesson = L.load_lesson(name)
    frame = state_of(name).render()
    covered = frame.face >= 0
    for b in lesson.buffers:
        view = buffer_view(frame, b)
        assert view.constant is None, f"{name}: buffer {b} is one value"
        if b in frame.terms:
            assert frame.terms[b][covered].max() > 0, f"{name}: buffer {b} is black"
    named = set()
    for _, text in prose(lesson):
        named |= set(re.findall(r"\*\*(\w+(?:\[\d\])?)\*\* buffer", text))
        named |= set(re.findall(r"\b((?:diffuse|specular)\[\d\])", text))
    for b in named:
        assert b in lesson.buffers, f"{name} names the {b} buffer but does not offer it first"


@pytest.mark.parametrize("name", NAMES)
def test_pixels_and_lights_a_lesson_names_exist(name):
    """"pixel (x, y)" is on the object in the lesson's image, "light i" is one of its lights."""
    lesson = L.load_lesson(name)
    st = state_of(name)
    frame = st.render()
    for where, text in prose(lesson):
        for x, y in re.findall(r"\((\d+), (\d+)\)", text):
            x, y = int(x), int(y)
            if (x, y) == tuple(frame.shape[::-1]) if hasattr(frame, "shape") else False:
                continue
            assert 0 <= x < frame.width and 0 <= y < frame.height, (name, where, x, y)
            assert frame.face[y, x] >= 0, f"{name} {where}: pixel ({x}, {y}) is background"
        for i in re.findall(r"\blights? (\d)\b", text):
            assert int(i) < len(st.lights), f"{name} {where}: there is no light {i}"


def _toon_spot_off(x, y):
    from explorer.shaders.toon import HIGHLIGHT

    st = state_of("14-programmable-shading")
    site = st.render().explain(x, y).sites[0]
    li = site["lights"][0]
    return max(0.0, li["n.h"]) ** st.material.n <= HIGHLIGHT


def _brightest(name, term="specular", **over):
    f = state_of(name, **over).render()
    t = f.terms[term][..., 0]
    y, x = np.unravel_index(np.argmax(t), t.shape)
    return int(x), int(y), f


def _highlights_overlap():
    from dataclasses import replace as rep

    st = state_of("11-multiple-lights")
    st.lights[1] = rep(st.lights[1], vector=(0.5, -0.3, -1.0))
    f = st.render()
    s0, s1 = f.terms["specular[0]"][..., 0], f.terms["specular[1]"][..., 1]
    both = (s0 > 0.1 * s0.max()) & (s1 > 0.1 * s1.max())
    total = f.terms["ambient"] + f.terms["diffuse"] + f.terms["specular"]
    return both.sum() > 100 and (total > 1).any()


def _sphere_over_nearer_cube() -> int:
    st = state_of("01-minimal-pipeline")
    minimal = st.render().mesh.copy()
    st.mode = "zbuffer"
    nearest = st.render().mesh
    return int(((minimal == 2) & (nearest >= 0) & (nearest != 2)).sum())


def _gouraud_weighted_sum() -> bool:
    f = state_of("04-gouraud-shading").render()
    for x, y in ((150, 140), (192, 192), (100, 200)):
        story = f.explain(x, y)
        total = sum(s["weight"] * np.array(s["lights"][0]["specular"]) for s in story.sites)
        if len(story.sites) != 3 or not np.allclose(total, f.terms["specular"][y, x],
                                                    atol=1e-12):
            return False
    return True


def _faces_normal(name, faces, **over):
    f = state_of(name, **over).render()
    n = f.normal[np.isin(f.face, faces)]
    return n.mean(axis=0) / np.linalg.norm(n.mean(axis=0))


#: lesson -> [(words the lesson says, a check of them on the engine's scene)]
SCENE_CLAIMS = {
    "01-minimal-pipeline": [
        ("two cubes, then the sphere, which is drawn last",
         lambda: [m.name for m in state_of("01-minimal-pipeline").scene.meshes][-1] == "sphere"),
        ("a pixel where the sphere is painted over a cube that is nearer to you",
         lambda: _sphere_over_nearer_cube() > 100),
    ],
    "02-z-buffer": [
        ("f (z − n) / (z (f − n))", lambda: all(
            state_of("02-z-buffer", scene="quad", eye=[0, 0, z]).render().depth[192, 192]
            == pytest.approx(100 * (z - 0.1) / (z * 99.9), abs=1e-9) for z in (3.0, 10.0))),
        ("far plane at f = 100", lambda: state_of("02-z-buffer").camera.far == 100),
    ],
    "03-flat-shading": [
        ("Pixels (192, 192) and (200, 185) lie on the same facet",
         lambda: (lambda f: f.face[192, 192] == f.face[185, 200])(
             state_of("03-flat-shading").render())),
    ],
    "04-gouraud-shading": [
        ("the highlight peaks at pixel (127, 127)",
         lambda: _brightest("04-gouraud-shading", mode="phong")[:2] == (127, 127)),
        ("Check that the pixel's specular term is their weighted sum", _gouraud_weighted_sum),
    ],
    "06-lambert-cosine-law": [
        ("The cube is turned 60° about y; the light travels along −z", lambda: (
            np.degrees(np.arccos(_faces_normal("06-lambert-cosine-law", [8, 9]) @ (0, 0, 1)))
            == pytest.approx(60, abs=1e-6)
            and np.allclose(state_of("06-lambert-cosine-law").lights[0].vector, (0, 0, -1)))),
        ("the cube's side (at a right angle to the front face)", lambda: abs(
            _faces_normal("06-lambert-cosine-law", [2, 3])
            @ _faces_normal("06-lambert-cosine-law", [8, 9])) < 1e-9),
        ("then to 50, and click the same face each time", lambda: all(
            set(np.unique(state_of("06-lambert-cosine-law", eye=[3.5 * np.sin(np.radians(a)), 0,
                                                                 3.5 * np.cos(np.radians(a))])
                          .render().face)) >= {2, 3, 8, 9} for a in (30, 50))),
        ("camera azimuth 30", lambda: np.allclose(
            state_of("06-lambert-cosine-law").camera.eye[2] * np.array([np.sin(np.pi / 6), 0,
                                                                        np.cos(np.pi / 6)]),
            (1.75, 0, 3.031), atol=1e-3)),
    ],
    "07-local-vs-directional": [
        ("The point light is 1 unit above the centre of the quad",
         lambda: state_of("07-local-vs-directional").lights[0].vector == (0, 0, 1)),
        ("its direction of travel becomes 0, 0, −1", lambda: __import__(
            "explorer.app.controls", fromlist=["x"]).switched_type(
            state_of("07-local-vs-directional").lights[0], "directional") == (0, 0, -1)),
    ],
    "08-phong-specular": [
        ("pixel (150, 151), on the lower-right flank of the highlight", lambda: (
            lambda x, y, f: 150 > x and 151 > y and f.terms["specular"][151, 150, 0] > 0.01)(
            *_brightest("08-phong-specular"))),
    ],
    "11-multiple-lights": [
        ("light 1 (the green one)", lambda: np.argmax(
            state_of("11-multiple-lights").lights[1].color) == 1),
        ("so that the red and green highlights overlap", _highlights_overlap),
    ],
    "12-ambient": [
        ("(192, 300), where the ring faces the camera", lambda: (
            lambda f, st: float(f.normal[300, 192] @ (np.subtract(st.camera.eye,
                                                                 f.position[300, 192]) /
                                                     np.linalg.norm(np.subtract(
                                                         st.camera.eye,
                                                         f.position[300, 192]))))
            > 0.95)(state_of("12-ambient").render(), state_of("12-ambient"))),
        ("position 0, 0, 5 (where the eye is)",
         lambda: np.allclose(state_of("12-ambient").camera.eye, (0, 0, 5))),
    ],
    "13-putting-it-together": [
        ("Pixel (119, 165) is on a highlight", lambda: state_of(
            "13-putting-it-together").render().terms["specular"][165, 119, 0] > 0.1),
        ("one directional, one local", lambda: [li.type for li in state_of(
            "13-putting-it-together").lights] == ["directional", "point"]),
    ],
    "14-programmable-shading": [
        ("the highlight is off there", lambda: _toon_spot_off(192, 192)),
    ],
}


@pytest.mark.parametrize("name", sorted(SCENE_CLAIMS))
def test_what_a_lesson_says_about_its_scene_is_true(name):
    lesson = L.load_lesson(name)
    text = " ".join(" ".join(t.split()) for _, t in prose(lesson))
    for words, holds in SCENE_CLAIMS[name]:
        assert words in text.replace("**", ""), f"{name} no longer says {words!r}"
        assert holds(), f"{name} says {words!r}: the engine's scene disagrees"


# -- the 50-minute lab ------------------------------------------------------------------------
def test_the_50_minute_lab_path():
    """Core lessons marked, in lecture order, within 50 minutes, covering the pipeline and the
    combined model; the picker says core or optional for each; the README lists the path."""
    from pathlib import Path

    from explorer.app.lessoncard import LAB_MINUTES, lab_path, picker_options

    path = lab_path(NAMES)
    assert 5 <= len(path) and sum(m for _, _, m in path) <= LAB_MINUTES == 50
    names = [n for n, _, _ in path]
    for topic in ("minimal", "z-buffer", "phong-shading", "lambert", "phong-specular",
                  "ambient", "together"):
        assert any(topic in n for n in names), f"the lab path has no {topic} lesson"
    labels = picker_options(NAMES)
    assert list(labels.values()) == NAMES
    for label, name in labels.items():
        core = L.load_lesson(name).core
        assert label.endswith("min") if core else label.endswith("optional"), label
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme[readme.index("50-minute lab"):]
    for name, title, minutes in path:
        assert title in section and f"{minutes} min" in section, f"README: {title}"
