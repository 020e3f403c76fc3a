"""The lesson app's page: controls, views and the callbacks that connect them to a LessonState.

``LessonApp(lesson_name)`` builds everything for ONE browser session (``create_app`` in
``explorer/app/__init__.py`` makes one per session): its own ``LessonState`` (own Scene, own stage
cache), own widgets, own panes. Nothing here is module-global and mutable, so sessions are
isolated.

Update policy (what each change costs):
- shading-only (k_a, k_d, k_s, n, colour, I_a, light intensity): live while dragging (the
  slider's ``value``); the engine re-runs the shade (and lighting) stage only, the page gets the
  new image and, if it depends on shading, the buffer view.
- geometry (camera orbit, fov, image size, scene, mode): on release (``value_throttled``).
- the PyVista reference, the lobe plot and the pixel story: on release / on demand (they cost
  30–150 ms each).
- after every release the page's address is rewritten (``urlstate``): it is a link to the state.

Page layout (``_build_layout``): the sidebar holds the controls; the main column holds the title
and "reset lesson", then the image block (final image, buffer view, status, downloads) with the
lesson card beside it (or under it on a narrow window), then ``self.extra`` — a lesson's own
panel — then the tabs (pixel inspector, reference, stage timings, lobe).

A lesson's own panel: a lesson file says ``panel = "<name>"`` and a module registers
``EXTRA_PANELS["<name>"] = factory``; ``factory(app)`` gets this session's ``LessonApp`` (its
``state``, ``update()``, ``message()``) and returns a Panel object, shown in ``self.extra``
below the images for that lesson only (rebuilt on every opening of it).
"""
from __future__ import annotations

import html
import io
import json
import logging
from dataclasses import replace
from urllib.parse import urlencode

import numpy as np
import panel as pn

from explorer.scenes import SCENES
from explorer.visualize import buffer_names
from pipeline.view import NOTES

from . import checks as checks_mod
from . import urlstate
from .bufferview import buffer_view, has_range
from .inspector import story_html
from .lessons import LessonError, lesson_names, load_lesson, mesh_files
from .lobe import lobe_png
from .state import UPLOAD_SUFFIXES, LessonState, LightSpec, mesh_from_upload
from .widgets import ClickImage, data_url, png_bytes

log = logging.getLogger("explorer.app")

#: The shininess slider's stops: n on a log scale (1 .. 1024).
N_STOPS = sorted({round(float(v), 1) if v < 10 else float(round(v)) for v in
                  np.logspace(0, np.log10(1024), 31)} | {32.0, 64.0, 128.0, 8.0, 16.0, 4.0, 2.0})
SIZES = [128, 192, 256, 384, 512, 768]
UNLIT_MODES = ("minimal", "zbuffer")
#: The lobe plot's size in pixels (shown at its natural size: its text stays >= 12 px).
LOBE_SIZE = (760, 320)


def lesson_n_stops(names) -> list[float]:
    """N_STOPS and the n of every lesson: the shininess slider's fixed stops."""
    stops = set(N_STOPS)
    for name in names:
        try:
            n = load_lesson(name).setup.get("material", {}).get("n")
        except LessonError:
            continue
        if n is not None:
            stops.add(float(n))
    return sorted(stops)
#: Buffers whose picture changes when only shading parameters change.
SHADING_BUFFERS = ("color", "invalid", "ambient", "diffuse", "specular")


def _hex(rgb) -> str:
    return "#" + "".join(f"{int(round(255 * min(max(c, 0), 1))):02x}" for c in rgb)


def _rgb(hexstr: str) -> tuple:
    h = hexstr.lstrip("#")
    return tuple(int(h[i:i + 2], 16) / 255 for i in (0, 2, 4))


def _vec_text(v) -> str:
    return ", ".join(f"{c:g}" for c in v)


def _parse_vec(text: str) -> tuple:
    parts = [p for p in text.replace(";", ",").replace(" ", ",").split(",") if p]
    try:
        v = tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f"{text!r}: type three numbers, e.g. 1, -1, -1") from None
    if len(v) != 3 or not all(np.isfinite(v)):
        raise ValueError(f"{text!r}: type three finite numbers, e.g. 1, -1, -1")
    return v


#: Why a control is disabled, by cause (shown as the control's tooltip).
UNLIT_REASON = ("no effect in {mode} mode: the unlit modes paint the {unlit} colour without any "
                "lighting (choose flat, gouraud or phong to use it)")
LIT_ONLY_UNLIT = "only used by the unlit modes (minimal, zbuffer)"
#: Tessellation range and default of the catalog's parametric meshes.
TESSELLATION = {"sphere": (4, 64, 32, "latitude bands (about 4 t² triangles)"),
                "icosphere": (0, 5, 3, "subdivisions of the icosahedron (20 · 4^t triangles)"),
                "torus": (8, 96, 48, "segments around the ring")}

#: Extra panels a lesson can ask for with ``panel = "<name>"`` in its front matter: name ->
#: factory(app: LessonApp) returning a Panel object, shown below the images (``app.extra``).
EXTRA_PANELS: dict = {}

CSS = """
:host { --pe-gap: 8px; }
.pe-table td, .pe-table th {border:1px solid #ccc;padding:1px 5px;text-align:left;
  font-family:monospace;white-space:nowrap}
.pe-table th {background:#f0f0f0}
"""
#: Stylesheet of panes whose content may be wider than their box: it scrolls inside the pane.
SCROLL_X = ":host { overflow-x: auto; max-width: 100%; }"


#: Headings and text sizes of the page's Markdown, stated here so that the page looks the same
#: whichever design the components are rendered with.
MARKDOWN_CSS = """
h1, h2 { font-size: 1.35rem; font-weight: 600; margin: 0.3em 0; }
h3 { font-size: 1.1rem; font-weight: 600; margin: 0.6em 0 0.2em; }
h4 { font-size: 1rem; font-weight: 600; margin: 0.8em 0 0.2em; }
p, li { font-size: 0.9rem; line-height: 1.4; }
"""


