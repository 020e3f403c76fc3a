"""The lesson app's page for one browser session: ``LessonApp(lesson_name, query=None)``.

``LessonApp`` builds everything for ONE browser session (``create_app`` in
``explorer/app/__init__.py`` makes one per session; ``explorer.notebook`` shows one inline):
its own ``LessonState`` (own Scene, own stage cache), own widgets, own panes. Nothing here is
module-global and mutable, so sessions are isolated. ``layout`` is the servable page,
``close()`` ends the session's work.

It is made of parts, one module each: ``controls`` (the sidebar: ``SidebarMixin``, the light
cards), ``page`` (the panes and the layout: ``PageMixin``), ``panes`` (what the panes show and
when they are refreshed: ``PanesMixin``), ``lessoncard`` (the picker with the 50-minute lab path,
the lesson text and the check questions: ``CardMixin``). This module opens lessons and ties
renders to the page.

Update policy (what each change costs):
- shading-only (k_a, k_d, k_s, n, colour, I_a, light intensity): live while dragging (the
  slider's ``value``); the engine re-runs the shade (and lighting) stage only, the page gets the
  new image and, if it depends on shading, the buffer view.
- geometry (camera orbit, fov, image size, scene, mode): on release (``value_throttled``).
- the pixel story, and the open tab (reference, timings, lobe, grid): on release / on demand.
- after every release the page's address is rewritten (``urlstate``): it is a link to the state.

A lesson's own panel: a lesson file says ``panel = "<name>"`` and a module registers
``EXTRA_PANELS["<name>"] = factory``; ``factory(app)`` gets this session's ``LessonApp`` (its
``state``, ``update()``, ``message()``, ``extra_query`` — the address's parameters —,
``extra_kept`` — what the panel kept through a "reset lesson" —) and returns a Panel object. It
may set ``app.extra_handle`` to an object with ``close()`` (called when the panel is replaced
or the session ends) and optionally ``query() -> dict`` (address parameters it adds) and
``keep()`` (what "reset lesson" carries over to the new panel). A name in
``WORKSPACE_PANELS`` takes the images' place at the top of the page (lesson 14's editor);
another one is shown under the images.
"""
from __future__ import annotations

import html
import logging
from dataclasses import replace
from urllib.parse import urlencode

import panel as pn

from . import urlstate
from .controls import SidebarMixin
from .lessoncard import CardMixin
from .lessons import LessonError, lesson_names, load_lesson
from .page import LOBE_SIZE, TAB_LOBE, TAB_REFERENCE, TAB_TIMINGS, TAB_GRID, PageMixin
from .panes import BUFFER_NOTES, PanesMixin, timings_html
from .state import LessonState, mesh_from_upload

log = logging.getLogger("explorer.app")

#: Extra panels a lesson can ask for with ``panel = "<name>"`` (see the module docstring).
EXTRA_PANELS: dict = {}
#: Extra panels that take the images' place: the lesson's workspace.
WORKSPACE_PANELS: set = {"shader"}

__all__ = ["LessonApp", "EXTRA_PANELS", "WORKSPACE_PANELS", "LOBE_SIZE", "BUFFER_NOTES", "TAB_GRID",
           "TAB_LOBE", "TAB_REFERENCE", "TAB_TIMINGS",
           "timings_html", "lesson_n_stops"]


def lesson_n_stops(names) -> list[float]:
    """The shininess slider's fixed stops: ``controls.N_STOPS`` and the n of every lesson."""
    from .controls import N_STOPS

    stops = set(N_STOPS)
    for name in names:
        try:
            n = load_lesson(name).setup.get("material", {}).get("n")
        except LessonError:
            continue
        if n is not None:
            stops.add(float(n))
    return sorted(stops)


