"""The lesson app's controls without a browser: what each control shows is what the engine uses.

Each test drives ``LessonApp`` (one session's page object) directly, the way Panel's callbacks
do, and compares with the engine or the lesson file: the first frame's stage times are real, idle
controls are disabled and say why, colours keep their exact values, the range boxes show the
range in use, "reset lesson" restores the lesson, the tessellation control rebuilds the mesh, the
address describes the state, downloads are the pixels shown, an empty upload says so.
"""
from __future__ import annotations

import io
from dataclasses import replace

import numpy as np
import pytest
from PIL import Image

from explorer.app import lessons as L
from explorer.app import urlstate, views
from explorer.app.state import LessonState
from explorer.scenes import build_scene


def release(widget, value):
    """Move a slider to ``value`` and let go (``value`` then ``value_throttled``, as Panel does)."""
    import param
    widget.value = value
    with param.edit_constant(widget):
        widget.value_throttled = value


def png_pixels(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def url_pixels(src: str) -> np.ndarray:
    import base64
    return png_pixels(base64.b64decode(src.split(",", 1)[1]))


@pytest.fixture(scope="module")
def app():
    return views.LessonApp("08-phong-specular")


# -- first view ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["01-minimal-pipeline", "08-phong-specular", "11-multiple-lights"])
def test_first_frame_shows_real_stage_times(name):
    a = views.LessonApp(name)
    a.tabs.active = views.TAB_TIMINGS          # (rendered when its tab is opened)
    cached = [r.name for r in a.state.frame.stages if r.skipped and "cached" in r.skipped]
    assert cached == [], f"first frame of {name}: {cached} reported as cached"
    assert "cached" not in a.timings.object
    for r in a.state.frame.stages:
        if r.skipped is None:
            assert r.ms > 0.0 and f"{r.ms:.2f} ms" in a.timings.object
    # the same after a lesson switch through the menu, and the open tab follows it
    a.lesson_select.value = "05-phong-shading"
    assert not [r for r in a.state.frame.stages if r.skipped and "cached" in r.skipped]
    assert a.tabs.active == views.TAB_TIMINGS
    assert f"{a.state.frame.stages[0].ms:.2f} ms" in a.timings.object


# -- honest controls ----------------------------------------------------------------------------
def test_n_slider_shows_the_lessons_n_after_a_switch():
    a = views.LessonApp("11-multiple-lights")
    options = list(a.n.options)
    assert a.n.value == 48.0 and "<b>48</b>" in a.n._text.value
    a.lesson_select.value = "12-ambient"
    assert a.state.material.n == 32.0 and a.n.value == 32.0
    assert "<b>32</b>" in a.n._text.value
    assert list(a.n.options) == options, "the stops changed: the slider is rebuilt on a switch"
    assert a.n._slider.value == options.index(32.0)


def test_material_controls_are_disabled_where_they_do_nothing(app):
    app.lesson_select.value = "05-phong-shading"
    for w in (app.ka, app.kd, app.ks, app.n, app.ambient, app.specular):
        assert not w.disabled
    assert app.unlit.disabled and "unlit modes" in app.unlit.description
    for mode in ("minimal", "zbuffer"):
        app.mode.value = mode
        for w in (app.ka, app.kd, app.ks, app.n, app.ambient):
            assert w.disabled
            assert f"no effect in {mode} mode" in app.hints[id(w)].value
            assert app.hints[id(w)].visible
        assert app.specular.disabled and "no effect" in app.specular.description
        assert all(w.disabled for card in app.light_cards for w in card.widgets)
        assert not app.unlit.disabled and not app.color.disabled
        # really no effect: the unlit image does not depend on them
        before = app.state.render().rgb8()
        app.state.material = replace(app.state.material, ka=0.9, kd=0.0, ks=1.0, n=2.0)
        assert np.array_equal(app.state.render().rgb8(), before)
    app.unlit.value = "face"
    assert app.color.disabled and "'face'" in app.color.description
    app.mode.value = "phong"
    assert not app.ks.disabled and not app.hints[id(app.ks)].visible and app.unlit.disabled


def test_colours_keep_their_exact_values():
    a = views.LessonApp("11-multiple-lights")
    colour = a.state.material.color
    lights = [li.color for li in a.state.lights]
    setup = L.load_lesson("11-multiple-lights").setup
    assert colour == tuple(setup["material"]["color"])
    assert lights == [tuple(li["color"]) for li in setup["lights"]]
    # these colours are not 8-bit values: a re-read from the picker would change them
    assert any(round(c * 255) / 255 != c for c in colour + lights[1])
    a.ks.value = 0.25
    a.kd.value = 0.5
    a.light_cards[1].intensity.value = 0.7
    assert a.state.material.color == colour, "a shading slider re-read the 8-bit colour picker"
    assert [li.color for li in a.state.lights] == lights
    assert a.state.lights[1].intensity == 0.7
    # the user picks a new colour: that one is used
    a.color.value = "#ff0000"
    assert a.state.material.color == (1.0, 0.0, 0.0)


def test_range_boxes_show_the_range_in_use():
    a = views.LessonApp("12-ambient")
    assert a.buffer_select.value == "ambient" and a.auto_range.value
    frame = a.state.frame
    covered = frame.face >= 0
    amb = frame.terms["ambient"]
    assert a.range_lo.value == 0.0
    assert a.range_hi.value == float(f"{amb[covered].max():.4g}")  # as many digits as fit
    assert f"range 0 .. {amb[covered].max():.4g}" in a.buffer_note.object
    assert a.range_lo.disabled and a.range_hi.disabled
    shown = url_pixels(a.buffer_image.src)
    assert shown[covered].max() == 255, "the ambient buffer looks black although it has signal"
    # the picture is exactly term / range max
    expect = np.floor(np.clip(amb / float(amb[covered].max()), 0, 1) * 255 + 0.5).astype(np.uint8)
    assert np.array_equal(shown, expect)
    # a typed range is used as typed
    a.auto_range.value = False
    assert not a.range_lo.disabled
    a.range_hi.value = 0.2
    expect = np.floor(np.clip(amb / 0.2, 0, 1) * 255 + 0.5).astype(np.uint8)
    assert np.array_equal(url_pixels(a.buffer_image.src), expect)
    # depth: the boxes show the covered min..max
    a.auto_range.value = True
    a.buffer_select.value = "depth"
    d = frame.depth[covered]
    assert (a.range_lo.value, a.range_hi.value) == (float(f"{d.min():.4g}"),
                                                    float(f"{d.max():.4g}"))
    # buffers without a range: the boxes are idle and say so
    a.buffer_select.value = "normal"
    assert a.range_lo.disabled and "fixed colour mapping" in a.range_lo.description
    assert a.range_lo.value is None and a.range_hi.value is None  # no stale 0 .. 1
    a.auto_range.value = False
    a.buffer_select.value = "depth"  # boxes empty: the auto range, shown in them
    assert (a.range_lo.value, a.range_hi.value) == (float(f"{d.min():.4g}"),
                                                    float(f"{d.max():.4g}"))


def test_reset_lesson_restores_the_lessons_settings():
    a = views.LessonApp("08-phong-specular")
    lesson_params = a.state.params()
    a.ks.value = 0.95
    a.mode.value = "gouraud"
    release(a.azimuth, 40.0)
    assert a.state.params() != lesson_params
    assert a.query()["ks"] == "0.95" and a.query()["mode"] == "gouraud"
    a.reset.clicks += 1
    assert a.state.params() == lesson_params
    assert a.ks.value == lesson_params["ks"] and a.mode.value == "phong"
    assert a.query() == {"lesson": "08-phong-specular"}


def test_tessellation_control_rebuilds_the_catalog_mesh():
    a = views.LessonApp("03-flat-shading")
    assert not a.tessellation.disabled and a.tessellation.value == 10
    faces_10 = len(a.state.scene.meshes[0].faces)
    release(a.tessellation, 32)
    expect = len(build_scene("sphere", tessellation=32)[0].meshes[0].faces)
    assert len(a.state.scene.meshes[0].faces) == expect > faces_10
    assert int(a.state.frame.face.max()) >= faces_10  # the image shows the finer mesh
    assert a.query()["tess"] == "32"
    a.scene_select.value = "torus"
    assert a.state.tessellation is None and a.tessellation.value == 48
    a.scene_select.value = "cube"
    assert a.tessellation.disabled
    assert "parametric" in a.hints[id(a.tessellation)].value


def test_the_sphere_is_seen_from_the_side():
    """As on the slides: poles up and down (y), the eye on +z sees the equator's band structure,
    lit from the upper left (the brightest pixel is up and to the left of the centre)."""
    scene, cam = build_scene("sphere", tessellation=8)
    v = scene.meshes[0].vertices
    top = v[np.argmax(v[:, 1])]
    assert np.allclose(top, (0, 1, 0), atol=1e-12)
    assert v[:, 2].max() < 0.99  # no pole on the axis towards the eye
    from pipeline import render
    frame = render(scene, cam, "phong", size=(64, 64))
    lum = frame.color.sum(axis=-1)
    y, x = np.unravel_index(np.argmax(lum), lum.shape)
    assert x < 32 and y < 32
    # the centre of the image is inside one band (two triangles), not the pole where all
    # 2 x 8 triangles of the first band meet (the bull's-eye of a pole-on view)
    c = frame.face[28:37, 28:37]
    assert len(np.unique(c[c >= 0])) <= 4


# -- take it home --------------------------------------------------------------------------------
def test_downloads_are_exactly_the_pixels_shown():
    a = views.LessonApp("05-phong-shading")
    final = png_pixels(a.dl_final.callback().getvalue())
    assert np.array_equal(final, a.state.frame.rgb8())
    assert np.array_equal(final, url_pixels(a.image.src))
    assert np.array_equal(png_pixels(a.dl_buffer.callback().getvalue()),
                          url_pixels(a.buffer_image.src))
    assert a.dl_final.filename == "05-phong-shading-phong-final.png"
    assert a.dl_story.disabled and a.dl_reference.disabled
    a.image.clicked = [150, 140, 1]
    text = a.dl_story.callback().getvalue().decode()
    assert not a.dl_story.disabled and text.endswith(str(a.state.frame.explain(150, 140)) + "\n")
    assert a.dl_story.filename.endswith("pixel-150-140.txt")


@pytest.mark.reference
def test_reference_downloads_are_the_reference_shown():
    a = views.LessonApp("05-phong-shading")
    a.size.value = 128
    a.show_ref.value = True
    assert not a.dl_reference.disabled and not a.dl_difference.disabled
    assert np.array_equal(png_pixels(a.dl_reference.callback().getvalue()),
                          url_pixels(a.ref_image.src))
    assert np.array_equal(png_pixels(a.dl_difference.callback().getvalue()),
                          url_pixels(a.ref_heat.src))


def test_the_address_describes_the_state():
    lesson = L.load_lesson("11-multiple-lights")
    default = LessonState.from_lesson(lesson)
    st = LessonState.from_lesson(lesson)
    st.material = replace(st.material, ks=0.8125, n=64.0, color=(0.85, 0.55, 0.3))
    st.lights[1] = replace(st.lights[1], on=False)
    st.lights[2] = replace(st.lights[2], vector=(0.5, 2.0, 1.0), color=(1.0, 0.5, 0.25))
    st.azimuth, st.size, st.mode = 30.0, 256, "gouraud"
    q = urlstate.query_from_state(lesson.name, st, default, "diffuse[1]", "diffuse")
    assert q["ks"] == "0.8125" and q["n"] == "64" and q["az"] == "30" and q["mode"] == "gouraud"
    assert "kd" not in q and "fov" not in q and q["buffer"] == "diffuse[1]"
    again = LessonState.from_lesson(lesson)
    buffer, problems = urlstate.apply_query(again, q)
    assert problems == [] and buffer == "diffuse[1]"
    assert again.params() == st.params()
    assert np.array_equal(again.render().rgb8(), st.render().rgb8())
    # bad values: named, skipped, the rest applies
    again = LessonState.from_lesson(lesson)
    _, problems = urlstate.apply_query(again, {"ks": "shiny", "mode": "raytrace", "n": "16",
                                               "lights": "dir:0,0,0:1,1,1:1", "size": "99999"})
    assert again.material.n == 16.0 and again.material.ks == default.material.ks
    assert len(problems) == 4 and any("ks='shiny'" in p for p in problems)


def test_app_opens_the_state_an_address_gives():
    a = views.LessonApp("08-phong-specular", query={"ks": "0.8", "n": "100", "buffer": "normal",
                                                     "az": "-20"})
    assert a.state.material.ks == 0.8 and a.state.material.n == 100.0
    assert a.ks.value == 0.8 and a.n.value == 100.0 and "<b>100</b>" in a.n._text.value
    assert a.buffer_select.value == "normal" and a.azimuth.value == -20
    assert not a.alert.visible
    assert a.query() == {"lesson": "08-phong-specular", "ks": "0.8", "n": "100",
                         "az": "-20", "buffer": "normal"}
    bad = views.LessonApp("08-phong-specular", query={"fov": "wide"})
    assert bad.alert.visible and "fov=&#x27;wide&#x27;" in bad.alert.object


def test_empty_upload_gives_a_clear_error_and_replaces_the_previous_one():
    a = views.LessonApp("05-phong-shading")
    a.upload.param.update(filename="bad.ply", value=b"ply\nnonsense\n")
    assert a.alert.visible and "bad.ply" in a.alert.object
    a.upload.param.update(filename="empty.obj", value=b"")
    assert a.alert.visible and "empty.obj" in a.alert.object and "empty" in a.alert.object
    assert "bad.ply" not in a.alert.object
    a.upload.param.update(filename="bad.ply", value=b"ply\nnonsense\n")
    a.upload.param.update(filename="empty2.obj", value=None)  # how the browser sends it
    assert "empty2.obj" in a.alert.object and "empty" in a.alert.object
    a.upload.param.update(filename="points.obj", value=b"v 0 0 0\nv 1 0 0\n")
    assert "points.obj" in a.alert.object and "not a triangle mesh" in a.alert.object
    assert a.state.scene_name == "sphere"


def test_lobe_plot_text_is_at_least_12_px():
    from matplotlib.text import Text

    from explorer.app import lobe
    fig = lobe.lobe_figure(32, "blinn", *views.LOBE_SIZE)
    texts = [t for t in fig.findobj(Text) if t.get_text().strip() and t.get_visible()]
    assert len(texts) > 10
    for t in texts:
        px = t.get_fontsize() * fig.dpi / 72
        assert px >= 12, f"{t.get_text()!r}: {px:.1f} px"
    png = png_pixels(lobe.lobe_png(32, "blinn", *views.LOBE_SIZE))
    assert png.shape[:2] == (views.LOBE_SIZE[1], views.LOBE_SIZE[0])


def test_a_lesson_can_add_an_extra_panel(tmp_path, monkeypatch):
    import panel as pn

    (tmp_path / "01-extra.md").write_text('+++\ntitle = "t"\nscene = "cube"\npanel = "demo"\n+++\n')
    (tmp_path / "02-plain.md").write_text('+++\ntitle = "p"\nscene = "cube"\n+++\n')
    monkeypatch.setattr(L, "LESSON_DIR", tmp_path)
    made = []
    monkeypatch.setitem(views.EXTRA_PANELS, "demo",
                        lambda app: made.append(app) or pn.pane.Markdown("extra"))
    a = views.LessonApp("01-extra")
    assert made == [a] and a.extra.visible and a.extra.objects[0].object == "extra"
    a.lesson_select.value = "02-plain"
    assert not a.extra.visible and a.extra.objects == []
    with pytest.raises(L.LessonError, match="panel must be"):
        L.parse_lesson('+++\ntitle = "t"\npanel = "../x"\n+++\n', "bad")


# -- a light keeps its number; a constant buffer looks constant ---------------------------------
def test_a_light_keeps_its_number_when_another_is_off():
    """Lesson 11 asks students to switch lights off and read diffuse[1]: with light 1 off,
    diffuse[2] is still light 2's (the blue point light), diffuse[1] is empty, and the pixel
    story names the lights as the sidebar does."""
    a = views.LessonApp("11-multiple-lights")
    before = a.state.frame.terms["diffuse[2]"].copy()
    a.light_cards[1].on.value = False
    f = a.state.frame
    assert np.array_equal(f.terms["diffuse[2]"], before)
    assert not f.terms["diffuse[1]"].any()
    assert "diffuse[2]" in a.buffer_select.options
    a.image.clicked = [192, 192, 1]
    story = a.inspector.object
    assert "<td>1 (off)</td>" in story and "<td>2</td><td>Point</td>" in story
    assert a.query()["lights"].split(";")[1].endswith(":off")
    a.buffer_select.value = "diffuse[2]"
    assert "light 2" in a.buffer_note.object and "own term" in a.buffer_note.object
    # a light removed: the ones after it move up, in the sidebar and the buffers alike
    a.remove_light(0)
    assert [c.panel.objects[0].object for c in a.light_cards] == ["**light 0**", "**light 1**"]
    assert "diffuse[2]" not in a.buffer_select.options


def test_a_buffer_constant_within_rounding_shows_as_constant():
    """The depth of a face-on quad varies by ~1e-16 (rounding): shown as one value, not that
    noise stretched over the whole colour scale; the command line's picture likewise."""
    from explorer.visualize import buffer_image

    a = views.LessonApp("07-local-vs-directional")
    a.buffer_select.value = "depth"
    frame = a.state.frame
    covered = frame.face >= 0
    d = frame.depth[covered]
    assert 0 < d.max() - d.min() < 1e-12
    shown = url_pixels(a.buffer_image.src)
    assert len(np.unique(shown[covered], axis=0)) == 1 and shown[covered].max() > 0
    assert "constant" in a.buffer_note.object and "rounding" in a.buffer_note.object
    assert a.range_lo.value == a.range_hi.value
    cli_img = buffer_image(frame, "depth")
    assert len(np.unique(cli_img[covered], axis=0)) == 1
    # a real depth range is still stretched
    a.lesson_select.value = "05-phong-shading"
    a.buffer_select.value = "depth"
    assert "constant" not in a.buffer_note.object
    assert len(np.unique(url_pixels(a.buffer_image.src)[a.state.frame.face >= 0], axis=0)) > 50


def test_the_ks_n_grid_tab_draws_what_explorer_grid_draws():
    """Lesson 10's k_s × n grid: exactly ``explorer.pictures.grid_picture`` of the current scene
    (rows k_s, columns n), each panel the engine's frame at that material; drawn on a twin of
    the session's scene, so its stage cache is kept (a k_s press afterwards re-runs shading
    only)."""
    from dataclasses import replace

    from explorer.app.panes import GRID_KS, GRID_N, GRID_PANEL
    from explorer.pictures import grid_picture
    from pipeline import render

    a = views.LessonApp("10-shininess-lobe")
    a.tabs.active = views.TAB_GRID
    shown = png_pixels(a.grid.object)
    assert "explorer grid" in a.grid_note.object
    st = a.state
    pic = grid_picture(st.grid_scene(), st.camera, (GRID_PANEL, GRID_PANEL), GRID_KS, GRID_N,
                       "phong", "textbook", st.specular)
    assert np.array_equal(shown, np.asarray(pic.convert("RGB")))
    x0, y0, x1, y1 = pic.info["panels"]["ks=0.8,n=64"]
    twin = st.grid_scene()
    twin.meshes[0].material = replace(twin.meshes[0].material, ks=0.8, n=64.0)
    frame = render(twin, st.camera, mode="phong", size=(GRID_PANEL, GRID_PANEL),
                   specular=st.specular)
    assert np.array_equal(shown[y0:y1, x0:x1], frame.rgb8())
    st.material = replace(st.material, ks=0.5)
    ran = [r.name for r in st.render().stages if r.skipped is None]
    assert ran == ["shade", "output"], ran
