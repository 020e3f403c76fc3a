"""The lesson app's sidebar: every control that changes the scene, and how each tells the truth.

``SidebarMixin`` (a part of ``views.LessonApp``) builds the controls (``build_sidebar``), sets
them from the session's ``LessonState`` without triggering renders (``sync_widgets``), disables
the ones that have no effect in the current mode and says why (``update_enabled``), and keeps one
``LightCard`` per light. A light keeps its number (``light 1`` in the sidebar is ``diffuse[1]``
in the buffers and ``light 1`` in the inspector) whether the others are on or off: a light that
is off stays in the engine's scene with intensity 0 (``state.LessonState.scene``).
"""
from __future__ import annotations

import html
from dataclasses import replace

import numpy as np
import panel as pn

from explorer.scenes import SCENES

from .lessons import mesh_files
from .state import UPLOAD_SUFFIXES, LightSpec

#: The shininess slider's stops: n on a log scale (1 .. 1024).
N_STOPS = sorted({round(float(v), 1) if v < 10 else float(round(v)) for v in
                  np.logspace(0, np.log10(1024), 31)} | {32.0, 64.0, 128.0, 8.0, 16.0, 4.0, 2.0})
SIZES = [128, 192, 256, 384, 512, 768]
UNLIT_MODES = ("minimal", "zbuffer")
MODES = ["minimal", "zbuffer", "flat", "gouraud", "phong"]
#: Why a control is disabled, by cause (shown as the control's tooltip).
UNLIT_REASON = ("no effect in {mode} mode: the unlit modes paint the {unlit} colour without any "
                "lighting (choose flat, gouraud or phong to use it)")
LIT_ONLY_UNLIT = "only used by the unlit modes (minimal, zbuffer)"
#: Tessellation range and default of the catalog's parametric meshes.
TESSELLATION = {"sphere": (4, 64, 32, "latitude bands (about 4 t² triangles)"),
                "icosphere": (0, 5, 3, "subdivisions of the icosahedron (20 · 4^t triangles)"),
                "torus": (8, 96, 48, "segments around the ring")}
#: Sliders: the bar keeps its colour when a slider is enabled again (Bokeh's slider falls back to
#: its own teal after a disabled spell, so a lesson opened after an unlit one looked different).
SLIDER_CSS = ".noUi-target:not([disabled]) .noUi-connect { background-color: #e6e6e6; }"
#: Headings and text sizes of the page's Markdown, stated here so that the page looks the same
#: whichever design the components are rendered with.
MARKDOWN_CSS = """
h1, h2 { font-size: 1.35rem; font-weight: 600; margin: 0.3em 0; }
h3 { font-size: 1.1rem; font-weight: 600; margin: 0.6em 0 0.2em; }
h4 { font-size: 1rem; font-weight: 600; margin: 0.8em 0 0.2em; }
p, li { font-size: 0.9rem; line-height: 1.4; }
"""


def md(text: str = "", **kw):
    """A Markdown pane with the page's own heading sizes (MARKDOWN_CSS)."""
    return pn.pane.Markdown(text, stylesheets=[MARKDOWN_CSS], **kw)


def hex_color(rgb) -> str:
    return "#" + "".join(f"{int(round(255 * min(max(c, 0), 1))):02x}" for c in rgb)


def rgb_color(hexstr: str) -> tuple:
    h = hexstr.lstrip("#")
    return tuple(int(h[i:i + 2], 16) / 255 for i in (0, 2, 4))


def vec_text(v) -> str:
    return ", ".join(f"{c:g}" for c in v)


def parse_vec(text: str) -> tuple:
    parts = [p for p in text.replace(";", ",").replace(" ", ",").split(",") if p]
    try:
        v = tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f"{text!r}: type three numbers, e.g. 1, -1, -1") from None
    if len(v) != 3 or not all(np.isfinite(v)):
        raise ValueError(f"{text!r}: type three finite numbers, e.g. 1, -1, -1")
    return v


def set_slider(w, value):
    """Set a slider's ``value`` and ``value_throttled`` (Panel only fires ``value_throttled``
    watchers on a change: a stale one would swallow the user's first release at that value)."""
    import param

    w.value = value
    if "value_throttled" in w.param:
        with param.edit_constant(w):
            w.value_throttled = value


