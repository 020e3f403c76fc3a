"""What the lesson app's panes show, and when they are refreshed (``PanesMixin`` of LessonApp).

The final image goes out with every render (live while a shading slider is dragged); the buffer
view with it when the buffer depends on shading; everything else — the pixel story, the stage
timings, the reference, the lobe, the k_s × n grid — only after a release, and the tabs only
while they are open (each is rendered when its tab is opened). A slider press then costs the
server the render, one PNG and a handful of model updates.
"""
from __future__ import annotations

import html
import json
import logging

import panel as pn

from explorer.visualize import buffer_names
from pipeline.view import NOTES, note

from .bufferview import buffer_view, has_range
from .inspector import story_html
from .lobe import lobe_png
from .page import LOBE_SIZE, TAB_GRID, TAB_LOBE, TAB_REFERENCE, TAB_TIMINGS
from .widgets import data_url

log = logging.getLogger("explorer.app")

#: Buffers whose picture changes when only shading parameters change.
SHADING_BUFFERS = ("color", "invalid", "ambient", "diffuse", "specular")
#: The k_s × n grid of the tab (the values ``explorer grid`` draws by default) and its panels.
GRID_KS = (0.1, 0.4, 0.8)
GRID_N = (4, 16, 64, 256)
GRID_PANEL = 180

#: One line per buffer under its picture (the engine's, so a notebook's caption says the same).
BUFFER_NOTES = NOTES


def buffer_note(name: str) -> str:
    """What the buffer view of ``name`` shows (a light's own term says which light)."""
    return note(name)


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


def heat_legend() -> str:
    """The difference picture's colour scale (``metrics.heat_colors`` at its gain 8) as HTML."""
    import numpy as np

    from explorer.metrics import ONLY_A, ONLY_B, heat_colors

    bar = np.repeat(heat_colors(np.linspace(0, 32, 256))[None], 12, axis=0)

    def swatch(rgb):
        return (f"<span style='display:inline-block;width:12px;height:12px;vertical-align:"
                f"middle;background:rgb{tuple(int(c) for c in rgb)}'></span>")

    return (f"<div class='pe-heat-legend' style='margin-top:6px'>difference in 8-bit levels: "
            f"<br><span>0</span> <img src='{data_url(bar)}' style='vertical-align:middle;"
            f"image-rendering:pixelated'> <span>32+</span><br>{swatch(ONLY_A)} engine only "
            f"&nbsp; {swatch(ONLY_B)} reference only</div>")


