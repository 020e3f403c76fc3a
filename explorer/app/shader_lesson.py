"""Lesson 14's shader editor: write a fragment shader in the page and see it run.

``ShaderEditor(state)`` is a self-contained component for one browser session: a code editor
(Panel's ``CodeEditor``, Ace, served from the app's own ``/static``) with the current shader, the
presets (``explorer.shaders``), Run (button, or Ctrl+Enter in the editor; leaving the editor
after a change runs it too), where the shader runs (per face / per vertex / per pixel = the flat
/ gouraud / phong modes), and three images: the shader's result, the built-in model and their
difference. Each Run runs the code once.

- An error is shown with its line (and marked in the editor) and **stays until a Run
  succeeds**: a slider move re-renders the last code that ran well, and the page says plainly
  that the images are from that code, not from the one in the editor.
- The preset menu tells the truth: it names the preset whose code is in the editor, or "your
  own code" (which brings back your last own code if you picked a preset meanwhile).
- The shader can be downloaded (``shader.py``), opened from a file, and it is in the page's
  address (``shader=``, ``shader_link.py``: bounded and encoded; a link's code is untrusted and
  only ever runs in the sandbox). "reset lesson" keeps it (the app hands it to the new editor).
- What the shader prints (since its Run: at load and in every render) is shown under the
  editor (escaped, the last lines only).
- In the unlit modes (minimal, zbuffer) no shader runs: the site selector is disabled and says
  why.

Safety: a visitor's shader is untrusted code. It never runs in the server's process: each session
keeps one warm ``explorer.sandbox.Sandbox`` (its own process, time and memory limits, no project
imports, no writes outside its temporary folder), and ``render(..., shader=proxy)`` calls
``SandboxShader.__call__`` (``shader_run.py``), which sends the site arrays there and checks what
comes back. A new Run starts a new sandbox with the new source (the old one is closed); a slider
move reuses the warm one. The sandbox is closed when the session is destroyed (``close``).

Responsiveness: the shader's render runs in the session's own worker thread on a twin of
the session's Scene (the meshes share their arrays), so a shader that loops for its whole 2 s
costs its own session that time and no other session anything. Requests that arrive while one
is running are merged: the next render uses the newest settings.

Memory: a shader's frame is not kept (nor the stages' outputs: ``cache=False``) — only its
three pictures and, while the app's pixel dock follows a pixel of it, that pixel's story
(``follow``), told in the same render. Each render then runs the whole pipeline (the sandbox's
call costs more than that), and a student's session holds one frame (the app's) instead of
three.

In the lesson app it is the workspace panel "shader" (``views.EXTRA_PANELS`` and
``views.WORKSPACE_PANELS``: lesson 14 asks for it with ``panel = "shader"``): the editor and its
image take the images' place at the top of the page; ``shader_panel(app)`` builds it for one
session and ties it to the app (see there).

``explorer serve --no-user-code`` (environment ``EXPLORER_NO_USER_CODE=1``) turns the editor
off: it shows the presets read-only and runs them in the server (they are the project's own
files), and no visitor code is accepted.
"""
from __future__ import annotations

import html
import io
import logging
import os
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from explorer.shaders import DEFAULT_PRESET, preset_source
from explorer.shaders.compare import LIT_MODES

from . import shader_link as link
from .shader_run import (FILENAME, SandboxShader, SceneTwin, ShaderRunError, TrustedShader,
                         engine_message, render_with_shader)
from .shader_view import AMPLIFY, CUSTOM, build_editor_widgets, show_images, sync_sites

log = logging.getLogger("explorer.app.shader")

#: Environment variable that turns visitor code off (``explorer serve --no-user-code``).
NO_USER_CODE_ENV = "EXPLORER_NO_USER_CODE"
#: A Run press this soon after the same code was sent (the editor's own commit when the button
#: takes the focus) is that same run.
SAME_RUN_SECONDS = 1.0

__all__ = ["ShaderEditor", "SandboxShader", "ShaderRunError", "TrustedShader", "difference",
           "engine_message", "pictures", "shader_panel", "user_code_enabled", "AMPLIFY"]


