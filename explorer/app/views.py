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
"""
from __future__ import annotations

import html
import json
import logging
from dataclasses import replace

import numpy as np
import panel as pn

from explorer.scenes import SCENES
from explorer.visualize import buffer_image, buffer_names

from . import checks as checks_mod
from .inspector import story_html
from .lessons import LessonError, lesson_names, load_lesson, mesh_files
from .lobe import lobe_png
from .state import UPLOAD_SUFFIXES, LessonState, LightSpec, mesh_from_upload
from .widgets import ClickImage, data_url

log = logging.getLogger("explorer.app")

#: The shininess slider's stops: n on a log scale (1 .. 1024).
N_STOPS = sorted({round(float(v), 1) if v < 10 else float(round(v)) for v in
                  np.logspace(0, np.log10(1024), 31)} | {32.0, 64.0, 128.0, 8.0, 16.0, 4.0, 2.0})
SIZES = [128, 192, 256, 384, 512, 768]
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
                                                css_classes=["pe-light-intensity"])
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
        self.panel = pn.Card(pn.Row(self.type, self.on, self.remove),
                             pn.Row(self.vector, self.color),
                             self.intensity,
                             title=f"light {index}", collapsible=False, margin=(2, 2),
                             css_classes=["pe-light-card"])

    def changed(self, live=False):
        if self.app.syncing:
            return
        try:
            vec = _parse_vec(self.vector.value)
            spec = LightSpec(self.type.value, vec, _rgb(self.color.value), self.intensity.value,
                             self.on.value)
            spec.light()  # validates (zero direction etc.)
        except ValueError as exc:
            self.app.message(f"light {self.index}: {exc}")
            return
        self.vector.label = ("direction of travel" if spec.type == "directional"
                             else "position (world)")
        self.app.state.lights[self.index] = spec
        self.app.update(live=live)


class LessonApp:
    """One session's app. ``layout`` is the servable object."""

    def __init__(self, lesson_name: str | None = None):
        self.syncing = False
        self.version = 0
        self.lesson = None
        self.state = LessonState()
        self.story_xy = None
        self.ref_stale = True
        self._answers = {}
        names = lesson_names()
        self._build_widgets(names)
        self._build_layout()
        first = lesson_name if lesson_name in names else (names[0] if names else None)
        if first is None:
            self.message("no lesson files found in lessons/")
        else:
            self.open_lesson(first)
        if lesson_name and lesson_name not in names:
            self.message(f"no lesson {lesson_name!r}; opened {first!r} instead")

    # -- widgets -------------------------------------------------------------------------------
    def _build_widgets(self, names):
        W = pn.widgets
        self.lesson_select = W.Select(label="Lesson", options=names, width=300,
                                      css_classes=["pe-lesson-select"])
        self.lesson_select.param.watch(lambda e: self.open_lesson(e.new), "value")
        self.scene_select = W.Select(label="Scene", options=list(SCENES) + [
            f"mesh:{m}" for m in mesh_files()], width=140, css_classes=["pe-scene"])
        self.upload = W.FileInput(accept=",".join(UPLOAD_SUFFIXES), multiple=False,
                                  css_classes=["pe-upload"], width=300)
        self.upload.param.watch(self._on_upload, "value")
        self.mode = W.Select(label="Mode", options=["minimal", "zbuffer", "flat", "gouraud",
                                                    "phong"], width=100, css_classes=["pe-mode"])
        self.specular = W.Select(label="Specular model", options={"Blinn-Phong (n·h)": "blinn",
                                                                  "Phong (v·r)": "phong"},
                                 width=140, css_classes=["pe-specular"])
        self.unlit = W.Select(label="Unlit colour", options=["material", "face"], width=100)
        slider = dict(start=0.0, end=1.0, step=0.01, width=260)
        self.ka = W.FloatSlider(label="k_a (ambient)", css_classes=["pe-ka"], **slider)
        self.kd = W.FloatSlider(label="k_d (diffuse)", css_classes=["pe-kd"], **slider)
        self.ks = W.FloatSlider(label="k_s (specular)", css_classes=["pe-ks"], **slider)
        self.n = W.DiscreteSlider(label="n (shininess, log scale)", options=N_STOPS, value=32.0,
                                  width=260, css_classes=["pe-n"])
        self.color = W.ColorPicker(label="material colour C_d", value="#d98c4d", width=120)
        self.ambient = W.FloatSlider(label="I_a (ambient light)", css_classes=["pe-ambient"],
                                     **slider)
        self.add_light = W.Button(label="add light", color="primary", width=100,
                                  css_classes=["pe-add-light"])
        self.add_light.on_click(lambda e: self.add_new_light())
        self.lights_box = pn.Column(sizing_mode="stretch_width")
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
        # shading-only: live; geometry: on release. The shading sliders skip Panel's 50 ms
        # server-side debounce (changes arriving while a render runs are still merged).
        # (``_priority_changes`` and DiscreteSlider's inner ``_slider`` are Panel internals,
        # checked with Panel 1.9; without them the app still works, 50 ms slower.)
        for w in (self.ka, self.kd, self.ks, self.ambient, getattr(self.n, "_slider", None)):
            if w is not None:
                w._priority_changes = ["value", "value_throttled"]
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
        self.buffer_select = W.Select(label="buffer", options=["color"], width=130,
                                      css_classes=["pe-buffer-select"])
        self.auto_range = W.Checkbox(label="auto range", value=True)
        self.range_lo = W.FloatInput(label="range min", value=0.0, step=0.01, width=80)
        self.range_hi = W.FloatInput(label="range max", value=1.0, step=0.01, width=80)
        for w in (self.buffer_select, self.auto_range, self.range_lo, self.range_hi):
            w.param.watch(lambda e: self.update_buffer(), "value")
        self.buffer_image = ClickImage(css_classes=["pe-buffer"], margin=(0, 5))
        self.buffer_image.param.watch(self._on_click, "clicked")
        self.buffer_note = pn.pane.HTML("", css_classes=["pe-buffer-note"])
        self.status = pn.pane.HTML("", css_classes=["pe-status"], sizing_mode="stretch_width")
        self.alert = pn.pane.Alert("", alert_type="danger", visible=False,
                                   css_classes=["pe-alert"], sizing_mode="stretch_width")
        self.text = pn.pane.Markdown("", css_classes=["pe-lesson-text"], width=420)
        self.prompts = pn.pane.Markdown("", css_classes=["pe-prompts"], width=420)
        self.checks_box = pn.Column(css_classes=["pe-checks"], width=420)
        self.inspector = pn.pane.HTML("<i>Click a pixel of either image to see its story.</i>",
                                      css_classes=["pe-inspector"], sizing_mode="stretch_width")
        self.timings = pn.pane.HTML("", css_classes=["pe-timings"])
        self.lobe = pn.pane.PNG(None, css_classes=["pe-lobe"], width=760)
        self.show_ref = W.Checkbox(label="render the PyVista reference (30–70 ms per update)",
                                   value=False, css_classes=["pe-show-ref"])
        self.show_ref.param.watch(lambda e: self.update_reference(), "value")
        self.ref_image = ClickImage(css_classes=["pe-ref"], margin=(0, 5))
        self.ref_engine = ClickImage(css_classes=["pe-ref-engine"], margin=(0, 5))
        self.ref_heat = ClickImage(css_classes=["pe-ref-heat"], margin=(0, 5))
        self.ref_metrics = pn.pane.HTML("", css_classes=["pe-ref-metrics"],
                                        sizing_mode="stretch_width")

    def _build_layout(self):
        controls = [
            self.lesson_select,
            pn.Row(self.scene_select, self.mode),
            pn.pane.Markdown("or load your own mesh (PLY, OBJ, STL, OFF):", margin=(0, 10)),
            self.upload,
            pn.Row(self.specular, self.unlit),
            "### Material", self.ka, self.kd, self.ks, self.n, self.color,
            "### Light", self.ambient, self.add_light, self.lights_box,
            "### Camera", self.azimuth, self.elevation, self.distance, self.fov, self.size,
        ]
        lesson_col = pn.Column(self.text, "#### Try this", self.prompts,
                               "#### Check yourself", self.checks_box, width=440)
        # FlexBoxes wrap on narrow screens (a laptop or a projector) instead of clipping.
        images = pn.Column(
            pn.FlexBox(pn.Column("**Final image** (click a pixel)", self.image),
                       pn.Column(pn.Row(self.buffer_select, self.range_lo, self.range_hi),
                                 self.auto_range, self.buffer_image, self.buffer_note),
                       flex_wrap="wrap"),
            self.status)
        reference = pn.Column(
            self.show_ref,
            pn.Row(pn.Column("**PyVista / VTK reference**", self.ref_image),
                   pn.Column("**engine, conventions='vtk'**", self.ref_engine),
                   pn.Column("**difference (x8)**", self.ref_heat)),
            self.ref_metrics, name="Reference")
        self.tabs = pn.Tabs(
            pn.Column(self.inspector, name="Pixel inspector"),
            reference,
            pn.Column(self.timings, name="Stage timings"),
            pn.Column(self.lobe, name="Specular lobe"),
            dynamic=False, css_classes=["pe-tabs"], sizing_mode="stretch_width")
        self.tabs.param.watch(lambda e: self._on_tab(), "active")
        # lessons with ``shader_editor = true`` fill this (explorer/app/shader_lesson.py)
        self.shader_box = pn.Column(visible=False, sizing_mode="stretch_width")
        self.shader_editor = None
        main = pn.Column(self.alert, pn.FlexBox(lesson_col, images, flex_wrap="wrap"),
                         self.shader_box, self.tabs, sizing_mode="stretch_width")
        self.layout = pn.template.BootstrapTemplate(
            title="Pipeline explorer — lessons", sidebar=controls, main=[main],
            sidebar_width=330)

    # -- messages --------------------------------------------------------------------------------
    def message(self, text: str | None):
        if text:
            log.info("app message: %s", text)
        self.alert.object = html.escape(text or "")
        self.alert.visible = bool(text)

    # -- lessons ---------------------------------------------------------------------------------
    def open_lesson(self, name: str):
        if self.syncing:
            return
        try:
            lesson = load_lesson(name)
            state = LessonState.from_lesson(lesson)
        except (LessonError, ValueError) as exc:
            self.message(f"This lesson cannot be opened: {exc}")
            self.text.object = (f"### Lesson {html.escape(str(name))} could not be loaded\n\n"
                                f"The lesson file has a problem (see the message above). "
                                f"Choose another lesson in the menu.")
            return
        self.lesson, self.state = lesson, state
        self._open_shader_editor(lesson)
        self._answers = {}
        self.story_xy = None
        self.message(None)
        with pn.io.hold():
            self.sync_widgets()
            self.text.object = f"# {lesson.title}\n\n{lesson.text}"
            self.prompts.object = "\n".join(f"- {p}" for p in lesson.prompts) or "-"
            self._build_checks()
            self.inspector.object = "<i>Click a pixel of either image to see its story.</i>"
            self.show_ref.value = lesson.reference
            self.update()
            self.settled()
            if lesson.lobe:
                self.tabs.active = 3

    def _open_shader_editor(self, lesson):
        """The shader editor of lesson 14 (``shader_editor = true``): a component of its own,
        told about every update (``update`` calls its ``refresh``)."""
        if self.shader_editor is not None:
            self.shader_editor.close()
            self.shader_editor = None
        if lesson.shader_editor:
            from .shader_lesson import ShaderEditor

            self.shader_editor = ShaderEditor(
                self.state, set_mode=lambda mode: setattr(self.mode, "value", mode))
        self.shader_box.objects = [self.shader_editor.panel] if self.shader_editor else []
        self.shader_box.visible = self.shader_editor is not None

    def sync_widgets(self):
        """Set every control from ``self.state`` without triggering renders."""
        st, m = self.state, self.state.material
        self.syncing = True
        try:
            self.lesson_select.value = self.lesson.name
            if st.scene_name not in self.scene_select.options:
                self.scene_select.options = self.scene_select.options + [st.scene_name]
            self.scene_select.value = st.scene_name
            self.mode.value, self.specular.value, self.unlit.value = st.mode, st.specular, st.unlit
            self.ka.value, self.kd.value, self.ks.value = m.ka, m.kd, m.ks
            stops = sorted(set(N_STOPS) | {float(m.n)})  # the lesson's own n is a stop
            if stops != list(self.n.options):
                self.n.options = stops
            self.n.value = float(m.n)
            self.color.value = _hex(m.color)
            self.ambient.value = float(np.mean(st.ambient))
            self.azimuth.value = round(st.azimuth)
            self.elevation.value = round(st.elevation)
            self.distance.value = round(st.distance, 1)
            self.fov.value = st.fov
            if st.size not in self.size.options:
                self.size.options = sorted(set(SIZES) | {st.size})
            self.size.value = st.size
            self._rebuild_lights()
            names = buffer_names_for(st)
            first = [b for b in self.lesson.buffers if b in names] or ["color"]
            self.buffer_select.options = first + [b for b in names if b not in first]
            # the buffer view shows the lesson's first buffer other than the final colour
            self.buffer_select.value = next((b for b in first if b != "color"), "color")
            self.auto_range.value = True
        finally:
            self.syncing = False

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
            self.update()
            self.settled()

    def _build_checks(self):
        rows = []
        for i, check in enumerate(self.lesson.checks):
            answer = pn.widgets.TextInput(placeholder="your answer (e.g. 0.5, 1/2, 50%)",
                                          width=220, css_classes=[f"pe-check-input-{i}"])
            button = pn.widgets.Button(label="Check", color="primary", width=70,
                                       css_classes=[f"pe-check-button-{i}"])
            result = pn.pane.HTML("", css_classes=[f"pe-check-result-{i}"])

            def on_check(event, i=i, answer=answer, result=result):
                self.check(i, answer.value, result)
            button.on_click(on_check)
            rows.append(pn.Column(pn.pane.Markdown(f"**{i + 1}.** {check.question}"
                                                   + (f" ({check.unit.strip()})" if check.unit
                                                      else "")),
                                  pn.Row(answer, button), result))
        self.checks_box.objects = rows or [pn.pane.Markdown("(no check questions)")]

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
        if self.syncing:
            return
        m = self.state.material
        self.state.material = replace(m, ka=self.ka.value, kd=self.kd.value, ks=self.ks.value,
                                      n=float(self.n.value), color=_rgb(self.color.value))
        a = float(self.ambient.value)
        self.state.ambient = (a, a, a)
        self.update(live=True)
        if event.obj is self.color:
            self.settled()

    def _on_camera(self, event):
        if self.syncing:
            return
        st = self.state
        st.azimuth, st.elevation = self.azimuth.value, self.elevation.value
        st.distance, st.fov = self.distance.value, self.fov.value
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
            previous = st.scene_name
            st.scene_name = self.scene_select.value
            try:
                st.scene  # builds it; a bad mesh file -> message, keep the previous scene
            except (LessonError, ValueError) as exc:
                st.scene_name = previous
                self.syncing = True
                self.scene_select.value = previous
                self.syncing = False
                self.message(f"cannot load that scene: {exc}")
                return
        if old != (st.scene_name, st.mode):
            self.syncing = True
            names = buffer_names_for(st)
            keep = self.buffer_select.value
            self.buffer_select.options = names
            self.buffer_select.value = keep if keep in names else "color"
            self.syncing = False
        self.update()
        self.settled()

    def _on_upload(self, event):
        if self.syncing or not self.upload.value:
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
    def update(self, live: bool = False):
        """Render and show the final image (+ the buffer view, status, timings)."""
        try:
            frame = self.state.render()
        except Exception as exc:
            log.exception("render failed")
            self.message(f"render failed: {exc}")
            return
        self.version += 1
        self.ref_stale = True
        if self.shader_editor is not None:  # first: its render runs while this one is sent
            self.shader_editor.refresh(live)
        with pn.io.hold():
            self.image.src = data_url(frame.rgb8())
            self.image.version = self.version
            if not live or self.buffer_select.value.split("[")[0] in SHADING_BUFFERS:
                self.update_buffer()
            self.status.object = self._status_html(frame, live)
            if not live:
                self.timings.object = timings_html(frame)
        if self.alert.visible and self.alert.object.startswith("render failed"):
            self.message(None)

    def settled(self):
        """After a release: the costly views (timings, pixel story, reference, lobe)."""
        if self.syncing or self.state.frame is None:
            return
        with pn.io.hold():
            self.timings.object = timings_html(self.state.frame)
            if self.story_xy is not None:
                self.update_story()
            if self.tabs.active == 1 or (self.show_ref.value and self.lesson and
                                         self.lesson.reference):
                self.update_reference()
            if self.tabs.active == 3 or (self.lesson and self.lesson.lobe):
                self.update_lobe()

    def update_buffer(self):
        frame = self.state.frame
        if frame is None or self.syncing:
            return
        name = self.buffer_select.value
        vrange = None if self.auto_range.value else (self.range_lo.value, self.range_hi.value)
        try:
            img = buffer_image(frame, name, vrange)
        except Exception as exc:
            self.buffer_note.object = html.escape(f"cannot show {name}: {exc}")
            return
        self.buffer_image.src = data_url(img)
        self.buffer_image.version = self.version
        self.buffer_note.object = BUFFER_NOTES.get(name.split("[")[0], "")

    def update_story(self):
        x, y = self.story_xy
        frame = self.state.frame
        if not (0 <= x < frame.width and 0 <= y < frame.height):
            self.inspector.object = "<i>That pixel is outside the current image.</i>"
            return
        try:
            self.inspector.object = story_html(frame.explain(x, y))
        except Exception as exc:
            log.exception("explain failed")
            self.inspector.object = html.escape(f"cannot explain pixel {x, y}: {exc}")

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
            self.ref_image.src = data_url(ref.color)
            self.ref_engine.src = data_url(a)
            self.ref_heat.src = data_url(heat)
            for w in (self.ref_image, self.ref_engine, self.ref_heat):
                w.version = self.version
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
                                        width_px=760, height_px=300)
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
        if self.shader_editor is not None:
            self.shader_editor.close()


def buffer_names_for(state: LessonState) -> list[str]:
    frame = state.frame if state.frame is not None else state.render()
    return buffer_names(frame)


BUFFER_NOTES = {
    "color": "final colour: clamped and rounded to 8 bits",
    "depth": "window depth in [0, 1] (0 = near plane) through magma over the range; "
             "background black",
    "coverage": "overdraw: fragments per pixel before the depth test (viridis, 0 = black)",
    "normal": "world-space normal n as (n + 1) / 2",
    "position": "world-space position over its bounding box (or the range)",
    "bary": "perspective-correct barycentrics of the visible fragment as RGB",
    "face": "a distinct colour per visible triangle (face id)",
    "mesh": "a distinct colour per mesh",
    "front": "front-facing green, back-facing red",
    "ambient": "k_a I_a C, scaled by 1 / range max",
    "diffuse": "sum over lights of k_d I_i C max(0, n·l), scaled by 1 / range max",
    "specular": "sum over lights of k_s I_i C_s spec^n, scaled by 1 / range max",
    "invalid": "NaN/inf magenta, negative cyan, else the colour",
}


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