#: Sliders: the bar keeps its colour when a slider is enabled again (Bokeh's slider falls back to
#: its own teal after a disabled spell, so a lesson opened after an unlit one looked different).
SLIDER_CSS = ".noUi-target:not([disabled]) .noUi-connect { background-color: #e6e6e6; }"


def _md(text: str = "", **kw):
    """A Markdown pane with the page's own heading sizes (MARKDOWN_CSS)."""
    return pn.pane.Markdown(text, stylesheets=[MARKDOWN_CSS], **kw)


def _set_slider(w, value):
    """Set a slider's ``value`` and ``value_throttled`` (Panel only fires ``value_throttled``
    watchers on a change: a stale one would swallow the user's first release at that value)."""
    import param

    w.value = value
    if "value_throttled" in w.param:
        with param.edit_constant(w):
            w.value_throttled = value


class LightCard:
    """The widgets of one light (type, direction/position, colour, intensity, on/off, remove)."""

    def __init__(self, app: "LessonApp", index: int, spec: LightSpec):
        self.app, self.index = app, index
        self.type = pn.widgets.Select(label="type", options=["directional", "point"],
                                      value=spec.type, width=110, css_classes=["pe-light-type"])
        self.vector = pn.widgets.TextInput(
            label="direction of travel" if spec.type == "directional" else "position (world)",
            value=_vec_text(spec.vector), width=170, css_classes=["pe-light-vector"])
        self.color = pn.widgets.ColorPicker(label="colour", value=_hex(spec.color), width=60)
        self.intensity = pn.widgets.FloatSlider(label="intensity", start=0, end=3, step=0.05,
                                                value=spec.intensity, width=250,
                                                css_classes=["pe-light-intensity"],
                                                stylesheets=[SLIDER_CSS])
        self.on = pn.widgets.Checkbox(label="on", value=spec.on, css_classes=["pe-light-on"])
        self.remove = pn.widgets.Button(label="remove", color="light", width=70,
                                        css_classes=["pe-light-remove"])
        self.type.param.watch(lambda e: self.changed(), "value")
        self.vector.param.watch(lambda e: self.changed(), "value")
        self.color.param.watch(lambda e: self.changed(), "value")
        self.on.param.watch(lambda e: self.changed(), "value")
        self.intensity.param.watch(lambda e: self.changed(live=True), "value")
        self.intensity.param.watch(lambda e: self.app.settled(), "value_throttled")
        self.remove.on_click(lambda e: self.app.remove_light(self.index))
        self.widgets = (self.type, self.vector, self.color, self.intensity, self.on)
        self.panel = pn.Card(pn.Row(self.type, self.on, self.remove),
                             pn.Row(self.vector, self.color),
                             self.intensity,
                             title=f"light {index}", collapsible=False, margin=(2, 2),
                             css_classes=["pe-light-card"])

    def changed(self, live=False):
        if self.app.syncing:
            return
        old = self.app.state.lights[self.index]
        try:
            vec = _parse_vec(self.vector.value)
            # the colour keeps its exact value unless the picker shows a different one
            color = old.color if self.color.value == _hex(old.color) else _rgb(self.color.value)
            spec = LightSpec(self.type.value, vec, color, self.intensity.value, self.on.value)
            spec.light()  # validates (zero direction etc.)
        except ValueError as exc:
            self.app.message(f"light {self.index}: {exc}")
            return
        self.vector.label = ("direction of travel" if spec.type == "directional"
                             else "position (world)")
        self.app.state.lights[self.index] = spec
        self.app.update(live=live)


