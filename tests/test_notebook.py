"""The explorer in Jupyter, without a browser: what a notebook shows is what the app shows.

A Frame's PNG is its 8-bit image exactly; ``frame.show(name)`` is the lesson app's buffer view
(the same pixels and range the page shows for the same state); the engine's colour maps are
matplotlib's; reprs say what a lecturer needs; ``lesson()`` builds the app's own page from the
settings it is given and names bad ones; the figures are the CLI's pictures; a Panel document
filled by ``explorer.notebook.offline`` keeps every stylesheet off the network after updates.
The real-browser proof (JupyterLab, network blocked) is ``test_notebook_browser.py``.
"""
from __future__ import annotations

import base64
import io
import sys

import numpy as np
import pytest
from PIL import Image

from pipeline import Camera, DirectionalLight, Material, Mesh, PointLight, Scene, render
from pipeline import colormaps, picture, view
from explorer.scenes import build_scene


def png_pixels(data: bytes) -> np.ndarray:
    img = Image.open(io.BytesIO(data))
    assert img.mode == "RGB"
    return np.asarray(img)


def url_pixels(src: str) -> np.ndarray:
    return png_pixels(base64.b64decode(src.split(",", 1)[1]))


@pytest.fixture(scope="module")
def frame():
    scene, cam = build_scene("overlap")
    scene.lights.append(PointLight(position=(2, 3, 4), color=(0.5, 0.6, 1.0)))
    return render(scene, cam, mode="phong", size=(96, 64))