def switched_type(spec: LightSpec, new_type: str, target=(0.0, 0.0, 0.0)) -> tuple:
    """The vector a light keeps when its type changes, so that it still shines from the same
    side: a point light at P becomes a directional light travelling from P towards the camera's
    target (direction target − P); a directional light travelling along d becomes a point light
    at target − d (where it came from)."""
    v = np.asarray(spec.vector, dtype=float)
    t = np.asarray(target, dtype=float)
    if spec.type == new_type:
        return tuple(spec.vector)
    out = t - v
    if not np.any(out):      # a point light at the target itself: shine along the view axis
        out = np.array([0.0, 0.0, -1.0])
    return tuple(float(round(c, 6)) for c in out)


class LightCard:
    """The widgets of one light (type, direction/position, colour, intensity, on/off, remove)."""

    def __init__(self, app, index: int, spec: LightSpec):
        self.app, self.index = app, index
        self.type = pn.widgets.Select(label="type", options=["directional", "point"],
                                      value=spec.type, width=110, css_classes=["pe-light-type"])
        self.vector = pn.widgets.TextInput(
            label="direction of travel" if spec.type == "directional" else "position (world)",
            value=vec_text(spec.vector), width=170, css_classes=["pe-light-vector"])
        self.color = pn.widgets.ColorPicker(label="colour", value=hex_color(spec.color), width=60)
        self.intensity = pn.widgets.FloatSlider(label="intensity", start=0, end=3, step=0.05,
                                                value=spec.intensity, width=250,
                                                css_classes=["pe-light-intensity"],
                                                stylesheets=[SLIDER_CSS])
        self.on = pn.widgets.Checkbox(label="on", value=spec.on, css_classes=["pe-light-on"],
                                      margin=(30, 5, 5, 10))
        self.remove = pn.widgets.Button(label="remove", color="light", width=70,
                                        css_classes=["pe-light-remove"], margin=(24, 5, 5, 5))
        self.type.param.watch(self._on_type, "value")
        self.vector.param.watch(lambda e: self.changed(), "value")
        self.color.param.watch(lambda e: self.changed(), "value")
        self.on.param.watch(lambda e: self.changed(), "value")
        self.intensity.param.watch(lambda e: self.changed(live=True), "value")
        self.intensity.param.watch(lambda e: self.app.settled(), "value_throttled")
        self.remove.on_click(lambda e: self.app.remove_light(self.index))
        self.widgets = (self.type, self.vector, self.color, self.intensity, self.on)
        self.panel = pn.Column(md(f"**light {index}**", margin=(4, 10, 0, 10),
                                  css_classes=["pe-light-title"]),
                               pn.Row(self.type, self.on, self.remove),
                               pn.Row(self.vector, self.color), self.intensity,
                               margin=(2, 2), css_classes=["pe-light-card"],
                               styles={"border": "1px solid #ddd", "border-radius": "4px"})

    def _on_type(self, event):
        """A new type keeps the side the light shines from (``switched_type``)."""
        if self.app.syncing:
            return
        old = self.app.state.lights[self.index]
        vec = switched_type(old, event.new, self.app.state.target)
        self.app.syncing = True
        try:
            self.vector.value = vec_text(vec)
        finally:
            self.app.syncing = False
        self.changed()

    def changed(self, live=False):
        if self.app.syncing:
            return
        old = self.app.state.lights[self.index]
        try:
            vec = parse_vec(self.vector.value)
            # the colour keeps its exact value unless the picker shows a different one
            color = old.color if self.color.value == hex_color(old.color) else \
                rgb_color(self.color.value)
            spec = LightSpec(self.type.value, vec, color, self.intensity.value, self.on.value)
            spec.light()  # validates (zero direction etc.)
        except ValueError as exc:
            self.app.message(f"light {self.index}: {exc}")
            return
        self.vector.label = ("direction of travel" if spec.type == "directional"
                             else "position (world)")
        self.app.state.lights[self.index] = spec
        self.app.update(live=live)
        if not live:
            self.app.settled()