def difference(a: np.ndarray, b: np.ndarray, mask: np.ndarray):
    """The difference of two (H, W, 3) uint8 images over ``mask`` (H, W) bool: (heatmap (H, W, 3)
    uint8 — exactly ``explorer.metrics.error_heatmap(a, b, AMPLIFY, mask)``, by a 256-entry
    table of its colour scale —, the largest channel difference in levels, the number of
    pixels that differ)."""
    from explorer.metrics import NEITHER

    ad = np.maximum(a, b) - np.minimum(a, b)            # |a - b| per channel, in uint8
    d = np.maximum(np.maximum(ad[..., 0], ad[..., 1]), ad[..., 2])
    heat = _heat_table()[d]
    heat[~mask] = NEITHER
    inside = d[mask]
    return heat, int(inside.max()) if inside.size else 0, int(np.count_nonzero(inside))


_HEAT = []


def _heat_table() -> np.ndarray:
    if not _HEAT:
        from explorer.metrics import heat_colors

        _HEAT.append(heat_colors(np.arange(256), AMPLIFY))
    return _HEAT[0]


def user_code_enabled() -> bool:
    """False when the server was started with ``--no-user-code``."""
    return os.environ.get(NO_USER_CODE_ENV, "").strip().lower() not in ("1", "true", "yes")


def pictures(frame, builtin) -> dict:
    """What the page shows of a shader frame and the built-in one, made off the session's
    thread: the three images as data URLs ("shader", "builtin", "diff") and the numbers of the
    difference ("worst" levels, "n_diff" pixels of "covered"; "mode")."""
    from .widgets import data_url

    a, b = frame.rgb8(), builtin.rgb8()
    mask = builtin.face >= 0
    heat, worst, n_diff = difference(a, b, mask)
    return {"shader": data_url(a), "builtin": data_url(b), "diff": data_url(heat),
            "worst": worst, "n_diff": n_diff, "covered": int(mask.sum()), "mode": frame.mode}


