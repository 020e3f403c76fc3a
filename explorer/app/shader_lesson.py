"""Lesson 14's shader editor: write a fragment shader in the page and see it run.

``ShaderEditor(state)`` is a self-contained component for one browser session: a code editor
(Panel's ``CodeEditor``, Ace, served from the app's own ``/static``) with the current shader, the
presets (``explorer.shaders``), Run (button, or Ctrl+Enter in the editor), where the shader runs
(per face / per vertex / per pixel = the flat / gouraud / phong modes), and three images: the
shader's result, the built-in model and their difference. An error is shown with its line (and
marked in the editor) while the last good image stays.

Safety: a visitor's shader is untrusted code. It never runs in the server's process: each session
keeps one warm ``explorer.sandbox.Sandbox`` (its own process, time and memory limits, no project
imports, no writes outside its temporary folder), and ``render(..., shader=proxy)`` calls
``SandboxShader.__call__`` (``shader_run.py``), which sends the site arrays there and checks what
comes back. A new Run starts a new sandbox with the new source (the old one is closed); a slider move reuses the
warm one. The sandbox is closed when the session is destroyed (``close``).

Responsiveness: the shader's render runs in the session's own worker thread on a twin of
the session's Scene (its own stage cache; the meshes share their arrays), so a shader that loops
for its whole 2 s costs its own session that time and no other session anything. Requests that
arrive while one is running are merged: the next render uses the newest settings.

In the lesson app it is the extra panel "shader" (``views.EXTRA_PANELS``; a lesson file asks for
it with ``panel = "shader"``, as lesson 14 does): ``shader_panel(app)`` builds it for one
session and ties it to the app (see there).

``explorer serve --no-user-code`` (environment ``EXPLORER_NO_USER_CODE=1``) turns the editor
off: it shows the presets read-only and runs them in the server (they are the project's own
files), and no visitor code is accepted.
"""
from __future__ import annotations

import html
import logging
import os
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from explorer.shaders import DEFAULT_PRESET, PRESETS, preset_source
from explorer.shaders.compare import LIT_MODES

from .shader_run import (FILENAME, SandboxShader, SceneTwin, ShaderRunError, TrustedShader,
                         engine_message, render_with_shader)

log = logging.getLogger("explorer.app.shader")

#: Environment variable that turns visitor code off (``explorer serve --no-user-code``).
NO_USER_CODE_ENV = "EXPLORER_NO_USER_CODE"
#: The heatmap's gain: 255 / 4 levels or more show white.
AMPLIFY = 4.0
SITES = {"per face (flat)": "flat", "per vertex (Gouraud)": "gouraud",
         "per pixel (Phong)": "phong"}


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


