"""Panel in a notebook with no network: every JavaScript and CSS file from the installed
packages, none from a CDN.

``extension()`` is ``pn.extension("codeeditor", inline=True)`` (and the three modules of the code
editor it would otherwise fetch, ``ACE_MODULES``): Panel puts BokehJS, Panel's JavaScript and
the stylesheets of the first rendering into the notebook's output. That covers the page as first
shown, but not what the kernel sends later: when a pane's content changes (the buffer view's note
under a slider, say) Panel sends the component's properties again, with its stylesheets as
references to Panel's CSS files on its CDN (panel 1.9), which a machine without network fails to
load (a console error each, and the component loses its theme). ``inline_stylesheets()`` fixes
that for every document Panel renders into: it fills Panel's per-document stylesheet cache
(``panel.state._stylesheets``, keyed by the file's address) with a ``data:`` address holding each
of Panel's own CSS files, so later updates carry the CSS itself. In VS Code Panel renders through
ipywidgets, without its inline patching: ``widget_bundle`` renders into a document filled so
before the first model is made. ``tests/test_notebook_browser.py`` proves it in
JupyterLab with every non-local request aborted, and fails if a Panel upgrade changes this.
"""
from __future__ import annotations

import weakref
from functools import lru_cache

_EXTENSION = {"loaded": False}
#: Documents whose stylesheet cache ``inline_stylesheets`` filled already.
_INLINED = weakref.WeakSet()

#: Folders of Panel's distribution whose CSS files components reference.
CSS_FOLDERS = ("css", "bundled/theme")
#: The code editor's (Ace's) modules the app uses, which Ace would fetch by address at run time:
#: the Python mode, its snippets and the default theme. They go into the page with the extension.
ACE_MODULES = ("mode-python.js", "theme-github_light_default.js", "snippets/python.js")


def extension():
    """Load Panel into this notebook page, every JS and CSS file inlined from the installed
    panel and bokeh packages (``load``: no CDN). Call it in the notebook's first cell, as
    ``pn.extension()`` is called: then the pages of ``lesson()`` share one copy (about 6 MB in a
    saved notebook). Without it, each ``lesson()`` loads its own, so a page
    still works after the browser tab was reloaded and the cells run again."""
    pn = load()
    _EXTENSION["loaded"] = True
    return pn


def ensure_extension():
    """Panel's extension for a page about to be shown (see ``extension``)."""
    if not _EXTENSION["loaded"]:
        load()


def load():
    """``pn.extension("codeeditor", inline=True)`` and Ace's modules (``ACE_MODULES``): the code
    editor of lesson 14 highlights Python without fetching anything."""
    import panel as pn

    pn.extension("codeeditor", inline=True)
    try:
        from IPython.display import publish_display_data
        from panel.io.notebook import LOAD_MIME
    except ImportError:  # not in IPython: nothing to put into a page
        return pn
    js = ace_modules_js()
    if js:
        publish_display_data({"application/javascript": js, LOAD_MIME: js})
    return pn


@lru_cache(maxsize=1)
def ace_modules_js() -> str:
    """JavaScript that defines ``ACE_MODULES`` in the page once Ace has loaded ('' if Panel
    ships no Ace)."""
    from panel.io.resources import DIST_DIR

    found = sorted(DIST_DIR.glob("bundled/aceplot/ace-builds@*/src-min-noconflict"))
    if not found:
        return ""
    body = "\n".join((found[-1] / name).read_text(encoding="utf-8") for name in ACE_MODULES
                     if (found[-1] / name).is_file())
    return ("(function define_ace_modules(tries) {\n"
            "  if (window.ace && window.ace.define) {\n" + body + "\n  } else if (tries > 0) {\n"
            "    setTimeout(function () { define_ace_modules(tries - 1) }, 100)\n  }\n"
            "})(100);")


@lru_cache(maxsize=1)
def panel_css() -> dict:
    """{path inside Panel's dist folder: ``data:text/css`` address of the file} for Panel's own
    stylesheets."""
    import base64

    from panel.io.resources import DIST_DIR

    out = {}
    for folder in CSS_FOLDERS:
        for path in sorted((DIST_DIR / folder).glob("*.css")):
            data = base64.b64encode(path.read_bytes()).decode("ascii")
            out[f"{folder}/{path.name}"] = f"data:text/css;base64,{data}"
    return out


def addresses(rel: str) -> list[str]:
    """Every address Panel writes for its file ``rel``: on its CDN or under the server's
    static path, with and without the version suffix."""
    from panel.io.resources import CDN_DIST, JS_VERSION, LOCAL_DIST

    bases = (CDN_DIST + rel, LOCAL_DIST + rel)
    return [a for base in bases for a in (base, f"{base}?v={JS_VERSION}")]


def fill(doc) -> None:
    """Point ``doc``'s stylesheet cache at the ``data:`` copies of Panel's CSS files. (Each
    stays an ``ImportedStyleSheet`` with a valid ``url``, which Panel keeps in its cache and
    passes on unchanged; one model per document, as Bokeh requires.)"""
    from bokeh.models import ImportedStyleSheet
    from panel.io.state import state

    cache = state._stylesheets.setdefault(doc, {})
    for rel, data_url in panel_css().items():
        sheet = ImportedStyleSheet(url=data_url)
        for url in addresses(rel):
            cache[url] = sheet
    _INLINED.add(doc)


def inline_stylesheets() -> int:
    """Fill the stylesheet cache of every document Panel has rendered into and this module has
    not filled yet (see the module docstring). Returns how many it filled."""
    from panel.io.state import state

    todo = [doc for doc in list(state._stylesheets.keys()) if doc not in _INLINED]
    for doc in todo:
        fill(doc)
    return len(todo)


def widget_bundle(obj, include=None, exclude=None):
    """Jupyter's display data of Panel object ``obj`` as an ipywidget (``jupyter_bokeh``), the
    way Panel shows objects in VS Code (``pn.config.comms`` "vscode" or "ipywidgets"), in a
    document whose stylesheets are the ``data:`` copies from the first rendering on."""
    from bokeh.document import Document
    from panel.io.notebook import ipywidget

    doc = Document()
    fill(doc)
    widget = ipywidget(obj, doc=doc)
    # jupyter_bokeh moves the root into a document of its own (``widget._document``), where
    # every later update is made: fill that one too, before any update.
    own = getattr(widget, "_document", None)
    if own is not None and own not in _INLINED:
        fill(own)
    return widget._repr_mimebundle_(include=include, exclude=exclude), {}