class ShaderEditor:
    """The shader editor of one session (see the module docstring). ``panel`` is the servable
    object; ``refresh()`` is called after each update of ``state`` (``shader_panel`` does it);
    ``set_mode(mode)`` (optional) lets the site selector drive the app's own mode control;
    ``source`` the code it starts with (default: the lecture's Blinn-Phong preset);
    ``on_click(kind, (x, y))`` is told of a click on an image (kind "shader", "builtin" or
    "diff"); ``on_change()`` after each outcome of a Run (the app rewrites its address);
    ``on_image()`` after each new image."""

    def __init__(self, state, set_mode=None, user_code: bool | None = None,
                 source: str | None = None, on_click=None, on_change=None, on_image=None):
        self.state = state
        self.set_mode, self.on_click, self.on_change = set_mode, on_click, on_change
        self.on_image = on_image
        self.user_code = user_code_enabled() if user_code is None else bool(user_code)
        self.shader = None          # the last shader that ran well (SandboxShader/TrustedShader)
        self.good_source = None     # its source
        self.follow_xy = None       # the pixel whose story the app's dock follows (or None)
        self.story = None           # its PixelStory, told by the last render
        self.version = 0            # bumped with every new shader image (tests wait on it)
        self.runs = 0               # shaders started (Run, Ctrl+Enter, a preset, a file)
        self.render_ms = 0.0
        self.printed = ""           # what the running code printed since its Run
        self._syncing = False
        self._busy = False          # a render is running in its thread
        self._queued = False        # another request arrived meanwhile
        self._queued_source = None  # ... with this new source (None: the current shader)
        self._last_requested = None  # the last source sent to run (whatever came of it)
        self._requested_at = 0.0
        self._failed = None         # (source, error) of the last Run that failed, until one works
        self._custom_source = None  # the last code run that is no preset
        self._worker = None         # the session's render thread (in a server)
        self._closed = False
        self._twin = SceneTwin()
        start = link.check_source(source) if source is not None else \
            preset_source(DEFAULT_PRESET)
        build_editor_widgets(self, start)

    # -- what the visitor does -----------------------------------------------------------------
    def current_text(self) -> str:
        """The code in the editor, as typed (even if not yet committed)."""
        return self.editor.value_input or self.editor.value

    def _on_preset(self, event):
        if self._syncing:
            return
        source = self._custom_source if event.new == CUSTOM else preset_source(event.new)
        if source is None:
            return
        self.notice.object = ""
        self._set_text(source)
        self.request(source, force=True)

    def _set_text(self, source):
        self._syncing = True
        try:
            self.editor.value = source
        finally:
            self._syncing = False

    def _on_commit(self, event):
        """The editor committed its text (Ctrl+Enter, or leaving it after a change)."""
        if self._syncing or not self.user_code or event.new == self._last_requested:
            return
        self.notice.object = ""
        self.request(event.new)

    def _on_run(self, event=None):
        text = self.current_text()
        if text == self._last_requested and \
                time.monotonic() - self._requested_at < SAME_RUN_SECONDS:
            return     # the editor's own commit (the button took the focus) already ran it
        self.notice.object = ""
        self.request(text, force=True)

    def _on_file(self, event):
        data = self.open_file.value
        if not data:
            return
        try:
            source = link.check_source(data.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            self._show_error(ShaderRunError(f"cannot open {self.open_file.filename!r}: "
                                            f"{exc}"))
            return
        self._set_text(source)
        self.request(source, force=True)

    def download_source(self):
        return io.BytesIO(self.current_text().encode("utf-8"))

    def _on_sites(self, event):
        if self._syncing or event.new is None:
            return
        if self.set_mode is not None:
            self.set_mode(event.new)      # the app renders and then calls refresh()
        else:
            self.state.mode = event.new
            self.refresh()

    def _clicked(self, kind, event):
        if event.new and self.on_click is not None:
            self.on_click(kind, (int(event.new[0]), int(event.new[1])))

    def follow(self, xy):
        """Tell the story of pixel ``xy`` of the shader's image (None: stop): the render it
        needs runs like any other (in the worker), and ``on_image`` says when it is there."""
        self.follow_xy = tuple(xy) if xy is not None else None
        self.story = None
        if xy is not None:
            self.request(None)

    def story_of(self, x, y):
        """The followed pixel's story, if the last render told it (else None)."""
        if self.story is not None and (self.story.x, self.story.y) == (x, y):
            return self.story
        return None

    def refresh(self, live: bool = False):
        """The session's settings changed: render the current shader again (the first time, or
        while no shader has run yet, the editor's text — unless that text just failed)."""
        self._sync_sites()
        if self.shader is None:
            text = self.editor.value
            if self._failed is None or text != self._failed[0]:
                self.request(text, force=True)
            return
        self.request(None)

    # -- running ---------------------------------------------------------------------------------
    def request(self, source: str | None, force: bool = False):
        """Run ``source`` (a new shader), or with None the current one on the current settings.
        In a server session the render runs in a thread of its own and the page is updated on
        the session's thread when it is done; outside a server (tests, scripts) right away."""
        if self._closed:
            return
        if source is not None and not force and source == self.good_source and \
                self.shader is not None and self._failed is None:
            return    # committed again unchanged
        if source is not None:
            try:
                link.check_source(source)
            except ValueError as exc:
                self._show_error(ShaderRunError(str(exc)))
                return
            self.runs += 1
            self._last_requested, self._requested_at = source, time.monotonic()
            self._sync_preset(source)
        import panel as pn

        doc = pn.state.curdoc
        if doc is None or doc.session_context is None:
            self.apply(*self.compute(*self._prepare(source)))
            return
        if self._busy:        # merged: the next render takes the newest settings (and source)
            self._queued = True
            if source is not None:
                self._queued_source = source
            return
        self._start(doc, source)

    def _start(self, doc, source):
        self._busy = True
        job = self._prepare(source)

        def work():
            try:
                result = self.compute(*job)
            except Exception as exc:   # compute catches everything it expects
                log.exception("shader render failed")
                result = (None, None, job[-1], ShaderRunError(f"internal error: {exc}"), 0.0,
                          job[0])
            doc.add_next_tick_callback(lambda: self._finish(doc, result))

        if self._worker is None:
            # One thread per session, for the session's life: its renders run one after the
            # other, in order, and the sandbox is started, called and closed from one thread.
            self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="shader-session")
        self._worker.submit(work)

    def _finish(self, doc, result):
        from panel.io.state import set_curdoc

        with set_curdoc(doc):
            self._busy = False
            if self._closed:
                if result[0] is not None:
                    result[0].close()
                return
            self.apply(*result)
            if self._queued:
                source, self._queued, self._queued_source = self._queued_source, False, None
                self._start(doc, source)

    def _prepare(self, source):
        """Snapshot of everything a render needs, taken on the session's thread."""
        st = self.state
        builtin = st.frame if st.frame is not None and st.frame.mode == st.mode else None
        if builtin is None and st.mode in LIT_MODES:
            builtin = st.render()
        scene = self._twin.snapshot(st.scene)
        return (source, scene, st.camera, st.mode, int(st.size), st.specular, self.follow_xy,
                builtin)

    def compute(self, source, scene, camera, mode, size, specular, xy, builtin):
        """(worker thread) Load ``source`` if given and render: returns the outcome for
        ``apply``: (new shader or None, view or None, builtin, error or None, ms, source,
        (story of pixel ``xy`` or None, printed, dropped))."""
        new = candidate = None
        shader = self.shader
        printed = ("", 0)
        try:
            if source is not None:
                candidate = self._make_shader(source)
                new = shader = candidate.start()
            if shader is None or mode not in LIT_MODES:
                return new, None, builtin, None, 0.0, source, (None, "", 0)
            t0 = time.perf_counter()
            frame = render_with_shader(scene, camera, mode, size, specular, shader,
                                       cache=False)
            ms = (time.perf_counter() - t0) * 1e3
            printed = (shader.output, shader.output_dropped)   # since this code's Run
            story = None
            if xy is not None and 0 <= xy[0] < frame.width and 0 <= xy[1] < frame.height:
                story = frame.explain(*xy)
            return (new, pictures(frame, builtin), builtin, None, ms, source,
                    (story,) + printed)
        except ShaderRunError as exc:
            err = exc
        except Exception as exc:   # the engine's checks (StageError) and anything else
            err = engine_message(exc, shader)
        failed = candidate if candidate is not None else shader  # (its own prints, not the last
        if failed is not None:                                   # good shader's)
            printed = (failed.output, failed.output_dropped)
        if candidate is not None:
            candidate.close()
        return None, None, builtin, err, 0.0, source, (None,) + printed

    def _make_shader(self, source):
        if self.user_code:
            return SandboxShader(source, FILENAME)
        name = link.preset_name(source)
        if name is None:
            raise ShaderRunError("user code is turned off on this server: only the presets run")
        return TrustedShader(name)

    def apply(self, new, view, builtin, error, ms, source=None, extra=(None, "", 0)):
        """(session thread) Show the outcome: new images (``view``: see ``pictures``), or the
        error beside the last ones."""
        story, printed, dropped = extra
        self.printed = printed
        self.output.object = link.output_html(printed, dropped)
        if error is not None:
            if source is not None:    # this code failed: its error stays until a Run works
                self._failed = (source, error)
            self._show_error(error)
        else:
            if new is not None:
                old, self.shader, self.good_source = self.shader, new, new.source
                if old is not None and old is not new:
                    old.close()
                self._failed = None
            if view is not None:
                self.version += 1
                self.render_ms, self.story = ms, story
                show_images(self, view, ms)
                if self.on_image is not None:
                    self.on_image()
            if self._failed is not None:
                self._show_error(self._failed[1], stale=True)
            else:
                self.message.object = ""
                self.editor.annotations = []
        if self.on_change is not None and source is not None:
            self.on_change()

    def _show_error(self, err: ShaderRunError, stale: bool = False):
        where = f" (line {err.lineno})" if err.lineno and f"line {err.lineno}" not in \
            err.message else ""
        tail = ("The images are from the last code that ran without an error, not from the "
                "code in the editor: fix it and press Run." if self.shader is not None else
                "No shader has run yet.")
        label = f"Shader error{where}"
        if getattr(err, "operator", False):   # the sandbox cannot run here: not the code's fault
            label, tail = "Server problem", ("Your code is not the cause: tell whoever runs "
                                             "this server.")
        self.message.object = (
            f"<div class='pe-shader-error' role='alert' data-line='{err.lineno or ''}' "
            f"data-stale='{int(stale)}' style='color:#b42318;white-space:pre-wrap'>"
            f"<b>{label}:</b> {html.escape(err.message)}<br><i>{tail}</i></div>")
        self.editor.annotations = ([{"row": err.lineno - 1, "column": 0, "text": err.message,
                                     "type": "error"}] if err.lineno else [])

    def _sync_sites(self):
        sync_sites(self)

    def _sync_preset(self, source):
        name = link.preset_name(source)
        if name is None:
            self._custom_source = source
        value = name or CUSTOM
        if self.preset.value != value:
            self._syncing = True
            try:
                self.preset.value = value
            finally:
                self._syncing = False

    def link_query(self) -> dict:
        """The address parameter of the code last run (none for the lesson's default)."""
        source = self._last_requested
        if source is None or source == preset_source(DEFAULT_PRESET):
            self.link_note.object = ""
            return {}
        value = link.encode(source)
        self.link_note.object = (
            "" if value is not None else
            f"<i>This shader is longer than {link.LINK_SOURCE_BYTES} bytes: it is not in the "
            f"page's address. Use “download shader.py” to keep it.</i>")
        return {"shader": value} if value is not None else {}

    def close(self):
        """Session destroyed (or another lesson opened): stop the sandbox."""
        self._closed = True
        shader, self.shader = self.shader, None
        if shader is not None:
            shader.close()
        if self._worker is not None:
            self._worker.shutdown(wait=False)