class PanesMixin:
    """The views' updates of ``views.LessonApp`` (see the module docstring)."""

    # -- the work area -------------------------------------------------------------------------
    def show(self, frame, live: bool = False):
        """Put ``frame`` (the state's latest) on the page. (While a workspace takes the images'
        place — lesson 14 —, the images are not encoded or sent: the status line and
        ``image.version`` move, which the workspace follows.)"""
        self.version += 1
        self.ref_stale = True
        with pn.io.hold():
            self.shown["final"] = rgb = frame.rgb8()
            visible = self.images.visible
            if visible:
                self.image.param.update(src=data_url(rgb), version=self.version)
                if self.dl_final.disabled:
                    self.dl_final.disabled = False
                name = f"{self.file_stem()}-final.png"
                if self.dl_final.filename != name:
                    self.dl_final.filename = name
                if not live or self.buffer_select.value.split("[")[0] in SHADING_BUFFERS:
                    self.update_buffer()
            # (after the image: the status line carries the settings the image was made with,
            # and the load test's light clients pair each image with the status that follows)
            self.status.object = self.status_html(frame, live)
            if not visible:
                self.image.version = self.version
            elif not live and self.tabs.active == TAB_TIMINGS:
                self.timings.object = timings_html(frame)

    def file_stem(self) -> str:
        return f"{self.lesson.name if self.lesson else 'explorer'}-{self.state.mode}"

    def status_html(self, frame, live):
        ran = [r.name for r in frame.stages if r.skipped is None]
        params = json.dumps(self.state.params())
        return (f"<div class='pe-status-line' data-version='{self.version}' "
                f"data-params='{html.escape(params, quote=True)}'>"
                f"render {self.state.render_ms:.1f} ms ({frame.width}x{frame.height}, "
                f"{frame.mode}); stages run: {', '.join(ran)}"
                f"{' — live' if live else ''}</div>")

    # -- the buffer view -----------------------------------------------------------------------
    def buffer_choices(self) -> list[str]:
        frame = self.state.frame if self.state.frame is not None else self.state.render()
        return buffer_names(frame)

    def sync_buffer_options(self, buffer=None, first=()):
        """The buffer menu: ``first`` (the lesson's buffers) on top, the frame's others after;
        shows ``buffer`` if given and offered, else the lesson's first buffer other than the
        final colour."""
        names = self.buffer_choices()
        top = [b for b in first if b in names] or ["color"]
        self.buffer_select.options = top + [b for b in names if b not in top]
        self.default_buffer = next((b for b in top if b != "color"), "color")
        self.buffer_select.value = buffer if buffer in names else self.default_buffer
        self.auto_range.value = True

    def refresh_buffer_options(self):
        """The frame's buffers changed (a light added or removed, a new mode or scene): offer
        its buffers, keeping the one shown if it still exists."""
        names = self.buffer_choices()
        keep = self.buffer_select.value
        top = [b for b in self.lesson.buffers if b in names] if self.lesson else []
        self.syncing = True
        try:
            self.buffer_select.options = top + [b for b in names if b not in top]
            self.buffer_select.value = keep if keep in names else "color"
        finally:
            self.syncing = False
        self.update_buffer()

    def on_buffer_control(self, event):
        if self.syncing:
            return
        if event.obj is self.auto_range:
            self.update_range_boxes(None)
        self.update_buffer()
        self.settled(url_only=True)

    def update_range_boxes(self, used, constant=False):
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
                self.explain(w, ("this buffer has a fixed colour mapping" if not ranged else
                                 "auto range: the range in use (untick auto range to type "
                                 "your own)" if self.auto_range.value else
                                 "values at or below min map to the darkest colour, at or "
                                 "above max to the brightest"), idle)
            self.explain(self.auto_range, None if ranged else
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
            view = buffer_view(frame, name, vrange)
        except Exception as exc:
            self.buffer_note.object = html.escape(f"cannot show {name}: {exc}")
            return
        self.update_range_boxes(view.used)
        self.shown["buffer"] = view.image
        self.buffer_image.param.update(src=data_url(view.image), version=self.version)
        self.dl_buffer.disabled = False
        self.dl_buffer.filename = f"{self.file_stem()}-{name.replace('[', '').replace(']', '')}.png"
        note = buffer_note(name)
        if view.constant is not None:
            note += (f" — constant: {view.constant:.6g} everywhere (its spread, "
                     f"{view.spread:.2g}, is rounding)")
        elif view.used is not None:
            note += f" — range {view.used[0]:.4g} .. {view.used[1]:.4g}"
        self.buffer_note.object = html.escape(note)

    # -- the pixel dock ------------------------------------------------------------------------
    def on_click(self, event):
        if not event.new or self.state.frame is None:
            return
        self.story_xy = (int(event.new[0]), int(event.new[1]))
        self.story_source = None
        self.update_story()

    def pixel_story(self):
        """The ``PixelStory`` the dock tells (of the app's frame, or of a panel's image), None
        if there is none (yet)."""
        if self.story_xy is None:
            return None
        x, y = self.story_xy
        if self.story_source is not None:
            return self.story_source(x, y)
        frame = self.state.frame
        if frame is None or not (0 <= x < frame.width and 0 <= y < frame.height):
            return None
        return frame.explain(x, y)

    def show_story_of(self, story_of, xy, what: str = ""):
        """A panel's image was clicked: tell pixel ``xy`` with ``story_of(x, y)`` (a
        ``PixelStory``, or None while it is not ready) in the dock."""
        self.story_xy, self.story_source, self.story_what = tuple(xy), story_of, what
        self.update_story()

    def update_story(self):
        x, y = self.story_xy
        what = self.story_what if self.story_source is not None else ""
        with pn.io.hold():
            self.dock.visible = True
            self.inspector.visible = True
            self.dock_fold.label = "hide"
            self.dock_title.object = (f"<b>Pixel story</b>{html.escape(what)} (click another "
                                      f"pixel to follow it)")
            try:
                story = self.pixel_story()
            except Exception as exc:
                log.exception("explain failed")
                self.inspector.object = html.escape(f"cannot explain pixel {x, y}: {exc}")
                self.dl_story.disabled = True
                return
            if story is None:
                self.inspector.object = ("<i>That pixel is outside the current image.</i>"
                                         if self.story_source is None else
                                         "<i>Telling its story…</i>")
                self.dl_story.disabled = True
                return
            self.inspector.object = story_html(story, off=self.lights_off())
            self.dl_story.disabled = False
            self.dl_story.filename = f"{self.file_stem()}-pixel-{x}-{y}.txt"

    def lights_off(self) -> set:
        return {i for i, li in enumerate(self.state.lights) if not li.on}

    def fold_dock(self):
        folded = self.inspector.visible
        self.inspector.visible = not folded
        self.dock_fold.label = "show" if folded else "hide"

    def close_dock(self):
        self.story_xy = None
        self.dock.visible = False

    # -- the tabs ------------------------------------------------------------------------------
    def on_tab(self):
        active = self.tabs.active
        if active == TAB_REFERENCE and self.ref_stale:
            self.update_reference()
        elif active == TAB_TIMINGS and self.state.frame is not None:
            self.timings.object = timings_html(self.state.frame)
        elif active == TAB_LOBE:
            self.update_lobe()
        elif active == TAB_GRID:
            self.update_grid()

    def update_reference(self):
        if not self.show_ref.value:
            self.ref_metrics.object = ("<i>Tick the box to render the PyVista/VTK reference "
                                       "beside the engine.</i>")
            return
        from explorer.metrics import compare_depth, compare_images, error_heatmap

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
        depth = compare_depth(eng.depth, ref.depth)
        self.ref_stale = False
        with pn.io.hold():
            self.shown["reference"], self.shown["difference"] = ref.color, heat
            for w, img in ((self.ref_image, ref.color), (self.ref_engine, a),
                           (self.ref_heat, heat)):
                w.param.update(src=data_url(img), version=self.version)
            stem = self.file_stem()
            for w, key in ((self.dl_reference, "reference"), (self.dl_difference, "difference")):
                w.disabled = False
                w.filename = f"{stem}-{key}.png"
            self.ref_metrics.object = (
                f"<div class='pe-metrics'><b>{html.escape(m.summary())}</b><br>"
                f"{html.escape(depth.summary())} (window depth)<br>"
                f"reference {ref.ms:.1f} ms — {html.escape(ref.label)}<br>"
                f"The engine side is rendered with conventions='vtk' (VTK's Phong r·v "
                f"specular, two-sided lighting, per-pixel flat, bottom-left tie rule) so that "
                f"the two agree; the main image uses the textbook conventions.<br>"
                f"{heat_legend()}</div>")

    def update_lobe(self):
        try:
            self.lobe.object = lobe_png(self.state.material.n, self.state.specular,
                                        width_px=LOBE_SIZE[0], height_px=LOBE_SIZE[1])
        except Exception as exc:  # matplotlib trouble must not break the page
            log.exception("lobe failed")
            self.lobe.object = None
            self.message(f"lobe plot failed: {exc}")

    def update_grid(self):
        """The k_s × n grid of the current scene, as ``explorer grid`` draws it (rows k_s,
        columns n), rendered on a twin of the session's scene (its own stage cache)."""
        from explorer.pictures import grid_picture

        from .widgets import picture_png

        st = self.state
        mode = st.mode if st.mode in ("flat", "gouraud", "phong") else "phong"
        try:
            img = grid_picture(st.grid_scene(), st.camera, (GRID_PANEL, GRID_PANEL), GRID_KS,
                               GRID_N, mode, "textbook", st.specular)
        except Exception as exc:
            log.exception("grid failed")
            self.grid_note.object = html.escape(f"the grid could not be drawn: {exc}")
            return
        self.grid.object = picture_png(img)
        self.grid_note.object = (
            f"<p>The current scene, material and lights in {html.escape(mode)} mode with "
            f"k_s = {', '.join(f'{k:g}' for k in GRID_KS)} down the rows and n = "
            f"{', '.join(f'{e:g}' for e in GRID_N)} across the columns — what <code>explorer "
            f"grid</code> draws for a slide. Moving a slider redraws it on release.</p>")
