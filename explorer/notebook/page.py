"""A lesson's page inline in a notebook: ``lesson("08-phong-specular", ks=0.8)``.

The page is the lesson app's own (``explorer.app.views.LessonApp``: the same controls, views and
callbacks; no second UI). Only its frame differs: the app serves it in a page template with a
sidebar, which does not belong inside a notebook cell, so the template's sidebar and main column
are laid out side by side in a plain Panel row.

Offline: Panel's notebook extension is loaded with its JavaScript and CSS inlined from the
installed panel and bokeh packages, and the page's later updates carry their CSS too (see
``offline``): nothing is fetched from a CDN. Moving a slider goes to the kernel over Jupyter's
comms (Panel's own in JupyterLab and Notebook 7, through the ``@pyviz/jupyterlab_pyviz``
extension the panel package installs; in VS Code Panel switches to ipywidgets, which needs
``jupyter_bokeh``); the kernel renders and sends the new picture back.
"""
from __future__ import annotations

import numbers
import re

from panel.viewable import Viewer

from .offline import ensure_extension, inline_stylesheets, widget_bundle

#: The lesson's settings a notebook may give, as the app's address names them
#: (``explorer.app.urlstate``), with longer spellings accepted too.
ALIASES = {"tessellation": "tess", "azimuth": "az", "elevation": "el", "distance": "dist",
           "colour": "color"}


def lesson_names() -> list[str]:
    """The names of the lessons (file stems of ``lessons/*.md``), in order."""
    from explorer.app.lessons import lesson_names as names

    return names()


def resolve_name(name) -> str:
    """A lesson name from its file stem (``"08-phong-specular"``), its number (``8``, ``"08"``)
    or a unique part of its name (``"blinn"``); ValueError listing the lessons otherwise."""
    names = lesson_names()
    if not names:
        raise ValueError("no lesson files found (lessons/*.md)")
    if name is None:
        return names[0]
    text = str(name).strip()
    if text in names:
        return text
    if re.fullmatch(r"\d+", text):
        hits = [n for n in names if re.match(rf"0*{int(text)}\D", n)]
    else:
        hits = [n for n in names if text.lower() in n.lower()]
    if len(hits) == 1:
        return hits[0]
    why = f"matches {', '.join(hits)}" if hits else "is not one of them"
    raise ValueError(f"lesson {name!r} {why}; lessons: {', '.join(names)}")


def _text(key: str, value) -> str:
    """A keyword argument's value as the app's address writes it."""
    from explorer.app import urlstate
    from explorer.app.state import LightSpec

    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        raise ValueError(f"{key}={value!r}: give a number or text, not True/False")
    if key == "lights":
        specs = [v if isinstance(v, (LightSpec, str)) else LightSpec.from_light(v)
                 for v in value]
        return ";".join(urlstate.lights_text([s]) if isinstance(s, LightSpec) else s
                        for s in specs)
    if key == "size" and not isinstance(value, numbers.Real):
        w, h = value
        if w != h:
            raise ValueError(f"size={value!r}: the lesson's images are square; give one side")
        value = w
    if isinstance(value, numbers.Real):
        return urlstate.num(value)
    return urlstate.vec(value)


def state_query(name: str, state: dict) -> dict:
    """The app's address parameters for keyword arguments ``state``, each value checked the
    way the app checks its address (ValueError naming every bad one)."""
    from explorer.app import urlstate
    from explorer.app.lessons import load_lesson
    from explorer.app.state import LessonState

    keys = urlstate.KEYS[1:]
    query = {}
    for key, value in state.items():
        k = ALIASES.get(key, key)
        if k not in keys:
            raise TypeError(f"lesson() got an unknown setting {key!r}; settings: "
                            f"{', '.join(keys)} (or {', '.join(ALIASES)})")
        query[k] = _text(k, value)
    _, problems = urlstate.apply_query(LessonState.from_lesson(load_lesson(name)), query)
    if problems:
        raise ValueError(f"lesson {name!r}: " + "; ".join(problems))
    return query


