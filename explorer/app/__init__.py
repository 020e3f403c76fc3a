"""The lesson app (Panel): ``create_app()`` builds one session's page.

    panel serve app.py          # or: explorer serve --port 5006

Modules: ``lessons`` (lesson files: Markdown + TOML front matter), ``state`` (per-session
LessonState owning its Scene), ``checks`` (answers computed from the engine), ``views`` (one
session's page, ``LessonApp``, made of ``controls`` — the sidebar —, ``page`` — the panes and
their layout —, ``panes`` — what they show, when — and ``lessoncard`` — the picker with the
50-minute lab path, the lesson text, the checks), ``bufferview`` (a buffer as a picture),
``inspector`` (pixel story as HTML), ``lobe`` (cos^n plot), ``urlstate`` (the address),
``widgets`` (a pixel-exact clickable image), lesson 14's ``shader_lesson`` / ``shader_view``
/ ``shader_link`` (the editor, its look, its code in the address) and ``shader_run`` (running
a visitor's shader in its sandbox).
"""
from __future__ import annotations

import threading

_SESSIONS = {"count": 0}
_LOCK = threading.Lock()


def create_app(lesson: str | None = None):
    """The servable page of one session. ``lesson``: lesson name (file stem); default: the
    ``?lesson=`` URL argument, else $EXPLORER_LESSON (``explorer serve --lesson``), else the
    first lesson. The address's other parameters (``&ks=0.8&n=64``, see ``urlstate``) set the
    controls, and the address follows every change, so it can be shared as a link."""
    import os

    import panel as pn

    from . import shader_lesson  # noqa: F401 (registers the "shader" panel of lesson 14)
    from .views import LessonApp

    args = pn.state.session_args or {}
    query = {}
    for key, values in args.items():  # the address's other keys: the controls (urlstate)
        raw = values[-1] if values else b""
        query[key] = raw.decode("utf-8", "replace") if isinstance(raw, bytes) else str(raw)
    if lesson is None:
        lesson = query.get("lesson") or os.environ.get("EXPLORER_LESSON") or None
    query.pop("lesson", None)
    app = LessonApp(lesson, query=query or None)
    if pn.state.curdoc is not None:
        with _LOCK:
            _SESSIONS["count"] += 1

        def destroyed(session_context, app=app):
            app.close()
            with _LOCK:
                _SESSIONS["count"] -= 1
                last = _SESSIONS["count"] <= 0
            if last:  # the VTK render windows are shared by all sessions: close with the last
                try:
                    from explorer import reference
                    reference.close_all()
                except Exception:
                    pass
        pn.state.on_session_destroyed(destroyed)
    return app.layout
