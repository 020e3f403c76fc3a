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
(``panel.state._stylesheets``, keyed by the file's address) with the text of each of Panel's own
CSS files, so later updates carry the CSS itself. ``tests/test_notebook_browser.py`` proves it in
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
    """{path inside Panel's dist folder: CSS text} of Panel's own stylesheets."""
    from panel.io.resources import DIST_DIR

    out = {}
    for folder in CSS_FOLDERS:
        for path in sorted((DIST_DIR / folder).glob("*.css")):
            out[f"{folder}/{path.name}"] = path.read_text(encoding="utf-8")
    return out


def addresses(rel: str) -> list[str]:
    """Every address Panel writes for its file ``rel``: on its CDN or under the server's
    static path, with and without the version suffix."""
    from panel.io.resources import CDN_DIST, JS_VERSION, LOCAL_DIST

    bases = (CDN_DIST + rel, LOCAL_DIST + rel)
    return [a for base in bases for a in (base, f"{base}?v={JS_VERSION}")]


def inline_stylesheets() -> int:
    """Point every rendered document's stylesheet cache at inline copies of Panel's CSS (see
    the module docstring). Returns the number of documents changed."""
    from bokeh.models import InlineStyleSheet
    from panel.io.state import state

    caches = getattr(state, "_stylesheets", None)
    if caches is None:
        return 0
    changed = 0
    for doc in list(caches.keys()):
        if doc in _INLINED:
            continue
        cache = caches[doc]
        for rel, css in panel_css().items():
            sheet = InlineStyleSheet(css=css)  # (one per document: a model has one owner)
            for url in addresses(rel):
                cache[url] = sheet
        _INLINED.add(doc)
        changed += 1
    return changed