class ShaderEditor:
    """The shader editor of one session (see the module docstring). ``panel`` is the servable
    object; ``refresh()`` is called after each update of ``state`` (``shader_panel`` does it);
    ``set_mode(mode)`` (optional) lets the site selector drive the app's own mode control."""

    def __init__(self, state, set_mode=None, user_code: bool | None = None):
        import panel as pn

        from .widgets import ClickImage

        self.state = state
        self.set_mode = set_mode
        self.user_code = user_code_enabled() if user_code is None else bool(user_code)
        self.shader = None          # the last shader that ran well (SandboxShader/TrustedShader)
        self.good_source = None     # its source
        self.version = 0            # bumped with every new shader image (tests wait on it)
        self.runs = 0               # Run presses / Ctrl+Enter that were handled
        self.render_ms = 0.0
        self._syncing = False
        self._busy = False          # a render is running in its thread
        self._queued = False        # another request arrived meanwhile
        self._queued_source = None  # ... with this new source (None: the current shader)
        self._failed_source = None  # the last source that failed to load or run
        self._worker = None         # the session's render thread (in a server)
        self._closed = False
        self._twin = SceneTwin()

        W = pn.widgets
        self.preset = W.Select(label="Preset", options={t: n for n, t in PRESETS.items()},
                               value=DEFAULT_PRESET, width=260, css_classes=["pe-shader-preset"])
        self.editor = W.CodeEditor(value=preset_source(DEFAULT_PRESET), language="python",
                                   theme="github_light_default", on_keyup=False, height=430,
                                   sizing_mode="stretch_width", readonly=not self.user_code,
                                   css_classes=["pe-shader-editor"])
        self.run_button = W.Button(label="Run (Ctrl+Enter)", color="primary", width=150,
                                   align="end", css_classes=["pe-shader-run"], disabled=not self.user_code)
        self.sites = W.RadioButtonGroup(options=SITES, value=_site_value(state.mode),
                                        color="default", css_classes=["pe-shader-sites"])
        self.shader_image = ClickImage(css_classes=["pe-shader-image"], margin=(0, 5))
        self.builtin_image = ClickImage(css_classes=["pe-shader-builtin"], margin=(0, 5))
        self.diff_image = ClickImage(css_classes=["pe-shader-diff"], margin=(0, 5))
        self.message = pn.pane.HTML("", css_classes=["pe-shader-message"],
                                    sizing_mode="stretch_width")
        self.status = pn.pane.HTML("", css_classes=["pe-shader-status"],
                                   sizing_mode="stretch_width")
        self.preset.param.watch(self._on_preset, "value")
        self.editor.param.watch(self._on_commit, "value")     # Ctrl+Enter (and leaving it)
        self.run_button.on_click(lambda e: self.request(self.editor.value_input
                                                        or self.editor.value, force=True))
        self.sites.param.watch(self._on_sites, "value")
        note = ("" if self.user_code else
                "<p class='pe-shader-off'><b>User code is turned off on this server</b> "
                "(<code>explorer serve --no-user-code</code>): pick a preset to see it run.</p>")
        # The code and what it draws side by side (the edit-run loop on one screen; they wrap
        # under each other on a narrow window), the built-in model and the difference below.
        code = pn.Column(pn.Row(self.preset, self.run_button), self.editor, self.message,
                         min_width=420, sizing_mode="stretch_width",
                         styles={"flex": "1 1 420px"})
        result = pn.Column(pn.pane.Markdown("**Where it runs:**", margin=(0, 10)), self.sites,
                           "**Your shader**", self.shader_image)
        self.panel = pn.Column(
            "### Your shader",
            pn.pane.HTML(note, margin=0) if note else pn.Spacer(height=0),
            pn.FlexBox(code, result, flex_wrap="wrap", align_items="flex-start",
                       sizing_mode="stretch_width"),
            pn.FlexBox(pn.Column("**Built-in model**", self.builtin_image),
                       pn.Column(f"**Difference ×{AMPLIFY:g}** (black = equal)",
                                 self.diff_image),
                       flex_wrap="wrap"),
            self.status, sizing_mode="stretch_width", css_classes=["pe-shader-lesson"])

    # -- requests ----------------------------------------------------------------------------
    def _on_preset(self, event):
        if self._syncing:
            return
        source = preset_source(event.new)
        self._syncing = True
        try:
            self.editor.value = source
        finally:
            self._syncing = False
        self.request(source, force=True)

    def _on_commit(self, event):
        if self._syncing or not self.user_code:
            return
        self.request(event.new)

    def _on_sites(self, event):
        if self._syncing:
            return
        if self.set_mode is not None:
            self.set_mode(event.new)      # the app renders and then calls refresh()
        else:
            self.state.mode = event.new
            self.refresh()

    def refresh(self, live: bool = False):
        """The session's settings changed: render the current shader again (the first time, or
        while no shader has run yet, the editor's text — unless that text just failed)."""
        self._sync_sites()
        if self.shader is None:
            text = self.editor.value
            if text != self._failed_source:
                self.request(text, force=True)
            return
        self.request(None)

    def request(self, source: str | None, force: bool = False):
        """Run ``source`` (a new shader), or with None the current one on the current settings.
        In a server session the render runs in a thread of its own and the page is updated on
        the session's thread when it is done; outside a server (tests, scripts) right away."""
        if self._closed:
            return
        if source is not None and not force and source == self.good_source and \
                self.shader is not None:
            return    # committed again unchanged (e.g. the editor lost focus)
        if source is not None:
            self.runs += 1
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

    # -- the work ----------------------------------------------------------------------------
    def _prepare(self, source):
        """Snapshot of everything a render needs, taken on the session's thread."""
        st = self.state
        builtin = st.frame if st.frame is not None and st.frame.mode == st.mode else None
        if builtin is None and st.mode in LIT_MODES:
            builtin = st.render()
        scene = self._twin.snapshot(st.scene)
        return (source, scene, st.camera, st.mode, int(st.size), st.specular, builtin)

    def compute(self, source, scene, camera, mode, size, specular, builtin):
        """(worker thread) Load ``source`` if given and render: returns the outcome for
        ``apply``: (new shader or None, frame or None, builtin, error or None, ms, source)."""
        new = None
        shader = self.shader
        try:
            if source is not None:
                new = self._make_shader(source).start()
                shader = new
            if shader is None:
                return new, None, builtin, None, 0.0, source
            t0 = time.perf_counter()
            frame = render_with_shader(scene, camera, mode, size, specular, shader)
            ms = (time.perf_counter() - t0) * 1e3
            return new, pictures(frame, builtin), builtin, None, ms, source
        except ShaderRunError as exc:
            err = exc
        except Exception as exc:   # the engine's checks (StageError) and anything else
            err = engine_message(exc, shader)
        if new is not None:
            new.close()
        return None, None, builtin, err, 0.0, source

    def _make_shader(self, source):
        if self.user_code:
            return SandboxShader(source, FILENAME)
        name = next((n for n in PRESETS if preset_source(n) == source), None)
        if name is None:
            raise ShaderRunError("user code is turned off on this server: only the presets run")
        return TrustedShader(name)

    def apply(self, new, view, builtin, error, ms, source=None):
        """(session thread) Show the outcome: new images (``view``: see ``pictures``), or the
        error beside the last ones."""
        import panel as pn

        with pn.io.hold():
            if error is not None:
                if source is not None:
                    self._failed_source = source
                self._show_error(error)
                return
            if new is not None:
                old, self.shader, self.good_source = self.shader, new, new.source
                if old is not None and old is not new:
                    old.close()
            if view is None:
                if self.state.mode not in LIT_MODES:
                    self.message.object = (
                        "<div class='pe-shader-note'>The shader runs where the mode shades: "
                        "choose per face, per vertex or per pixel above (the "
                        f"{html.escape(self.state.mode)} mode is unlit).</div>")
                return
            self.version += 1
            self.render_ms = ms
            for img, url in ((self.shader_image, view["shader"]),
                             (self.builtin_image, view["builtin"]),
                             (self.diff_image, view["diff"])):
                img.src = url
                img.version = self.version
            self.message.object = ""
            self.editor.annotations = []
            mode, worst, n_diff = view["mode"], view["worst"], view["n_diff"]
            self.status.object = (
                f"<div class='pe-shader-status-line' data-version='{self.version}' "
                f"data-runs='{self.runs}' data-mode='{mode}' "
                f"data-max-levels='{worst}'>shader render {ms:.0f} ms, {mode} "
                f"({SITE_WORDS[mode]}); "
                + (f"differs from the built-in model at {n_diff} of {view['covered']} pixels, "
                   f"by up to {worst} levels" if n_diff else
                   "identical to the built-in model") + "</div>")

    def _show_error(self, err: ShaderRunError):
        where = f" (line {err.lineno})" if err.lineno and f"line {err.lineno}" not in \
            err.message else ""
        self.message.object = (
            f"<div class='pe-shader-error' role='alert' data-line='{err.lineno or ''}' "
            f"style='color:#b42318;white-space:pre-wrap'><b>"
            f"{'Server problem' if err.operator else 'Shader error' + where}:</b> "
            f"{html.escape(err.message)}<br><i>The images below are from the last shader that "
            f"ran.</i></div>")
        self.editor.annotations = ([{"row": err.lineno - 1, "column": 0, "text": err.message,
                                     "type": "error"}] if err.lineno else [])

    def _sync_sites(self):
        value = _site_value(self.state.mode)
        if value is not None and self.sites.value != value:
            self._syncing = True
            try:
                self.sites.value = value
            finally:
                self._syncing = False

    def close(self):
        """Session destroyed: stop the sandbox."""
        self._closed = True
        shader, self.shader = self.shader, None
        if shader is not None:
            shader.close()
        if self._worker is not None:
            self._worker.shutdown(wait=False)