class SidebarMixin:
    """The sidebar's controls of ``views.LessonApp`` (see the module docstring)."""

    def build_sidebar(self, n_stops):
        W = pn.widgets
        self.scene_select = W.Select(label="Scene", options=list(SCENES) + [
            f"mesh:{m}" for m in mesh_files()], width=140, css_classes=["pe-scene"])
        self.tessellation = W.IntSlider(label="tessellation", start=4, end=64, value=32,
                                        width=260, css_classes=["pe-tessellation"])
        self.upload = W.FileInput(accept=",".join(UPLOAD_SUFFIXES), multiple=False,
                                  css_classes=["pe-upload"], width=280)
        self.mode = W.Select(label="Mode", options=MODES, width=100, css_classes=["pe-mode"])
        self.specular = W.Select(label="Specular model", options={"Blinn-Phong (n·h)": "blinn",
                                                                  "Phong (v·r)": "phong"},
                                 width=140, css_classes=["pe-specular"])
        self.unlit = W.Select(label="Unlit colour", options=["material", "face"], width=100,
                              css_classes=["pe-unlit"])
        slider = dict(start=0.0, end=1.0, step=0.01, width=260)
        self.ka = W.FloatSlider(label="k_a (ambient)", css_classes=["pe-ka"], **slider)
        self.kd = W.FloatSlider(label="k_d (diffuse)", css_classes=["pe-kd"], **slider)
        self.ks = W.FloatSlider(label="k_s (specular)", css_classes=["pe-ks"], **slider)
        self.n = W.DiscreteSlider(label="n (shininess, log scale)", options=n_stops, value=32.0,
                                  width=260, css_classes=["pe-n"])
        self.color = W.ColorPicker(label="material colour C", value="#d98c4d", width=120,
                                   css_classes=["pe-color"])
        self.ambient = W.FloatSlider(label="I_a (ambient light)", css_classes=["pe-ambient"],
                                     **slider)
        self.add_light = W.Button(label="add light", color="primary", width=100,
                                  css_classes=["pe-add-light"])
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
        self.fast_sliders()  # (after the camera sliders exist: it styles them too)
        self._watch_sidebar()

    def _watch_sidebar(self):
        self.tessellation.param.watch(self.on_tessellation, "value_throttled")
        self.upload.param.watch(self.on_upload, ["value", "filename"])
        self.add_light.on_click(lambda e: self.add_new_light())
        for w in (self.ka, self.kd, self.ks, self.n, self.ambient):
            w.param.watch(self.on_shading, "value")
            w.param.watch(lambda e: self.settled(), "value_throttled")
        self.color.param.watch(self.on_shading, "value")
        for w in (self.azimuth, self.elevation, self.distance, self.fov):
            w.param.watch(self.on_camera, "value_throttled")
        for w in (self.mode, self.specular, self.unlit, self.size, self.scene_select):
            w.param.watch(self.on_option, "value")

    def sidebar(self) -> list:
        """The sidebar's contents, top to bottom."""
        return [
            self.lesson_select,
            pn.Row(self.scene_select, self.mode),
            self.hinted(self.tessellation),
            pn.Row(self.specular, self.unlit),
            md("### Material"), self.idle_note, self.hinted(self.ka), self.hinted(self.kd),
            self.hinted(self.ks), self.hinted(self.n), self.color,
            md("### Light"), self.hinted(self.ambient), self.add_light, self.lights_box,
            md("### Camera"), self.azimuth, self.elevation, self.distance, self.fov, self.size,
            md("### Your own mesh"),
            md("PLY, OBJ, STL or OFF, shown with the lesson's material and lights:",
               margin=(0, 10)),
            self.upload,
        ]

    def fast_sliders(self):
        # The shading sliders skip Panel's 50 ms server-side debounce (changes arriving while a
        # render runs are still merged) and its "busy" bookkeeping (the page shows no busy
        # indicator: a press costs the server ~5 ms less). (``_priority_changes``,
        # ``_busy__ignore`` and DiscreteSlider's inner ``_slider`` are Panel internals, checked
        # with Panel 1.9; without them the app still works, slower.) The DiscreteSlider
        # rebuilds its inner slider when its options change: call again after that.
        inner = getattr(self.n, "_slider", None)
        for w in (self.ka, self.kd, self.ks, self.ambient, inner):
            if w is not None:
                w._priority_changes = ["value", "value_throttled"]
        for w in (self.ka, self.kd, self.ks, self.ambient, self.tessellation, self.azimuth,
                  self.elevation, self.distance, self.fov, inner):
            if w is not None:
                w._busy__ignore = ["value", "value_throttled"]
                if SLIDER_CSS not in w.stylesheets:
                    w.stylesheets = [*w.stylesheets, SLIDER_CSS]

    # -- from the state to the controls ------------------------------------------------------
    def sync_widgets(self, buffer: str | None = None):
        """Set every control from ``self.state`` without triggering renders."""
        st, m = self.state, self.state.material
        self.syncing = True
        try:
            self.lesson_select.value = self.lesson.name
            if st.scene_name not in self.scene_select.options:
                self.scene_select.options = self.scene_select.options + [st.scene_name]
            self.scene_select.value = st.scene_name
            self.sync_tessellation()
            self.mode.value, self.specular.value, self.unlit.value = st.mode, st.specular, st.unlit
            for w, v in ((self.ka, m.ka), (self.kd, m.kd), (self.ks, m.ks),
                         (self.ambient, float(np.mean(st.ambient))),
                         (self.azimuth, round(st.azimuth, 1)),
                         (self.elevation, round(st.elevation, 1)),
                         (self.distance, round(st.distance, 2)), (self.fov, st.fov)):
                set_slider(w, v)
            self.set_n(float(m.n))
            self.color.value = hex_color(m.color)
            if st.size not in self.size.options:
                self.size.options = sorted(set(SIZES) | {st.size})
            self.size.value = st.size
            self.rebuild_lights()
            self.sync_buffer_options(buffer, first=self.lesson.buffers)
        finally:
            self.syncing = False
        self.update_enabled()

    def set_n(self, n: float):
        """Show ``n`` on the shininess slider. Its stops are fixed (N_STOPS and every lesson's
        own n), so a lesson switch never changes them; an n from elsewhere (an address) is added
        as a stop, value and options set together so the label never shows a stale stop."""
        if n not in self.n.options:
            self.n.param.update(options=sorted(set(self.n.options) | {n}), value=n)
            self.fast_sliders()
        set_slider(self.n, n)

    def sync_tessellation(self):
        st = self.state
        spec = TESSELLATION.get(st.scene_name)
        if spec is None:  # no value shown: there is none in use
            self.tessellation.show_value = False
            self.explain(self.tessellation, "only the catalog's parametric meshes (sphere, "
                         "icosphere, torus) have a tessellation", True)
            return
        lo, hi, default, what = spec
        value = int(st.tessellation) if st.tessellation is not None else default
        self.tessellation.param.update(start=lo, end=max(hi, value), show_value=True)
        set_slider(self.tessellation, value)
        self.explain(self.tessellation, f"{st.scene_name}: {what}", False)

    def explain(self, w, text, disabled=None):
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

    def hinted(self, w):
        """``w`` with an (i) tooltip icon beside it (for widgets without ``description``)."""
        hint = pn.widgets.TooltipIcon(value="", visible=False, margin=(22, 0, 0, 0),
                                      css_classes=["pe-hint"])
        self.hints[id(w)] = hint
        return pn.Row(w, hint, margin=0)

    def update_enabled(self):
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
            self.explain(w, reason if unlit_mode else
                         (help_text if "description" in w.param else None), unlit_mode)
        for card in self.light_cards:
            for w in card.widgets:
                self.explain(w, reason if unlit_mode else None, unlit_mode)
        self.explain(self.add_light, reason if unlit_mode else None, unlit_mode)
        self.explain(self.unlit, "the colour the unlit modes paint" if unlit_mode
                     else LIT_ONLY_UNLIT, not unlit_mode)
        colour_idle = unlit_mode and st.unlit == "face"
        self.explain(self.color, "no effect with unlit colour 'face': every triangle gets its "
                     "own colour" if colour_idle else "the material colour C", colour_idle)
        self.idle_note.object = (f"<i>{html.escape(reason)}.</i>" if unlit_mode else "")
        self.idle_note.visible = unlit_mode

    # -- lights --------------------------------------------------------------------------------
    def rebuild_lights(self):
        self.light_cards = [LightCard(self, i, s) for i, s in enumerate(self.state.lights)]
        self.lights_box.objects = [c.panel for c in self.light_cards]

    def add_new_light(self):
        if len(self.state.lights) >= 8:
            self.message("at most 8 lights")
            return
        self.state.lights.append(LightSpec("directional", (-1.0, -0.5, -1.0), (1, 1, 1), 0.5))
        self._lights_changed()

    def remove_light(self, index: int):
        if 0 <= index < len(self.state.lights):
            del self.state.lights[index]
            self._lights_changed()

    def _lights_changed(self):
        self.syncing = True
        try:
            self.rebuild_lights()
        finally:
            self.syncing = False
        self.update_enabled()
        if self.update():
            self.refresh_buffer_options()
        self.settled()

    # -- callbacks -----------------------------------------------------------------------------
    def on_shading(self, event):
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
            if self.color.value != hex_color(m.color):
                st.material = replace(m, color=rgb_color(self.color.value))
        elif w is self.ambient:
            a = float(self.ambient.value)
            if a != float(np.mean(st.ambient)):
                st.ambient = (a, a, a)
        self.update(live=True)
        if w is self.color:
            self.settled()

    def on_camera(self, event):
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
