"""The lesson app's page: its panes and how they are laid out (``PageMixin`` of ``LessonApp``).

The page is a workspace: what a student acts on and what it does share one screen.

- **The work area** (top left): the final image and the chosen buffer side by side (they wrap
  under each other on a narrow window), with the status line and the downloads under them. A
  lesson whose panel is a *workspace* (``views.WORKSPACE_PANELS``: lesson 14's shader editor)
  shows that panel here instead: the editor and its image first.
- **The lesson card** (text, "Try this", "Check yourself"): beside the work area from 1400 px
  on, as tall as the work area (its own scroll bar if it is longer: it never leaves a blank
  column beside the images); under the work area on a narrower window.
- **More** (under both): a lesson's own non-workspace panel, then the tabs — Reference, Stage
  timings, Specular lobe, k_s × n grid — each rendered when it is opened.
- **The pixel dock**: a clicked pixel's story, pinned to the bottom of the window (over the
  page, which scrolls under it), so it is on screen together with the image that was clicked,
  without scrolling; "hide" folds it to its title line, "close" closes it.

The CSS grid below places these; a stylesheet of the main column states it once.
"""
from __future__ import annotations

import io
import json

import panel as pn

from .controls import md
from .inspector import STORY_CSS
from .widgets import ClickImage, PlainHTML, png_bytes

#: The lobe plot's size in pixels (shown at its natural size: its text stays >= 12 px).
LOBE_SIZE = (760, 320)
#: Tables of the page (stage timings; the inspector has its own, ``inspector.STORY_CSS``).
TABLE_CSS = """
:host { --pe-gap: 8px; }
.pe-table td, .pe-table th {border:1px solid #ccc;padding:1px 5px;text-align:left;
  font-family:monospace;white-space:nowrap}
.pe-table th {background:#f0f0f0}
"""
#: Stylesheet of panes whose content may be wider than their box: it scrolls inside the pane.
SCROLL_X = ":host { overflow-x: auto; max-width: 100%; }"
#: Where the page's parts go (see the module docstring). Two columns from 1400 px: the work
#: area takes what its images need (``auto`` grows to max-content first), the card the rest.
GRID_CSS = """
:host { display: grid !important; grid-template-columns: auto minmax(260px, 1fr);
        column-gap: 14px; align-items: start; }
.pe-alert, .pe-title-row { grid-column: 1 / -1; }
.pe-work { grid-column: 1; grid-row: 3; }
.pe-lesson { grid-column: 2; grid-row: 3; align-self: stretch; contain: size;
             height: 100% !important; overflow-y: auto; max-width: 680px;
             scrollbar-width: thin; scrollbar-color: #9aa0a6 #f1f3f4; }
.pe-more { grid-column: 1 / -1; grid-row: 4; }
.pe-dock { grid-column: 1 / -1; grid-row: 5; position: sticky; bottom: 0; z-index: 5; }
@media (max-width: 1399px) {
  :host { grid-template-columns: minmax(0, 1fr); }
  .pe-lesson { grid-column: 1; grid-row: 4; contain: none; overflow-y: visible;
               height: auto !important; max-width: none; }
  .pe-more { grid-column: 1; grid-row: 5; }
  .pe-dock { grid-column: 1; grid-row: 6; }
}
"""
WORKSPACE_CSS = "@media (min-width: 1400px) { :host { min-width: 820px; } }"
DOCK_CSS = """
:host { background: #fff; border-top: 2px solid #0d6efd; box-shadow: 0 -3px 8px rgba(0,0,0,.12);
        max-height: max(170px, calc(100vh - 620px)); overflow-y: auto; }
"""


