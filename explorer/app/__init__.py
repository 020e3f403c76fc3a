"""The lesson app (Panel): ``create_app()`` builds one session's page.

    panel serve app.py          # or: explorer serve --port 5006

Modules: ``lessons`` (lesson files: Markdown + TOML front matter), ``state`` (per-session
LessonState owning its Scene), ``checks`` (answers computed from the engine), ``views`` (the
page and its callbacks), ``inspector`` (pixel story as HTML), ``lobe`` (cos^n plot),
``widgets`` (a pixel-exact clickable image).
"""
from __future__ import annotations

import threading

_SESSIONS = {"count": 0}
_LOCK = threading.Lock()


def create_app(lesson: str | None = None):
    """The servable page of one session. ``lesson``: lesson name (file stem); default: the
    ``?lesson=`` URL argument, else $EXPLORER_LESSON (``explorer serve --lesson``), else the
    first lesson."""
    import os

    import panel as pn

    from .views import LessonApp

    if lesson is None:
        args = pn.state.session_args or {}
        raw = args.get("lesson", [b""])[0]
        lesson = raw.decode("utf-8", "replace") if isinstance(raw, bytes) else str(raw)
        lesson = lesson or os.environ.get("EXPLORER_LESSON") or None
    app = LessonApp(lesson)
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