class LessonApp(SidebarMixin, PageMixin, PanesMixin, CardMixin):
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
        self.story_source = None      # None: the app's frame; else a panel's story_of(x, y)
        self.story_what = ""
        self.ref_stale = True
        self.shown = {}  # the uint8 pictures on the page: final, buffer, reference, difference
        self.answers = {}
        self.extra_handle = None
        self.extra_query = {}
        self.extra_kept = None
        names = lesson_names()
        self.build_picker(names)
        self.build_sidebar(lesson_n_stops(names))
        self.build_views()
        self.build_layout()
        first = lesson_name if lesson_name in names else (names[0] if names else None)
        if first is None:
            self.message("no lesson files found in lessons/")
        else:
            self.open_lesson(first, query=query)
        if lesson_name and lesson_name not in names:
            self.message(f"no lesson {lesson_name!r}; opened {first!r} instead")

    # -- messages --------------------------------------------------------------------------------
    def message(self, text: str | None):
        if text:
            log.info("app message: %s", text)
        self.alert.object = html.escape(text or "")
        self.alert.visible = bool(text)

    # -- lessons ---------------------------------------------------------------------------------
    def open_lesson(self, name: str, query: dict | None = None, keep=None):
        """Open lesson ``name`` with its own settings (``query``: address parameters on top;
        ``keep``: what its panel carries over, see ``reset_lesson``). The first frame is
        rendered from a fresh Scene, so its stage timings are real."""
        if self.syncing:
            return
        opened = self._load(name, query)
        if opened is None:
            return
        lesson, state, default, frame, buffer, problems = opened
        self.lesson, self.state, self.default_state = lesson, state, default
        self.answers = {}
        self.story_xy, self.story_source = None, None
        self.shown = {}
        self.extra_query = dict(query or {})
        self.message("address: " + "; ".join(problems) + " (ignored)" if problems else None)
        with pn.io.hold():
            self.sync_widgets(buffer)
            self.fill_card(lesson)
            self.close_dock()
            for w in (self.dl_story, self.dl_reference, self.dl_difference):
                w.disabled = True  # nothing of this lesson's to download yet
            self.show_ref.value = lesson.reference
            self.ref_stale = True
            self.show_extra(keep)
            self.show(frame)
            if lesson.lobe:
                self.tabs.active = TAB_LOBE
            self.settled()

    def _load(self, name, query):
        """(lesson, state, default state, first frame, buffer, problems) or None (a message
        said why)."""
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
            return None
        buffer, problems = urlstate.apply_query(state, query) if query else (None, [])
        try:
            frame = state.render()
        except Exception as exc:  # a bad address parameter: fall back to the lesson's own
            problems.append(f"these settings cannot be rendered ({exc})")
            state, buffer = LessonState.from_lesson(lesson), None
            default = replace(state, lights=list(state.lights))
            frame = state.render()
        return lesson, state, default, frame, buffer, problems

    def reset_lesson(self):
        """Back to the lesson's own settings. A lesson panel's work (lesson 14's code) is kept:
        its handle's ``keep()`` is handed to the new panel."""
        if self.lesson is None:
            return
        handle = self.extra_handle
        keep = handle.keep() if handle is not None and hasattr(handle, "keep") else None
        self.open_lesson(self.lesson.name, keep=keep)

    def show_extra(self, keep=None):
        """The lesson's own panel (``panel = "<name>"`` in its front matter), if any."""
        name = getattr(self.lesson, "panel", "") or ""
        factory = EXTRA_PANELS.get(name)
        if name and factory is None:
            log.warning("lesson %s asks for panel %r, which is not registered", self.lesson.name,
                        name)
        self.close_extra()
        self.extra_kept = keep
        panel = factory(self) if factory else None
        workspace = panel is not None and name in WORKSPACE_PANELS
        self.show_workspace(panel if workspace else None)
        self.extra.objects = [panel] if panel is not None and not workspace else []
        self.extra.visible = panel is not None and not workspace

    def close_extra(self):
        handle, self.extra_handle = self.extra_handle, None
        if handle is not None:
            try:
                handle.close()
            except Exception:   # a panel's own trouble must not stop the page
                log.exception("closing the lesson's panel failed")

    # -- renders -----------------------------------------------------------------------------------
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

    def settled(self, url_only: bool = False):
        """After a release: the views that follow it (the pixel story, the open tab), and the
        page's address."""
        if self.syncing or self.state.frame is None:
            return
        with pn.io.hold():
            if not url_only:
                if self.story_xy is not None and self.story_source is None:
                    self.update_story()
                active = self.tabs.active
                if active == TAB_TIMINGS:
                    self.timings.object = timings_html(self.state.frame)
                elif active == TAB_REFERENCE and self.show_ref.value:
                    self.update_reference()
                elif active == TAB_LOBE:
                    self.update_lobe()
                elif active == TAB_GRID:
                    self.update_grid()
            self.sync_url()

    def query(self) -> dict:
        """The address parameters of the current state (see ``urlstate``), with those of the
        lesson's panel (lesson 14's shader)."""
        if self.lesson is None or self.default_state is None:
            return {}
        q = urlstate.query_from_state(self.lesson.name, self.state, self.default_state,
                                      self.buffer_select.value, self.default_buffer)
        handle = self.extra_handle
        if handle is not None and hasattr(handle, "query"):
            q.update(handle.query())
        return q

    def sync_url(self):
        """Write the state into the browser's address bar (no reload, no new history entry)."""
        loc = pn.state.location if pn.state.curdoc is not None else None
        if loc is None:
            return
        search = "?" + urlencode(self.query())
        if loc.search != search:
            loc.search = search

    # -- scene, mode and mesh ----------------------------------------------------------------------
    def on_tessellation(self, event):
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

    def on_option(self, event):
        if self.syncing:
            return
        st = self.state
        old = (st.scene_name, st.mode)
        st.mode, st.specular, st.unlit = self.mode.value, self.specular.value, self.unlit.value
        st.size = int(self.size.value)
        if self.scene_select.value == "upload" and st.upload is None:
            self._show_scene(st.scene_name)
        elif self.scene_select.value != st.scene_name:
            previous = (st.scene_name, st.tessellation)
            # a tessellation belongs to its scene: a new scene starts at its own default
            st.scene_name, st.tessellation = self.scene_select.value, None
            try:
                st.scene  # builds it; a bad mesh file -> message, keep the previous scene
            except (LessonError, ValueError) as exc:
                st.scene_name, st.tessellation = previous
                self._show_scene(previous[0])
                self.message(f"cannot load that scene: {exc}")
                return
        self.syncing = True
        try:
            self.sync_tessellation()
        finally:
            self.syncing = False
        if not self.update():
            return
        if old != (st.scene_name, st.mode):
            self.refresh_buffer_options()
        self.update_enabled()
        self.settled()

    def _show_scene(self, name):
        self.syncing = True
        try:
            if name not in self.scene_select.options:
                self.scene_select.options = self.scene_select.options + [name]
            self.scene_select.value = name
        finally:
            self.syncing = False

    def on_upload(self, *events):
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
        self._show_scene("upload")
        self.on_option(None)

    def close(self):
        """Session destroyed: stop the lesson's panel (lesson 14's sandbox) and drop the frame
        and scene (VTK windows are shared, see ``create_app``)."""
        self.close_extra()
        self.state.frame = None