SITE_WORDS = {"flat": "per face", "gouraud": "per vertex", "phong": "per pixel"}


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


def _site_value(mode: str):
    return mode if mode in LIT_MODES else None


# -- the lesson app's hook ------------------------------------------------------------------------
def shader_panel(app):
    """``views.EXTRA_PANELS["shader"]`` (a lesson with ``panel = "shader"``, lesson 14): the
    editor for one session's ``LessonApp``. It renders the app's state (so the sidebar's sliders
    drive it), runs again after every new image of the app (``app.image.version``), drives the
    app's mode control from its site selector, and closes its sandbox when the lesson's panel is
    replaced (another lesson opened) or the session ends."""
    import panel as pn

    editor = ShaderEditor(app.state, set_mode=lambda mode: setattr(app.mode, "value", mode))
    watchers = []

    def close(*_):
        for obj, w in watchers:
            try:
                obj.param.unwatch(w)
            except Exception:   # already gone with the session
                pass
        watchers.clear()
        editor.close()

    def new_image(event):
        if editor.state is not app.state:    # a new lesson state: this panel is on its way out
            return
        editor.refresh()

    def panels_changed(event):
        if editor.panel not in (event.new or []):
            close()

    watchers.append((app.image, app.image.param.watch(new_image, "version")))
    watchers.append((app.extra, app.extra.param.watch(panels_changed, "objects")))
    doc = pn.state.curdoc
    if doc is not None and doc.session_context is not None:
        pn.state.on_session_destroyed(close)
    editor.close_panel = close
    return editor.panel


def register() -> None:
    """Offer the editor to the lesson app as the extra panel "shader"."""
    from .views import EXTRA_PANELS

    EXTRA_PANELS["shader"] = shader_panel


register()