# -- the lesson app's hook ------------------------------------------------------------------------
class ShaderHandle:
    """What the app holds of the editor (``views.LessonApp.extra_handle``)."""

    def __init__(self, editor, unwatch):
        self.editor, self._unwatch = editor, unwatch

    def close(self):
        self._unwatch()
        self.editor.close()

    def keep(self) -> dict:
        """What "reset lesson" carries over: the code in the editor."""
        return {"source": self.editor.current_text()}

    def query(self) -> dict:
        return self.editor.link_query()


def shader_panel(app):
    """``views.EXTRA_PANELS["shader"]`` (a lesson with ``panel = "shader"``, lesson 14): the
    editor for one session's ``LessonApp``. It renders the app's state (so the sidebar's sliders
    drive it), runs again after every new image of the app (``app.image.version``), drives the
    app's mode control from its site selector, tells a clicked pixel's story in the app's dock,
    puts its code in the app's address, starts from the code "reset lesson" kept or the
    address's ``shader=`` (else the default preset), and closes its sandbox when the app
    replaces it (another lesson opened) or the session ends (``app.close``)."""
    kept = app.extra_kept or {}
    source, problem = kept.get("source"), None
    if source is None and app.extra_query.get("shader"):
        try:
            source = link.decode(app.extra_query["shader"])
        except link.LinkError as exc:
            problem = f"address: {exc} (ignored: the editor starts with the lecture's model)"

    def clicked(kind, xy):
        if kind == "builtin":
            editor.follow(None)
            app.show_story_of(lambda x, y: app.state.frame.explain(x, y), xy,
                              " of the built-in model's image")
        else:
            what = " of your shader's image" + (" (the difference's pixel)" if kind == "diff"
                                                else "")
            editor.follow(xy)
            app.show_story_of(editor.story_of, xy, what)

    def story_follows():
        if app.story_xy is None or app.story_source != editor.story_of:
            editor.follow_xy = None       # the dock tells another story, or none
        else:
            app.update_story()

    editor = ShaderEditor(app.state, set_mode=lambda mode: setattr(app.mode, "value", mode),
                          source=source, on_click=clicked, on_change=app.sync_url,
                          on_image=story_follows)

    def new_image(event):
        if editor.state is app.state:   # (a new lesson state: this panel is on its way out)
            editor.refresh()
            if app.story_source is not None and app.story_xy is not None:
                app.update_story()

    watcher = app.image.param.watch(new_image, "version")

    def unwatch():
        try:
            app.image.param.unwatch(watcher)
        except Exception:   # already gone with the session
            pass

    app.extra_handle = ShaderHandle(editor, unwatch)
    if problem:
        app.message(problem)
    if kept:
        editor.notice.object = ("<div class='pe-shader-note'><i>“reset lesson” set the "
                                "lesson's settings again and kept your code; pick a preset to "
                                "start over.</i></div>")
    return editor.panel


def register() -> None:
    """Offer the editor to the lesson app as the workspace panel "shader"."""
    from .views import EXTRA_PANELS, WORKSPACE_PANELS

    EXTRA_PANELS["shader"] = shader_panel
    WORKSPACE_PANELS.add("shader")


register()