def inline_layout(layout):
    """The app's page for a notebook cell: a template's sidebar and main column side by side
    (any other Panel object as it is)."""
    import panel as pn

    if not isinstance(layout, pn.template.BaseTemplate):
        return layout
    width = getattr(layout, "sidebar_width", 310)
    sidebar = pn.Column(*layout.sidebar, width=width, css_classes=["pe-sidebar"])
    main = pn.Column(*layout.main, sizing_mode="stretch_width", scroll=True,
                     css_classes=["pe-main"])
    return pn.Row(sidebar, main, sizing_mode="stretch_width", css_classes=["pe-notebook-page"])


class LessonPage(Viewer):
    """A lesson's page in a notebook, a Panel object: it displays as a cell's result (or with
    ``display(page)``), and ``.servable()`` and ``.show()`` work. (Put inside another Panel
    layout it displays too, but then its later updates would ask Panel's CDN for stylesheets:
    ``offline.inline_stylesheets`` runs when the page itself is displayed.) ``app`` is the
    ``LessonApp``, ``state`` its ``LessonState`` (``frame`` the picture on the page),
    ``settings`` what ``lesson()`` was given; ``close()`` releases it."""

    def __init__(self, app, settings: dict):
        super().__init__()
        self.app, self.settings = app, dict(settings)
        self.layout = inline_layout(app.layout)

    def __panel__(self):
        return self.layout

    def _repr_mimebundle_(self, include=None, exclude=None):
        import panel as pn

        if pn.config.comms in ("vscode", "ipywidgets"):  # VS Code: an ipywidget
            return widget_bundle(self.layout, include, exclude)
        bundle = super()._repr_mimebundle_(include, exclude)
        inline_stylesheets()  # the document now exists: its later updates carry their CSS
        return bundle

    @property
    def lesson_name(self) -> str:
        return self.app.lesson.name if self.app.lesson else ""

    @property
    def state(self):
        return self.app.state

    @property
    def frame(self):
        return self.app.state.frame

    def close(self):
        self.app.close()

    def __repr__(self):
        args = "".join(f", {k}={v!r}" for k, v in self.settings.items())
        return f"lesson({self.lesson_name!r}{args})"

    __str__ = __repr__


def lesson(name=None, **state):
    """Lesson ``name``'s page, inline: the app's controls, final image, buffer view, pixel
    inspector, reference, stage timings and lobe, live (every control runs the engine in this
    kernel).

    ``name``: the file stem (``"08-phong-specular"``), the lesson's number (``8``) or a unique
    part of its name (``"blinn"``); default the first lesson. ``state``: the settings the page
    opens with on top of the lesson's own, as in a link to the app — ``ks=0.8, n=128``,
    ``mode="gouraud"``, ``scene="torus"``, ``tessellation=12``, ``specular="phong"``,
    ``color=(0.2, 0.4, 0.9)``, ``ambient=0.3``, ``lights=[DirectionalLight(...), ...]`` (or the
    address's text), ``azimuth``, ``elevation``, ``distance``, ``fov``, ``size=256``,
    ``buffer="specular"``. A bad name or value raises ValueError naming it."""
    resolved = resolve_name(name)
    query = state_query(resolved, state)
    ensure_extension()  # (before the page is built and shown)
    from explorer.app import shader_lesson  # noqa: F401 (registers lesson 14's "shader" panel)
    from explorer.app.views import LessonApp

    app = LessonApp(resolved, query=query or None)
    wanted = query.get("buffer")
    if wanted is not None and app.buffer_select.value != wanted:
        options = ", ".join(app.buffer_select.options)
        app.close()
        raise ValueError(f"lesson {resolved!r}: no buffer {wanted!r}; buffers: {options}")
    if app.alert.visible:  # the app could not open the lesson as asked: say so here
        text = app.alert.object
        app.close()
        raise ValueError(f"lesson {resolved!r}: {text}")
    return LessonPage(app, state)