class LessonApp:
    """One session's app. ``layout`` is the servable object.

    ``query``: the page address's parameters (``?lesson=...&ks=...``, see ``urlstate``), applied
    on top of the lesson's own settings when the page opens."""

    def __init__(self, lesson_name: str | None = None, query: dict | None = None):
        # One design for every component, those built later included (a lesson switch rebuilds
        # the light cards and the check rows, and re-renders others): without it they fall back
        # to Panel's default design and the page changes style after the first lesson.
        if pn.state.curdoc is not None:
            pn.config.design = pn.theme.Bootstrap
        self.syncing = False
        self.version = 0
        self.lesson = None
        self.state = LessonState()
        self.default_state = None
        self.default_buffer = "color"
        self.story_xy = None
        self.ref_stale = True
        self.shown = {}  # the uint8 pictures on the page: final, buffer, reference, difference
        self._answers = {}
        names = lesson_names()
        self._build_widgets(names)
        self._build_layout()
        first = lesson_name if lesson_name in names else (names[0] if names else None)
        if first is None:
            self.message("no lesson files found in lessons/")
        else:
            self.open_lesson(first, query=query)
        if lesson_name and lesson_name not in names:
            self.message(f"no lesson {lesson_name!r}; opened {first!r} instead")

    # -- widgets -------------------------------------------------------------------------------
    def _build_widgets(self, names):
        W = pn.widgets
        self.lesson_select = W.Select(label="Lesson", options=names, width=280,
                                      css_classes=["pe-lesson-select"])
        self.lesson_select.param.watch(lambda e: self.open_lesson(e.new), "value")
        self.reset = W.Button(label="reset lesson", width=110, css_classes=["pe-reset"],
                              description="back to this lesson's own settings",
                              margin=(12, 10, 0, 10))
        self.reset.on_click(lambda e: self.open_lesson(self.lesson.name)
                            if self.lesson else None)
        self.scene_select = W.Select(label="Scene", options=list(SCENES) + [
            f"mesh:{m}" for m in mesh_files()], width=140, css_classes=["pe-scene"])
        self.tessellation = W.IntSlider(label="tessellation", start=4, end=64, value=32,
                                        width=260, css_classes=["pe-tessellation"])
        self.tessellation.param.watch(self._on_tessellation, "value_throttled")
        self.upload = W.FileInput(accept=",".join(UPLOAD_SUFFIXES), multiple=False,
                                  css_classes=["pe-upload"], width=280)
        self.upload.param.watch(self._on_upload, ["value", "filename"])
        self.mode = W.Select(label="Mode", options=["minimal", "zbuffer", "flat", "gouraud",
                                                    "phong"], width=100, css_classes=["pe-mode"])
        self.specular = W.Select(label="Specular model", options={"Blinn-Phong (n·h)": "blinn",
                                                                  "Phong (v·r)": "phong"},
                                 width=140, css_classes=["pe-specular"])
        self.unlit = W.Select(label="Unlit colour", options=["material", "face"], width=100,
                              css_classes=["pe-unlit"])
        slider = dict(start=0.0, end=1.0, step=0.01, width=260)
        self.ka = W.FloatSlider(label="k_a (ambient)", css_classes=["pe-ka"], **slider)
        self.kd = W.FloatSlider(label="k_d (diffuse)", css_classes=["pe-kd"], **slider)
        self.ks = W.FloatSlider(label="k_s (specular)", css_classes=["pe-ks"], **slider)
        self.n = W.DiscreteSlider(label="n (shininess, log scale)", options=lesson_n_stops(names),
                                  value=32.0,
                                  width=260, css_classes=["pe-n"])
        self.color = W.ColorPicker(label="material colour C_d", value="#d98c4d", width=120,
                                   css_classes=["pe-color"])
        self.ambient = W.FloatSlider(label="I_a (ambient light)", css_classes=["pe-ambient"],
                                     **slider)
        self.add_light = W.Button(label="add light", color="primary", width=100,
                                  css_classes=["pe-add-light"])
        self.add_light.on_click(lambda e: self.add_new_light())
        self.lights_box = pn.Column(sizing_mode="stretch_width")
        self.light_cards = []
        self.hints = {}
        self.idle_note = pn.pane.HTML("", visible=False, css_classes=["pe-idle-note"],
                                      width=280, styles={"font-size": "13px", "color": "#8a4b00"})
        self.azimuth = W.FloatSlider(label="camera azimuth (deg)", start=-180, end=180, step=1,
                                     width=260, css_classes=["pe-azimuth"])
        self.elevation = W.FloatSlider(label="camera elevation (deg)", start=-89, end=89,
                                       step=1, width=260)
        self.distance = W.FloatSlider(label="camera distance", start=1.5, end=15, step=0.1,
                                      width=260)
        self.fov = W.FloatSlider(label="fov (vertical, deg)", start=5, end=120, step=1,
                                 width=260)
        self.size = W.Select(label="image size (px)", options=SIZES, width=100,
                             css_classes=["pe-size"])
        self._fast_sliders()  # (after the camera sliders exist: it styles them too)
        for w in (self.ka, self.kd, self.ks, self.n, self.ambient):
            w.param.watch(self._on_shading, "value")
            w.param.watch(lambda e: self.settled(), "value_throttled")
        self.color.param.watch(self._on_shading, "value")
        for w in (self.azimuth, self.elevation, self.distance, self.fov):
            w.param.watch(self._on_camera, "value_throttled")
        for w in (self.mode, self.specular, self.unlit, self.size, self.scene_select):
            w.param.watch(self._on_option, "value")

        # views
        self.image = ClickImage(css_classes=["pe-final"], margin=(0, 5))
        self.image.param.watch(self._on_click, "clicked")
        self.buffer_select = W.Select(label="buffer", options=["color"], width=110,
                                      css_classes=["pe-buffer-select"])
        self.auto_range = W.Checkbox(label="auto", value=True, css_classes=["pe-auto"],
                                     margin=(30, 5, 5, 5), width=55)
        self.range_lo = W.FloatInput(label="range min", value=0.0, step=0.01, width=82,
                                     css_classes=["pe-range-lo"])
        self.range_hi = W.FloatInput(label="range max", value=1.0, step=0.01, width=82,
                                     css_classes=["pe-range-hi"])
        for w in (self.buffer_select, self.auto_range, self.range_lo, self.range_hi):
            w.param.watch(self._on_buffer_control, "value")
        self.buffer_image = ClickImage(css_classes=["pe-buffer"], margin=(0, 5))
        self.buffer_image.param.watch(self._on_click, "clicked")
        self.buffer_note = pn.pane.HTML("", css_classes=["pe-buffer-note"], width=384,
                                        styles={"font-size": "13px", "color": "#444"})
        self.status = pn.pane.HTML("", css_classes=["pe-status"],
                                   styles={"font-size": "13px", "color": "#444"})
        self.alert = pn.pane.Alert("", alert_type="danger", visible=False,
                                   css_classes=["pe-alert"], sizing_mode="stretch_width")
        self.title = _md("", css_classes=["pe-title"], margin=(0, 10),
                         sizing_mode="stretch_width")
        self.text = _md("", css_classes=["pe-lesson-text"], sizing_mode="stretch_width")
        self.prompts = _md("", css_classes=["pe-prompts"], sizing_mode="stretch_width")
        self.checks_box = pn.Column(css_classes=["pe-checks"], sizing_mode="stretch_width")
        self.inspector = pn.pane.HTML("<i>Click a pixel of either image to see its story.</i>",
                                      css_classes=["pe-inspector"], sizing_mode="stretch_width",
                                      stylesheets=[CSS, SCROLL_X])
        self.timings = pn.pane.HTML("", css_classes=["pe-timings"], sizing_mode="stretch_width",
                                    stylesheets=[CSS, SCROLL_X])
        self.lobe = pn.pane.PNG(None, css_classes=["pe-lobe"], width=LOBE_SIZE[0],
                                height=LOBE_SIZE[1])
        self.show_ref = W.Checkbox(label="render the PyVista reference (30–70 ms per update)",
                                   value=False, css_classes=["pe-show-ref"])
        self.show_ref.param.watch(lambda e: self.update_reference(), "value")
        self.ref_image = ClickImage(css_classes=["pe-ref"], margin=(0, 5))
        self.ref_engine = ClickImage(css_classes=["pe-ref-engine"], margin=(0, 5))
        self.ref_heat = ClickImage(css_classes=["pe-ref-heat"], margin=(0, 5))
        self.ref_metrics = pn.pane.HTML("", css_classes=["pe-ref-metrics"],
                                        sizing_mode="stretch_width")
        # take it home: the pictures exactly as shown, and the pixel story as text
        self.dl_final = self._download("final image", "final", "pe-dl-final")
        self.dl_buffer = self._download("buffer", "buffer", "pe-dl-buffer")
        self.dl_reference = self._download("reference", "reference", "pe-dl-reference")
        self.dl_difference = self._download("difference", "difference",
                                            "pe-dl-difference")
        self.dl_story = pn.widgets.FileDownload(callback=self._story_text, filename="pixel.txt",
                                                label="pixel story (.txt)", embed=False,
                                                disabled=True, width=130,
                                                css_classes=["pe-dl-story"])
        self.extra = pn.Column(sizing_mode="stretch_width", css_classes=["pe-extra"],
                               visible=False)

    def _fast_sliders(self):
        # The shading sliders skip Panel's 50 ms server-side debounce (changes arriving while a
        # render runs are still merged). (``_priority_changes`` and DiscreteSlider's inner
        # ``_slider`` are Panel internals, checked with Panel 1.9; without them the app still
        # works, 50 ms slower.) The DiscreteSlider rebuilds its inner slider when its options
        # change: call again after that.
        for w in (self.ka, self.kd, self.ks, self.ambient, getattr(self.n, "_slider", None)):
            if w is not None:
                w._priority_changes = ["value", "value_throttled"]
        for w in (self.ka, self.kd, self.ks, self.ambient, self.tessellation, self.azimuth,
                  self.elevation, self.distance, self.fov, getattr(self.n, "_slider", None)):
            if w is not None and SLIDER_CSS not in w.stylesheets:
                w.stylesheets = [*w.stylesheets, SLIDER_CSS]

    def _download(self, label, key, css):
        def data(key=key):
            img = self.shown.get(key)
            return io.BytesIO(png_bytes(img) if img is not None else b"")
        return pn.widgets.FileDownload(callback=data, filename=f"{key}.png", label=label,
                                       embed=False, disabled=True, width=110,
                                       description=f"the {label} as shown, as a PNG",
                                       css_classes=[css])

    def _story_text(self):
        if self.story_xy is None or self.state.frame is None:
            return io.BytesIO(b"")
        x, y = self.story_xy
        head = (f"lesson {self.lesson.name if self.lesson else '-'}; settings "
                f"{json.dumps(self.state.params())}\n")
        return io.BytesIO((head + str(self.state.frame.explain(x, y)) + "\n").encode("utf-8"))

    def _build_layout(self):
        controls = [
            self.lesson_select,
            pn.Row(self.scene_select, self.mode),
            self._hinted(self.tessellation),
            pn.Row(self.specular, self.unlit),
            _md("### Material"), self.idle_note, self._hinted(self.ka), self._hinted(self.kd),
            self._hinted(self.ks), self._hinted(self.n), self.color,
            _md("### Light"), self._hinted(self.ambient), self.add_light, self.lights_box,
            _md("### Camera"), self.azimuth, self.elevation, self.distance, self.fov, self.size,
            _md("### Your own mesh"),
            _md("PLY, OBJ, STL or OFF, shown with the lesson's material and lights:",
                margin=(0, 10)),
            self.upload,
        ]
        final = pn.Column(_md("**Final image** (click a pixel)", margin=(22, 10, 11, 10)),
                          self.image, css_classes=["pe-final-col"])
        buffer = pn.Column(pn.Row(self.buffer_select, self.auto_range, self.range_lo,
                                  self.range_hi),
                           self.buffer_image, self.buffer_note, css_classes=["pe-buffer-col"])
        downloads = pn.FlexBox(pn.pane.HTML("download:", margin=(12, 5, 0, 10)),
                               self.dl_final, self.dl_buffer, self.dl_reference,
                               self.dl_difference, self.dl_story, flex_wrap="wrap",
                               css_classes=["pe-downloads"])
        # The picture first: the final image and the chosen buffer side by side (they wrap
        # under each other when the window is too narrow), the lesson text beside them when
        # there is room (1440 px and wider) and right under them otherwise; it collapses.
        self.downloads = downloads
        self.images = pn.Column(pn.FlexBox(final, buffer, flex_wrap="wrap"), self.status,
                                downloads, css_classes=["pe-images"])
        self.lesson_card = pn.Card(self.text, _md("#### Try this"), self.prompts,
                                   _md("#### Check yourself"), self.checks_box,
                                   title="Lesson text", collapsible=True,
                                   css_classes=["pe-lesson"], min_width=250,
                                   sizing_mode="stretch_width",
                                   styles={"flex": "1 1 250px", "max-width": "640px"})
        reference = pn.Column(
            self.show_ref,
            pn.Row(pn.Column("**PyVista / VTK reference**", self.ref_image),
                   pn.Column("**engine, conventions='vtk'**", self.ref_engine),
                   pn.Column("**difference (x8)**", self.ref_heat),
                   scroll=True, sizing_mode="stretch_width", css_classes=["pe-ref-row"]),
            self.ref_metrics, name="Reference", sizing_mode="stretch_width")
        self.tabs = pn.Tabs(
            pn.Column(self.inspector, name="Pixel inspector", sizing_mode="stretch_width"),
            reference,
            pn.Column(self.timings, name="Stage timings", sizing_mode="stretch_width"),
            pn.Column(self.lobe, name="Specular lobe", scroll=True,
                      sizing_mode="stretch_width"),
            dynamic=False, css_classes=["pe-tabs"], sizing_mode="stretch_width")
        self.tabs.param.watch(lambda e: self._on_tab(), "active")
        main = pn.Column(self.alert, pn.Row(self.title, self.reset, sizing_mode="stretch_width"),
                         pn.FlexBox(self.images, self.lesson_card, flex_wrap="wrap",
                                    align_items="flex-start", sizing_mode="stretch_width"),
                         self.extra, self.tabs, sizing_mode="stretch_width")
        self.layout = pn.template.BootstrapTemplate(
            title="Pipeline explorer — lessons", sidebar=controls, main=[main],
            sidebar_width=310)

    # -- messages --------------------------------------------------------------------------------
    def message(self, text: str | None):
        if text:
            log.info("app message: %s", text)
        self.alert.object = html.escape(text or "")
        self.alert.visible = bool(text)

    # -- lessons ---------------------------------------------------------------------------------
    def open_lesson(self, name: str, query: dict | None = None):
        """Open lesson ``name`` with its own settings (``query``: address parameters on top).
        The first frame is rendered from a fresh Scene, so its stage timings are real."""
        if self.syncing:
            return
        try:
            lesson = load_lesson(name)
            state = LessonState.from_lesson(lesson)
            # the lesson's own settings, for the address's diff (never rendered: no new Scene;
            # its own list of lights, because the page replaces the state's entries in place)
            default = replace(state, lights=list(state.lights))
        except (LessonError, ValueError) as exc:
            self.message(f"This lesson cannot be opened: {exc}")
            self.text.object = (f"### Lesson {html.escape(str(name))} could not be loaded\n\n"
                                f"The lesson file has a problem (see the message above). "
                                f"Choose another lesson in the menu.")
            return
        buffer, problems = urlstate.apply_query(state, query) if query else (None, [])
        try:
            frame = state.render()
        except Exception as exc:  # a bad address parameter: fall back to the lesson's own
            problems.append(f"these settings cannot be rendered ({exc})")
            state, buffer = LessonState.from_lesson(lesson), None
            default = replace(state, lights=list(state.lights))
            frame = state.render()
        self.lesson, self.state, self.default_state = lesson, state, default
        self._answers = {}
        self.story_xy = None
        self.shown = {}
        self.message("address: " + "; ".join(problems) + " (ignored)" if problems else None)
        with pn.io.hold():
            self.sync_widgets(buffer)
            self.title.object = f"## {html.escape(lesson.title)}"
            self.text.object = lesson.text
            self.prompts.object = "\n".join(f"- {p}" for p in lesson.prompts) or "-"
            self._build_checks()
            self.inspector.object = "<i>Click a pixel of either image to see its story.</i>"
            for w in (self.dl_story, self.dl_reference, self.dl_difference):
                w.disabled = True  # nothing of this lesson's to download yet
            self.show_ref.value = lesson.reference
            self.ref_stale = True
            self._show_extra()
            self.show(frame)
            self.settled()
            if lesson.lobe:
                self.tabs.active = 3

    def _show_extra(self):
        """The lesson's extra panel (``panel = "<name>"`` in its front matter), if any."""
        name = getattr(self.lesson, "panel", "") or ""
        factory = EXTRA_PANELS.get(name)
        if name and factory is None:
            log.warning("lesson %s asks for panel %r, which is not registered", self.lesson.name,
                        name)
        self.extra.objects = [factory(self)] if factory else []
        self.extra.visible = factory is not None

    def sync_widgets(self, buffer: str | None = None):
        """Set every control from ``self.state`` without triggering renders."""
        st, m = self.state, self.state.material
        self.syncing = True
        try:
            self.lesson_select.value = self.lesson.name
            if st.scene_name not in self.scene_select.options:
                self.scene_select.options = self.scene_select.options + [st.scene_name]
            self.scene_select.value = st.scene_name
            self._sync_tessellation()
            self.mode.value, self.specular.value, self.unlit.value = st.mode, st.specular, st.unlit
            for w, v in ((self.ka, m.ka), (self.kd, m.kd), (self.ks, m.ks),
                         (self.ambient, float(np.mean(st.ambient))),
                         (self.azimuth, round(st.azimuth, 1)),
                         (self.elevation, round(st.elevation, 1)),
                         (self.distance, round(st.distance, 2)), (self.fov, st.fov)):
                _set_slider(w, v)
            self._set_n(float(m.n))
            self.color.value = _hex(m.color)
            if st.size not in self.size.options:
                self.size.options = sorted(set(SIZES) | {st.size})
            self.size.value = st.size
            self._rebuild_lights()
            names = buffer_names_for(st)
            first = [b for b in self.lesson.buffers if b in names] or ["color"]
            self.buffer_select.options = first + [b for b in names if b not in first]
            # the buffer view shows the lesson's first buffer other than the final colour
            self.default_buffer = next((b for b in first if b != "color"), "color")
            self.buffer_select.value = buffer if buffer in names else self.default_buffer
            self.auto_range.value = True
        finally:
            self.syncing = False
        self._update_enabled()

    def _set_n(self, n: float):
        """Show ``n`` on the shininess slider. Its stops are fixed (N_STOPS and every lesson's
        own n), so a lesson switch never changes them; an n from elsewhere (an address) is added
        as a stop, value and options set together so the label never shows a stale stop."""
        if n not in self.n.options:
            self.n.param.update(options=sorted(set(self.n.options) | {n}), value=n)
            self._fast_sliders()
        _set_slider(self.n, n)

    def _sync_tessellation(self):
        st = self.state
        spec = TESSELLATION.get(st.scene_name)
        if spec is None:  # no value shown: there is none in use
            self.tessellation.show_value = False
            self._explain(self.tessellation, "only the catalog's parametric meshes (sphere, "
                          "icosphere, torus) have a tessellation", True)
            return
        lo, hi, default, what = spec
        value = int(st.tessellation) if st.tessellation is not None else default
        self.tessellation.param.update(start=lo, end=max(hi, value), show_value=True)
        _set_slider(self.tessellation, value)
        self._explain(self.tessellation, f"{st.scene_name}: {what}", False)

    def _explain(self, w, text, disabled=None):
        """Set ``w.disabled`` and its tooltip: the widget's own ``description`` where Panel has
        one, else the (i) icon beside it (sliders, checkboxes)."""
        if disabled is not None:
            w.disabled = disabled
        if "description" in w.param:
            w.description = text
        hint = self.hints.get(id(w))
        if hint is not None:
            hint.value = text or ""
            hint.visible = bool(text)

    def _hinted(self, w):
        """``w`` with an (i) tooltip icon beside it (for widgets without ``description``)."""
        hint = pn.widgets.TooltipIcon(value="", visible=False, margin=(22, 0, 0, 0),
                                      css_classes=["pe-hint"])
        self.hints[id(w)] = hint
        return pn.Row(w, hint, margin=0)

    def _update_enabled(self):
        """Disable the controls that have no effect in the current mode, and say why."""
        st = self.state
        unlit_mode = st.mode in UNLIT_MODES
        reason = UNLIT_REASON.format(mode=st.mode, unlit=st.unlit)
        for w, help_text in ((self.ka, "ambient reflectance k_a"),
                             (self.kd, "diffuse reflectance k_d"),
                             (self.ks, "specular reflectance k_s"),
                             (self.n, "shininess n: the exponent of the specular term"),
                             (self.ambient, "ambient light intensity I_a"),
                             (self.specular, "n·h (Blinn-Phong) or v·r (Phong)")):
            self._explain(w, reason if unlit_mode else
                          (help_text if "description" in w.param else None), unlit_mode)
        for card in self.light_cards:
            for w in card.widgets:
                self._explain(w, reason if unlit_mode else None, unlit_mode)
        self._explain(self.add_light, reason if unlit_mode else None, unlit_mode)
        self._explain(self.unlit, "the colour the unlit modes paint" if unlit_mode
                      else LIT_ONLY_UNLIT, not unlit_mode)
        colour_idle = unlit_mode and st.unlit == "face"
        self._explain(self.color, "no effect with unlit colour 'face': every triangle gets its "
                      "own colour" if colour_idle else "the material colour C_d", colour_idle)
        self.idle_note.object = (f"<i>{html.escape(reason)}.</i>" if unlit_mode else "")
        self.idle_note.visible = unlit_mode

    def _rebuild_lights(self):
        self.light_cards = [LightCard(self, i, s) for i, s in enumerate(self.state.lights)]
        self.lights_box.objects = [c.panel for c in self.light_cards]

    def add_new_light(self):
        if len(self.state.lights) >= 8:
            self.message("at most 8 lights")
            return
        self.state.lights.append(LightSpec("directional", (-1.0, -0.5, -1.0), (1, 1, 1), 0.5))
        self.syncing = True
        try:
            self._rebuild_lights()
        finally:
            self.syncing = False
        self._update_enabled()
        self.update()
        self.settled()

    def remove_light(self, index: int):
        if 0 <= index < len(self.state.lights):
            del self.state.lights[index]
            self.syncing = True
            try:
                self._rebuild_lights()
            finally:
                self.syncing = False
            self._update_enabled()
            self.update()
            self.settled()

    def _build_checks(self):
        rows = []
        for i, check in enumerate(self.lesson.checks):
            answer = pn.widgets.TextInput(placeholder="e.g. 0.5, 1/2, 50%",
                                          width=150, css_classes=[f"pe-check-input-{i}"])
            button = pn.widgets.Button(label="Check", color="primary", width=70,
                                       css_classes=[f"pe-check-button-{i}"])
            result = pn.pane.HTML("", css_classes=[f"pe-check-result-{i}"],
                                  sizing_mode="stretch_width")

            def on_check(event, i=i, answer=answer, result=result):
                self.check(i, answer.value, result)
            button.on_click(on_check)
            rows.append(pn.Column(_md(f"**{i + 1}.** {check.question}"
                                                   + (f" ({check.unit.strip()})" if check.unit
                                                      else ""), sizing_mode="stretch_width"),
                                  pn.Row(answer, button), result,
                                  sizing_mode="stretch_width"))
        self.checks_box.objects = rows or [_md("(no check questions)")]

    def check(self, i: int, text: str, result_pane):
        check = self.lesson.checks[i]
        try:
            if i not in self._answers:
                self._answers[i] = checks_mod.compute_answer(self.lesson, check)
            ok, msg = checks_mod.grade(self._answers[i], check, text)
        except Exception as exc:  # a bad probe must not break the page
            log.exception("check failed")
            ok, msg = False, f"The answer could not be computed: {exc}"
        colour = "#1a7f37" if ok else "#b42318"
        result_pane.object = (f"<span class='pe-verdict' data-ok='{int(ok)}' "
                              f"style='color:{colour}'>{html.escape(msg)}</span>")

    # -- callbacks -------------------------------------------------------------------------------
    def _on_shading(self, event):
        """One shading control moved: only its own value changes (the others keep theirs
        exactly; the colour is re-read only when the picker itself changed)."""
        if self.syncing:
            return
        st, m = self.state, self.state.material
        w = event.obj
        if w is self.ka:
            st.material = replace(m, ka=float(self.ka.value))
        elif w is self.kd:
            st.material = replace(m, kd=float(self.kd.value))
        elif w is self.ks:
            st.material = replace(m, ks=float(self.ks.value))
        elif w is self.n:
            st.material = replace(m, n=float(self.n.value))
        elif w is self.color:
            if self.color.value != _hex(m.color):
                st.material = replace(m, color=_rgb(self.color.value))
        elif w is self.ambient:
            a = float(self.ambient.value)
            if a != float(np.mean(st.ambient)):
                st.ambient = (a, a, a)
        self.update(live=True)
        if w is self.color:
            self.settled()

    def _on_camera(self, event):
        if self.syncing:
            return
        st = self.state
        w = event.obj
        if w is self.azimuth:
            st.azimuth = float(self.azimuth.value)
        elif w is self.elevation:
            st.elevation = float(self.elevation.value)
        elif w is self.distance:
            st.distance = float(self.distance.value)
        elif w is self.fov:
            st.fov = float(self.fov.value)
        self.update()
        self.settled()

    def _on_tessellation(self, event):
        if self.syncing or self.tessellation.disabled:
            return
        st = self.state
        old = st.tessellation
        st.tessellation = int(self.tessellation.value)
        try:
            st.scene
        except (LessonError, ValueError) as exc:
            st.tessellation = old
            self.message(f"cannot build that tessellation: {exc}")
            return
        self.update()
        self.settled()

    def _on_option(self, event):
        if self.syncing:
            return
        st = self.state
        old = (st.scene_name, st.mode)
        st.mode, st.specular, st.unlit = self.mode.value, self.specular.value, self.unlit.value
        st.size = int(self.size.value)
        if self.scene_select.value == "upload" and st.upload is None:
            self.syncing = True
            self.scene_select.value = st.scene_name
            self.syncing = False
        elif self.scene_select.value != st.scene_name:
            previous = (st.scene_name, st.tessellation)
            # a tessellation belongs to its scene: a new scene starts at its own default
            st.scene_name, st.tessellation = self.scene_select.value, None
            try:
                st.scene  # builds it; a bad mesh file -> message, keep the previous scene
            except (LessonError, ValueError) as exc:
                st.scene_name, st.tessellation = previous
                self.syncing = True
                self.scene_select.value = previous[0]
                self.syncing = False
                self.message(f"cannot load that scene: {exc}")
                return
        self.syncing = True
        try:
            self._sync_tessellation()
        finally:
            self.syncing = False
        if not self.update():
            return
        if old != (st.scene_name, st.mode):
            self.syncing = True
            names = buffer_names_for(st)
            keep = self.buffer_select.value
            self.buffer_select.options = names
            self.buffer_select.value = keep if keep in names else "color"
            self.syncing = False
            self.update_buffer()
        self._update_enabled()
        self.settled()

    def _on_upload(self, *events):
        if self.syncing:
            return
        if self.upload.value is None:  # Panel's FileInput sends an empty file as None
            if self.upload.filename:
                self.message(f"upload {self.upload.filename!r}: the file is empty")
            return
        try:
            mesh = mesh_from_upload(self.upload.filename or "", self.upload.value)
        except LessonError as exc:
            self.message(str(exc))
            return
        st = self.state
        previous = (st.upload, st.scene_name)
        st.upload, st.scene_name = mesh, "upload"
        try:
            st.scene
        except (LessonError, ValueError) as exc:
            st.upload, st.scene_name = previous
            self.message(f"cannot show that mesh: {exc}")
            return
        self.message(None)
        self.syncing = True
        if "upload" not in self.scene_select.options:
            self.scene_select.options = self.scene_select.options + ["upload"]
        self.scene_select.value = "upload"
        self.syncing = False
        self._on_option(None)

    def _on_buffer_control(self, event):
        if self.syncing:
            return
        if event.obj is self.auto_range:
            self._update_range_boxes(None)
        self.update_buffer()
        self.settled(url_only=True)

    def _on_click(self, event):
        if not event.new or self.state.frame is None:
            return
        x, y = int(event.new[0]), int(event.new[1])
        self.story_xy = (x, y)
        self.update_story()
        self.tabs.active = 0

    def _on_tab(self):
        if self.tabs.active == 1 and self.ref_stale:
            self.update_reference()
        elif self.tabs.active == 3:
            self.update_lobe()

    # -- views -----------------------------------------------------------------------------------
    def update(self, live: bool = False) -> bool:
        """Render and show the final image (+ the buffer view, status, timings)."""
        try:
            frame = self.state.render()
        except Exception as exc:
            log.exception("render failed")
            self.message(f"render failed: {exc}")
            return False
        self.show(frame, live)
        if self.alert.visible and self.alert.object.startswith("render failed"):
            self.message(None)
        return True

    def show(self, frame, live: bool = False):
        """Put ``frame`` (the state's latest) on the page."""
        self.version += 1
        self.ref_stale = True
        with pn.io.hold():
            self._fit_width(frame.width)
            self.shown["final"] = rgb = frame.rgb8()
            self.image.src = data_url(rgb)
            self.image.version = self.version
            self.dl_final.disabled = False
            self.dl_final.filename = f"{self._file_stem()}-final.png"
            if not live or self.buffer_select.value.split("[")[0] in SHADING_BUFFERS:
                self.update_buffer()
            self.status.object = self._status_html(frame, live)
            if not live:
                self.timings.object = timings_html(frame)

    def _fit_width(self, side: int):
        """The image block's width: two images side by side up to 512 px, one above the other
        beyond (so it never needs more than the window), the status and downloads as wide."""
        w = 2 * side + 50 if side <= 512 else side + 30
        if self.images.width != w:
            self.images.width = self.status.width = self.downloads.width = w

    def _file_stem(self) -> str:
        return f"{self.lesson.name if self.lesson else 'explorer'}-{self.state.mode}"

    def settled(self, url_only: bool = False):
        """After a release: the costly views (timings, pixel story, reference, lobe), and the
        page's address."""
        if self.syncing or self.state.frame is None:
            return
        with pn.io.hold():
            if not url_only:
                self.timings.object = timings_html(self.state.frame)
                if self.story_xy is not None:
                    self.update_story()
                if self.tabs.active == 1 or (self.show_ref.value and self.lesson and
                                             self.lesson.reference):
                    self.update_reference()
                if self.tabs.active == 3 or (self.lesson and self.lesson.lobe):
                    self.update_lobe()
            self.sync_url()

    def query(self) -> dict:
        """The address parameters of the current state (see ``urlstate``)."""
        if self.lesson is None or self.default_state is None:
            return {}
        return urlstate.query_from_state(self.lesson.name, self.state, self.default_state,
                                         self.buffer_select.value, self.default_buffer)

    def sync_url(self):
        """Write the state into the browser's address bar (no reload, no new history entry)."""
        loc = pn.state.location if pn.state.curdoc is not None else None
        if loc is None:
            return
        search = "?" + urlencode(self.query())
        if loc.search != search:
            loc.search = search

    def _update_range_boxes(self, used):
        """The range boxes show the range in use; typed ranges only with auto range off."""
        self.syncing = True
        try:
            ranged = used is not None or (self.state.frame is not None and has_range(
                self.state.frame, self.buffer_select.value))
            if not ranged:  # no range in use: the boxes show none
                self.range_lo.value = self.range_hi.value = None
            elif used is not None and (self.auto_range.value or self.range_lo.value is None
                                       or self.range_hi.value is None):
                # 4 significant digits: what fits the box (the note under the picture says
                # the same); unticking "auto" then uses exactly the numbers shown
                self.range_lo.value, self.range_hi.value = (float(f"{used[0]:.4g}"),
                                                            float(f"{used[1]:.4g}"))
            idle = not ranged or self.auto_range.value
            for w in (self.range_lo, self.range_hi):
                self._explain(w, ("this buffer has a fixed colour mapping" if not ranged else
                                 "auto range: the range in use (untick auto range to type "
                                 "your own)" if self.auto_range.value else
                                 "values at or below min map to the darkest colour, at or "
                                 "above max to the brightest"), idle)
            self._explain(self.auto_range, None if ranged else
                          "this buffer has a fixed colour mapping", not ranged)
        finally:
            self.syncing = False

    def update_buffer(self):
        frame = self.state.frame
        if frame is None or self.syncing:
            return
        name = self.buffer_select.value
        vrange = (self.range_lo.value, self.range_hi.value)
        if self.auto_range.value or None in vrange:  # (boxes left empty by a range-less buffer)
            vrange = None
        try:
            img, used = buffer_view(frame, name, vrange)
        except Exception as exc:
            self.buffer_note.object = html.escape(f"cannot show {name}: {exc}")
            return
        self._update_range_boxes(used)
        self.shown["buffer"] = img
        self.buffer_image.src = data_url(img)
        self.buffer_image.version = self.version
        self.dl_buffer.disabled = False
        self.dl_buffer.filename = f"{self._file_stem()}-{name.replace('[', '').replace(']', '')}.png"
        note = BUFFER_NOTES.get(name.split("[")[0], "")
        if used is not None:
            note += f" — range {used[0]:.4g} .. {used[1]:.4g}"
        self.buffer_note.object = html.escape(note)

    def update_story(self):
        x, y = self.story_xy
        frame = self.state.frame
        if not (0 <= x < frame.width and 0 <= y < frame.height):
            self.inspector.object = "<i>That pixel is outside the current image.</i>"
            self.dl_story.disabled = True
            return
        try:
            self.inspector.object = story_html(frame.explain(x, y))
        except Exception as exc:
            log.exception("explain failed")
            self.inspector.object = html.escape(f"cannot explain pixel {x, y}: {exc}")
            return
        self.dl_story.disabled = False
        self.dl_story.filename = f"{self._file_stem()}-pixel-{x}-{y}.txt"

    def update_reference(self):
        if not self.show_ref.value:
            self.ref_metrics.object = ("<i>Tick the box to render the PyVista/VTK reference "
                                       "beside the engine.</i>")
            return
        from explorer.metrics import compare_images, error_heatmap

        try:
            ref, eng = self.state.reference()
        except Exception as exc:
            log.exception("reference failed")
            self.ref_metrics.object = html.escape(f"the reference could not be rendered: {exc}")
            return
        a = eng.rgb8()
        mask_e = eng.face >= 0
        m = compare_images(a, ref.color, mask_a=mask_e, mask_b=ref.coverage)
        heat = error_heatmap(a, ref.color, mask_a=mask_e, mask_b=ref.coverage)
        self.ref_stale = False
        with pn.io.hold():
            self.shown["reference"], self.shown["difference"] = ref.color, heat
            self.ref_image.src = data_url(ref.color)
            self.ref_engine.src = data_url(a)
            self.ref_heat.src = data_url(heat)
            for w in (self.ref_image, self.ref_engine, self.ref_heat):
                w.version = self.version
            stem = self._file_stem()
            for w, key in ((self.dl_reference, "reference"), (self.dl_difference, "difference")):
                w.disabled = False
                w.filename = f"{stem}-{key}.png"
            self.ref_metrics.object = (
                f"<div class='pe-metrics'><b>{html.escape(m.summary())}</b><br>"
                f"reference {ref.ms:.1f} ms — {html.escape(ref.label)}<br>"
                f"The engine side is rendered with conventions='vtk' (VTK's Phong r·v "
                f"specular, two-sided lighting, per-pixel flat, bottom-left tie rule) so that "
                f"the two agree; the main image uses the textbook conventions. Heatmap: black "
                f"= equal, white = 32+ levels, cyan = engine only, magenta = reference only."
                f"</div>")

    def update_lobe(self):
        try:
            self.lobe.object = lobe_png(self.state.material.n, self.state.specular,
                                        width_px=LOBE_SIZE[0], height_px=LOBE_SIZE[1])
        except Exception as exc:  # matplotlib trouble must not break the page
            log.exception("lobe failed")
            self.lobe.object = None
            self.message(f"lobe plot failed: {exc}")

    def _status_html(self, frame, live):
        ran = [r.name for r in frame.stages if r.skipped is None]
        params = json.dumps(self.state.params())
        return (f"<div class='pe-status-line' data-version='{self.version}' "
                f"data-params='{html.escape(params, quote=True)}'>"
                f"render {self.state.render_ms:.1f} ms ({frame.width}x{frame.height}, "
                f"{frame.mode}); stages run: {', '.join(ran)}"
                f"{' — live' if live else ''}</div>")

    def close(self):
        """Session destroyed: drop the frame and scene (VTK windows are shared, see
        ``create_app``)."""
        self.state.frame = None


def buffer_names_for(state: LessonState) -> list[str]:
    frame = state.frame if state.frame is not None else state.render()
    return buffer_names(frame)


#: One line per buffer under its picture (the engine's, so a notebook's caption says the same).
BUFFER_NOTES = NOTES


def timings_html(frame) -> str:
    rows = []
    total = 0.0
    for r in frame.stages:
        total += r.ms if r.skipped is None else 0.0
        counts = ", ".join(f"{k}={v}" for k, v in r.counts.items())
        notes = "<br>".join(html.escape(n) for n in r.notes)
        what = (f"<i>skipped: {html.escape(r.skipped)}</i>" if r.skipped
                else f"{r.ms:.2f} ms")
        rows.append(f"<tr><td>{html.escape(r.name)}</td><td>{what}</td>"
                    f"<td>{html.escape(counts)}</td><td>{notes}</td></tr>")
    return ("<table class='pe-table' style='border-collapse:collapse;font-size:12px'>"
            "<thead><tr><th>stage</th><th>time / skipped</th><th>counts</th><th>notes</th>"
            f"</tr></thead><tbody>{''.join(rows)}</tbody></table>"
            f"<p>total of the stages that ran: {total:.1f} ms</p>")