class PageMixin:
    """The panes of ``views.LessonApp`` and its layout (see the module docstring)."""

    def build_views(self):
        W = pn.widgets
        self.reset = W.Button(label="reset lesson", width=110, css_classes=["pe-reset"],
                              description="back to this lesson's own settings",
                              margin=(12, 10, 0, 10))
        self.image = ClickImage(css_classes=["pe-final"], margin=(0, 5))
        self.buffer_select = W.Select(label="buffer", options=["color"], width=110,
                                      css_classes=["pe-buffer-select"])
        self.auto_range = W.Checkbox(label="auto", value=True, css_classes=["pe-auto"],
                                     margin=(30, 5, 5, 5), width=55)
        self.range_lo = W.FloatInput(label="range min", value=0.0, step=0.01, width=82,
                                     css_classes=["pe-range-lo"])
        self.range_hi = W.FloatInput(label="range max", value=1.0, step=0.01, width=82,
                                     css_classes=["pe-range-hi"])
        self.buffer_image = ClickImage(css_classes=["pe-buffer"], margin=(0, 5))
        self.buffer_note = pn.pane.HTML("", css_classes=["pe-buffer-note"], width=384,
                                        styles={"font-size": "13px", "color": "#444"})
        self.status = PlainHTML("", css_classes=["pe-status"], sizing_mode="stretch_width",
                                styles={"font-size": "13px", "color": "#444"})
        self.alert = pn.pane.Alert("", alert_type="danger", visible=False,
                                   css_classes=["pe-alert"], sizing_mode="stretch_width")
        self.title = md("", css_classes=["pe-title"], margin=(0, 10), sizing_mode="stretch_width")
        self.text = md("", css_classes=["pe-lesson-text"], sizing_mode="stretch_width")
        self.prompts = md("", css_classes=["pe-prompts"], sizing_mode="stretch_width")
        self.checks_box = pn.Column(css_classes=["pe-checks"], sizing_mode="stretch_width")
        self.timings = pn.pane.HTML("", css_classes=["pe-timings"], sizing_mode="stretch_width",
                                    stylesheets=[TABLE_CSS, SCROLL_X])
        self.lobe = pn.pane.PNG(None, css_classes=["pe-lobe"], width=LOBE_SIZE[0],
                                height=LOBE_SIZE[1])
        self.grid = pn.pane.PNG(None, css_classes=["pe-grid"])
        self.grid_note = pn.pane.HTML("", css_classes=["pe-grid-note"],
                                      sizing_mode="stretch_width")
        self.show_ref = W.Checkbox(label="render the PyVista reference (30–70 ms per update)",
                                   value=False, css_classes=["pe-show-ref"])
        self.ref_image = ClickImage(css_classes=["pe-ref"], margin=(0, 5))
        self.ref_engine = ClickImage(css_classes=["pe-ref-engine"], margin=(0, 5), visible=False)
        self.ref_which = W.RadioButtonGroup(options=["PyVista / VTK reference",
                                                     "engine, conventions='vtk'"],
                                            value="PyVista / VTK reference", color="light",
                                            css_classes=["pe-ref-which"], margin=(10, 5))
        self.ref_heat = ClickImage(css_classes=["pe-ref-heat"], margin=(0, 5))
        self.ref_metrics = pn.pane.HTML("", css_classes=["pe-ref-metrics"],
                                        sizing_mode="stretch_width")
        # take it home: the pictures exactly as shown, and the pixel story as text
        self.dl_final = self._download("final image", "final", "pe-dl-final")
        self.dl_buffer = self._download("buffer", "buffer", "pe-dl-buffer")
        self.dl_reference = self._download("reference", "reference", "pe-dl-reference")
        self.dl_difference = self._download("difference", "difference", "pe-dl-difference")
        self.extra = pn.Column(sizing_mode="stretch_width", css_classes=["pe-extra"],
                               visible=False)
        self._build_dock()
        self._watch_views()

    def _build_dock(self):
        W = pn.widgets
        self.inspector = pn.pane.HTML("", css_classes=["pe-inspector"],
                                      sizing_mode="stretch_width",
                                      stylesheets=[STORY_CSS, SCROLL_X])
        self.dock_title = pn.pane.HTML("", css_classes=["pe-dock-title"], margin=(8, 10, 0, 10))
        self.dl_story = W.FileDownload(callback=self._story_text, filename="pixel.txt",
                                       label="pixel story (.txt)", embed=False, disabled=True,
                                       width=140, css_classes=["pe-dl-story"], margin=(4, 5))
        self.dock_fold = W.Button(label="hide", width=70, css_classes=["pe-dock-fold"],
                                  margin=(4, 5), description="fold the pixel story to this line")
        self.dock_close = W.Button(label="close", width=70, css_classes=["pe-dock-close"],
                                   margin=(4, 5), description="close the pixel story")
        self.dock = pn.Column(pn.Row(self.dock_title, pn.HSpacer(), self.dl_story,
                                     self.dock_fold, self.dock_close,
                                     sizing_mode="stretch_width"),
                              self.inspector, css_classes=["pe-dock"], visible=False,
                              sizing_mode="stretch_width", stylesheets=[DOCK_CSS])

    def _watch_views(self):
        self.reset.on_click(lambda e: self.reset_lesson())
        self.image.param.watch(self.on_click, "clicked")
        self.buffer_image.param.watch(self.on_click, "clicked")
        for w in (self.buffer_select, self.auto_range, self.range_lo, self.range_hi):
            w.param.watch(self.on_buffer_control, "value")
        self.show_ref.param.watch(lambda e: self.update_reference(), "value")
        self.ref_which.param.watch(self._flip_reference, "value")
        self.dock_fold.on_click(lambda e: self.fold_dock())
        self.dock_close.on_click(lambda e: self.close_dock())

    def _flip_reference(self, event):
        engine = event.new != self.ref_which.options[0]
        self.ref_image.visible, self.ref_engine.visible = not engine, engine

    def _download(self, label, key, css):
        def data(key=key):
            img = self.shown.get(key)
            return io.BytesIO(png_bytes(img) if img is not None else b"")
        return pn.widgets.FileDownload(callback=data, filename=f"{key}.png", label=label,
                                       embed=False, disabled=True, width=110,
                                       description=f"the {label} as shown, as a PNG",
                                       css_classes=[css])

    def _story_text(self):
        story = self.pixel_story()
        if story is None:
            return io.BytesIO(b"")
        head = (f"lesson {self.lesson.name if self.lesson else '-'}; settings "
                f"{json.dumps(self.state.params())}\n")
        return io.BytesIO((head + str(story) + "\n").encode("utf-8"))

    # -- layout --------------------------------------------------------------------------------
    def build_layout(self):
        final = pn.Column(md("**Final image** (click a pixel)", margin=(22, 10, 11, 10),
                             css_classes=["pe-final-label"]),
                          self.image, css_classes=["pe-final-col"])
        buffer = pn.Column(pn.Row(self.buffer_select, self.auto_range, self.range_lo,
                                  self.range_hi),
                           self.buffer_image, self.buffer_note, css_classes=["pe-buffer-col"])
        self.downloads = pn.FlexBox(pn.pane.HTML("download:", margin=(12, 5, 0, 10)),
                                    self.dl_final, self.dl_buffer, self.dl_reference,
                                    self.dl_difference, flex_wrap="wrap",
                                    css_classes=["pe-downloads"], sizing_mode="stretch_width")
        # the two pictures side by side while the window has room, one above the other when not
        self.images = pn.Column(pn.FlexBox(final, buffer, flex_wrap="wrap",
                                           sizing_mode="stretch_width"),
                                self.status, self.downloads, css_classes=["pe-images"],
                                sizing_mode="stretch_width")
        # (beside the lesson card, the workspace keeps the width its code and image need)
        self.workspace = pn.Column(css_classes=["pe-workspace"], visible=False,
                                   sizing_mode="stretch_width", stylesheets=[WORKSPACE_CSS])
        self.work = pn.Column(self.images, self.workspace, css_classes=["pe-work"],
                              sizing_mode="stretch_width")
        self.lesson_card = pn.Card(self.text, md("#### Try this"), self.prompts,
                                   md("#### Check yourself"), self.checks_box,
                                   title="Lesson text", collapsible=True,
                                   css_classes=["pe-lesson"], min_width=260,
                                   sizing_mode="stretch_width")
        self.tabs = self._build_tabs()
        more = pn.Column(self.extra, self.tabs, css_classes=["pe-more"],
                         sizing_mode="stretch_width")
        title_row = pn.Row(self.title, self.reset, sizing_mode="stretch_width",
                           css_classes=["pe-title-row"])
        main = pn.Column(self.alert, title_row, self.work, self.lesson_card, more, self.dock,
                         sizing_mode="stretch_width", stylesheets=[GRID_CSS],
                         css_classes=["pe-main"])
        # no busy indicator: its two extra updates per callback were a third of a slider
        # press's server time, and every update here is fast
        self.layout = pn.template.BootstrapTemplate(
            title="Pipeline explorer — lessons", sidebar=self.sidebar(), main=[main],
            sidebar_width=310, busy_indicator=None)

    def _build_tabs(self):
        # the reference and the engine's like-for-like frame in one place (flip between them:
        # the eye sees a difference better than side by side), the difference beside them and
        # the metrics beside that, wrapping as the window allows (nothing is cut off)
        reference = pn.Column(
            self.show_ref,
            pn.FlexBox(pn.Column(self.ref_which, self.ref_image, self.ref_engine),
                       pn.Column(md("**difference (x8)**", margin=(16, 10, 12, 10)),
                                 self.ref_heat),
                       pn.Column(self.ref_metrics, min_width=280, sizing_mode="stretch_width",
                                 styles={"flex": "1 1 280px"}),
                       flex_wrap="wrap", sizing_mode="stretch_width",
                       css_classes=["pe-ref-row"]),
            name="Reference", sizing_mode="stretch_width")
        grid = pn.Column(self.grid_note, self.grid, name="k_s × n grid", scroll=True,
                         sizing_mode="stretch_width", css_classes=["pe-grid-tab"])
        # dynamic: only the open tab is on the page, so the tabs are as tall as it (a closed
        # tab's big picture would leave a blank area under a short one)
        tabs = pn.Tabs(
            reference,
            pn.Column(self.timings, name="Stage timings", sizing_mode="stretch_width"),
            pn.Column(self.lobe, name="Specular lobe", scroll=True, sizing_mode="stretch_width"),
            grid, dynamic=True, css_classes=["pe-tabs"], sizing_mode="stretch_width")
        tabs.param.watch(lambda e: self.on_tab(), "active")
        return tabs

    def show_workspace(self, panel):
        """A workspace panel (lesson 14's editor) in the work area instead of the images, or
        the images again (``panel`` None)."""
        self.workspace.objects = [panel] if panel is not None else []
        self.workspace.visible = panel is not None
        self.images.visible = panel is None


#: Names of the tabs, in order (``tabs.active`` indexes them).
TAB_REFERENCE, TAB_TIMINGS, TAB_LOBE, TAB_GRID = range(4)
__all__ = ["PageMixin", "LOBE_SIZE", "TAB_REFERENCE", "TAB_TIMINGS", "TAB_LOBE", "TAB_GRID"]