# -- the engine side (pipeline imports NumPy only) ------------------------------------------------
def test_pipeline_draws_without_pillow_or_panel():
    import subprocess

    code = ("import sys; sys.modules['PIL'] = None; sys.modules['panel'] = None; "
            "sys.modules['matplotlib'] = None\n"
            "from pipeline import render\nfrom explorer.scenes import build_scene\n"
            "s, c = build_scene('cube'); f = render(s, c, size=(40, 30))\n"
            "assert f._repr_png_().startswith(b'\\x89PNG')\n"
            "assert f.show('depth').png().startswith(b'\\x89PNG')\n"
            "assert 'explorer' not in [m.split('.')[0] for m in sys.modules if 'pipeline' in m]\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_frame_displays_as_its_final_image_exactly(frame):
    img = png_pixels(frame._repr_png_())
    assert img.shape == (64, 96, 3)
    assert np.array_equal(img, frame.rgb8())


@pytest.mark.parametrize("shape", [(1, 1, 3), (7, 5, 3), (64, 33, 3)])
def test_png_writer_is_lossless(shape):
    rng = np.random.default_rng(sum(shape))
    img = rng.integers(0, 256, shape, dtype=np.uint8)
    assert np.array_equal(png_pixels(picture.png_bytes(img)), img)


def test_png_writer_refuses_what_is_not_rgb():
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        picture.png_bytes(np.zeros((4, 4)))


@pytest.mark.parametrize("name", ["magma", "viridis"])
def test_colour_maps_are_matplotlibs(name):
    import matplotlib

    lut = np.asarray(matplotlib.colormaps[name](np.linspace(0, 1, 256)))[:, :3]
    expect = np.floor(np.clip(lut, 0, 1) * 255 + 0.5).astype(np.uint8)
    assert np.array_equal(colormaps.COLORMAPS[name], expect)


def test_visualize_keeps_any_matplotlib_colour_map():
    from explorer.visualize import apply_colormap

    v = np.linspace(0, 1, 12).reshape(3, 4)
    assert apply_colormap(v, 0, 1, "plasma").shape == (3, 4, 3)
    assert np.array_equal(apply_colormap(v, 0, 1, "magma"),
                          colormaps.apply_colormap(v, 0, 1, "magma"))


def test_show_is_the_buffer_view_with_its_range(frame):
    for name in view.buffer_names(frame):
        pic = frame.show(name)
        img, used = view.buffer_view(frame, name)[:2]
        assert np.array_equal(pic.array, img), name
        assert pic.range == used
        assert np.array_equal(png_pixels(pic.png()), img), name
    d = frame.show("depth")
    covered = frame.face >= 0
    assert d.range == (frame.depth[covered].min(), frame.depth[covered].max())
    assert "magma" in d._repr_html_() and f"{d.range[1]:.4g}" in d.caption()
    assert frame.show("specular[1]").note.startswith("light 1's")


def test_show_fixed_range_and_rows(frame):
    pic = frame.show("diffuse", vrange=(0, 2))
    assert pic.range == (0.0, 2.0)
    expect = np.floor(np.clip(frame.terms["diffuse"] / 2, 0, 1) * 255 + 0.5).astype(np.uint8)
    assert np.array_equal(pic.array, expect)
    pics = frame.show("depth", "normal", "face")
    assert [p.name for p in pics] == ["depth", "normal", "face"]
    strip = png_pixels(pics._repr_png_())
    assert strip.shape == (64, 3 * 96 + 2 * pics.GAP, 3)
    assert np.array_equal(strip[:, 96 + pics.GAP:2 * 96 + pics.GAP], pics[1].array)
    assert pics._repr_html_().count("<figure") == 3
    zoomed = frame.show(zoom=3)._repr_html_()
    assert 'width="288" height="192"' in zoomed


def test_show_names_the_buffers_it_knows(frame):
    with pytest.raises(ValueError, match="choose one of color, depth"):
        frame.show("colour")
    with pytest.raises(TypeError):
        frame.show(["depth"])


def test_notebook_shows_what_the_app_page_shows():
    from explorer.app import views

    app = views.LessonApp("11-multiple-lights")
    for name in ("depth", "coverage", "diffuse[1]", "specular", "normal"):
        app.buffer_select.value = name
        pic = app.state.frame.show(name)
        assert np.array_equal(url_pixels(app.buffer_image.src), pic.array), name
        if pic.range is not None:
            assert (app.range_lo.value, app.range_hi.value) == (
                float(f"{pic.range[0]:.4g}"), float(f"{pic.range[1]:.4g}"))
    assert np.array_equal(png_pixels(app.state.frame._repr_png_()), url_pixels(app.image.src))


# -- reprs ---------------------------------------------------------------------------------------
def test_scene_and_mesh_describe_themselves():
    from IPython.lib.pretty import pretty

    scene, _ = build_scene("overlap")
    scene.lights.append(PointLight(position=(2, 3, 4), color=(1, 0.5, 0.5)))
    one = repr(scene)
    assert one == ("Scene(3 meshes, 4248 triangles, 2 lights, ambient (1, 1, 1), "
                   "background (0, 0, 0))")
    long = pretty(scene)
    assert long == str(scene) and long.splitlines()[0] == one
    assert "meshes[1] 'cube B': faces 12..23 (12 triangles, 24 vertices, transformed)" in long
    assert "lights[1] PointLight(position=(2, 3, 4), color=(1, 0.5, 0.5), intensity=1)" in long
    m = Mesh([[0, 0, 0], [1, 0, 0], [0, 2, 0]], [[0, 1, 2]], name="tri")
    assert repr(m) == ("Mesh('tri': 3 vertices, 1 triangles, normals from faces, model box "
                       "(0, 0, 0)..(1, 2, 0); Material(color=(0.8, 0.8, 0.8), ka=0.1, kd=0.7, "
                       "ks=0.3, n=32))")


@pytest.mark.parametrize("obj", [
    Material(color=(0.25, 0.5, 1.0), ka=0.2, kd=0.5, ks=0.75, n=64.0),
    Material(specular_color=(1.0, 0.5, 0.25)),
    DirectionalLight(direction=(0.0, 0.0, -1.0), color=(1.0, 0.5, 0.25), intensity=2.0),
    PointLight(position=(1.0, 2.0, 3.0), attenuation=(1.0, 0.5, 0.0)),
])
def test_material_and_light_reprs_read_back(obj):
    assert eval(repr(obj)) == obj


def test_pixel_story_prints_as_text(frame):
    from IPython.lib.pretty import pretty

    story = frame.explain(48, 32)
    assert pretty(story) == str(story) and str(story).startswith("pixel (48, 32)")


# -- explorer.notebook ------------------------------------------------------------------------
def test_figures_are_the_cli_pictures():
    from explorer import notebook as nb

    scene, cam = build_scene("sphere", tessellation=12)
    s = nb.strip(scene, cam, size=(48, 48))
    assert set(s.panels) == {"minimal", "zbuffer", "flat", "gouraud", "phong"}
    x0, y0, x1, y1 = s.panels["phong"]
    assert np.array_equal(s.array[y0:y1, x0:x1], s.frames["phong"].rgb8())
    g = nb.grid("cube", ks=[0.2, 0.8], n=[8], size=(40, 40))
    assert set(g.panels) == {"ks=0.2,n=8", "ks=0.8,n=8"}
    assert png_pixels(g._repr_png_()).shape == (g.height, g.width, 3)
    lobe = nb.lobe(n=16)
    assert (lobe.width, lobe.height) == (760, 320)
    with pytest.raises(ValueError, match="blinn"):
        nb.lobe(n=16, specular="cook")


def test_figure_save_keeps_its_panels(tmp_path):
    from explorer import notebook as nb
    from explorer.pictures import panels_of

    f = nb.grid("cube", ks=[0.5], n=[4, 16], size=(32, 32))
    f.save(tmp_path / "grid.png")
    assert panels_of(tmp_path / "grid.png") == f.panels


@pytest.mark.reference
def test_compare_is_engine_reference_difference():
    from explorer import notebook as nb

    fig = nb.compare("cube", mode="flat", size=(48, 48))
    assert set(fig.panels) >= {"engine", "reference", "heatmap"}
    x0, y0, x1, y1 = fig.panels["engine"]
    assert np.array_equal(fig.array[y0:y1, x0:x1], fig.comparison.frame.rgb8())
    assert fig.comparison.metrics.max_abs <= 1
    assert repr(fig.comparison).startswith("Comparison(flat, 48x48, vtk conventions: compared")


@pytest.mark.reference
def test_reference_result_displays_as_its_picture():
    from explorer.reference import reference_render

    scene, cam = build_scene("cube")
    ref = reference_render(scene, cam, mode="flat", size=(40, 30))
    assert np.array_equal(png_pixels(ref._repr_png_()), ref.color)
    assert repr(ref).startswith("RefResult(flat, 40x30, ") and len(repr(ref)) < 300


def test_compare_a_shader_with_the_built_in_model():
    from explorer import notebook as nb

    scene, cam = build_scene("sphere", tessellation=10)
    same = nb.compare(scene, cam, shader="blinn_phong", size=(40, 40))
    assert same.comparison.metrics.max_abs == 0
    fn = lambda s: np.asarray(s.n) * 0.5 + 0.5  # noqa: E731
    other = nb.compare(scene, cam, shader=fn, mode="gouraud", size=(40, 40))
    assert other.comparison.metrics.max_abs > 0 and other.kind == "shader compare"
    with pytest.raises(ValueError, match="preset"):
        nb.compare(scene, cam, shader="no-such-preset")


def test_scene_arguments_are_checked():
    from explorer import notebook as nb

    scene, cam = build_scene("cube")
    with pytest.raises(TypeError, match="give the camera"):
        nb.strip(scene)
    with pytest.raises(TypeError, match="catalog name"):
        nb.grid(42)
    with pytest.raises(ValueError, match="unknown scene"):
        nb.grid("teapot-of-doom")
    with pytest.raises(TypeError, match="mode='flat'"):
        nb.compare("sphere", "flat")
    assert nb.grid((scene, cam), ks=[0.5], n=[8], size=(32, 32)).kind == "grid"


def test_story_and_row(frame):
    from explorer import notebook as nb
    from explorer.app.inspector import story_html

    st = nb.story(frame, 48, 32)
    assert st._repr_html_() == story_html(frame.explain(48, 32))
    assert str(st) == str(frame.explain(48, 32))
    with pytest.raises(ValueError, match="outside"):
        nb.story(frame, 96, 0)
    r = nb.row(frame, frame.show("depth"), np.zeros((10, 20, 3), np.uint8), titles=["a", "b", "c"])
    assert [p.name for p in r] == ["a", "b", "c"] and r[1].range == frame.show("depth").range
    assert np.array_equal(r[0].array, frame.rgb8())
    with pytest.raises(ValueError, match="titles"):
        nb.row(frame, titles=["a", "b"])


def test_lesson_names_resolve():
    from explorer.notebook.page import resolve_name

    assert resolve_name(8) == resolve_name("08") == resolve_name("phong-specular") \
        == "08-phong-specular"
    assert resolve_name(None) == "01-minimal-pipeline"
    with pytest.raises(ValueError, match="matches 05-phong-shading, 08-phong-specular"):
        resolve_name("phong")
    with pytest.raises(ValueError, match="is not one of them"):
        resolve_name(99)


def test_lesson_is_the_apps_page_with_the_given_settings():
    import panel as pn

    from explorer import notebook as nb

    page = nb.lesson(9, ks=0.8, n=128, specular="phong", color=(0.2, 0.4, 0.9), azimuth=20,
                     lights=[DirectionalLight(direction=(0, 0, -1)),
                             PointLight(position=(1, 2, 3), color=(1, 0.5, 0.5))],
                     size=(128, 128), buffer="specular")
    st = page.state
    assert (st.material.ks, st.material.n, st.specular, st.azimuth) == (0.8, 128, "phong", 20)
    assert st.material.color == (0.2, 0.4, 0.9) and len(st.lights) == 2
    assert page.frame.size == (128, 128) and page.app.buffer_select.value == "specular"
    assert page.app.query()["lesson"] == "09-blinn-phong"
    layout = page.__panel__()
    assert isinstance(layout, pn.Row) and not isinstance(layout, pn.template.BaseTemplate)
    sidebar, main = layout.objects
    assert page.app.lesson_select in sidebar.objects
    assert any(o is page.app.image for o in main.select())
    page.app.ks.value = 0.3  # the page's own callbacks render again, shading only
    ran = [r.name for r in page.frame.stages if r.skipped is None]
    assert "shade" in ran and "rasterize" not in ran
    assert page.frame.scene_state[1][0].ks == 0.3
    assert repr(page).startswith("lesson('09-blinn-phong', ks=0.8")
    page.close()


@pytest.mark.parametrize("kwargs, error, match", [
    ({"kz": 1}, TypeError, "unknown setting 'kz'"),
    ({"ks": "lots"}, ValueError, "ks='lots' is not a number"),
    ({"mode": "raytraced"}, ValueError, "mode='raytraced'"),
    ({"buffer": "nope"}, ValueError, "no buffer 'nope'; buffers: "),
    ({"size": (200, 100)}, ValueError, "square"),
    ({"ks": True}, ValueError, "True/False"),
])
def test_lesson_names_bad_settings(kwargs, error, match):
    from explorer import notebook as nb

    with pytest.raises(error, match=match):
        nb.lesson("08-phong-specular", **kwargs)


def test_offline_page_keeps_stylesheets_local_after_updates():
    """A page rendered the way VS Code shows Panel (an ipywidget, ``offline.widget_bundle``),
    then updated as a slider move updates it (a pane's text, a new widget), references Panel's
    CSS only as ``data:`` addresses: never the CDN, never a server path. (JupyterLab's own
    rendering path is proven in a browser: ``test_notebook_browser.py``.)"""
    import panel as pn
    from bokeh.models import ImportedStyleSheet
    from panel.io.state import state

    from explorer.notebook import offline

    before = set(state._stylesheets.keys())
    md = pn.pane.Markdown("one")
    col = pn.Column(md, pn.widgets.FloatSlider(start=0, end=1), pn.widgets.Select(options=["a"]))
    bundle, _ = offline.widget_bundle(col)
    assert "application/vnd.jupyter.widget-view+json" in bundle
    docs = [d for d in state._stylesheets.keys() if d not in before]
    assert docs
    md.object = "two"
    col.append(pn.widgets.TextInput(value="new"))

    def urls():
        for d in docs:
            for m in d.models:
                sheets = [m] + list(getattr(m, "stylesheets", None) or [])
                yield from (s.url for s in sheets if isinstance(s, ImportedStyleSheet))

    found = list(urls())
    assert found and all(u.startswith("data:text/css;base64,") for u in found), \
        sorted({u[:70] for u in found if not u.startswith("data:")})
    offline.inline_stylesheets()
    assert offline.inline_stylesheets() == 0  # filled documents are never filled twice
    assert all(a.startswith(("https://", "static/")) for a in offline.addresses("css/x.css"))


# -- shape ------------------------------------------------------------------------------------
def test_nothing_the_notebook_uses_imports_it_back():
    """The notebook is built on the app and the pictures, never the reverse (the graph and the
    whole tree's rules, pipeline never importing explorer among them: tests/test_structure.py)."""
    from test_structure import import_graph

    graph = import_graph()
    for start in [n for n in graph if n.startswith("explorer.notebook")]:
        seen, todo = set(), [d for d in graph[start] if not d.startswith("explorer.notebook")]
        while todo:
            n = todo.pop()
            if n in seen:
                continue
            seen.add(n)
            for d in graph[n]:
                assert not d.startswith("explorer.notebook"), f"{n} imports {d} back"
                todo.append(d)
