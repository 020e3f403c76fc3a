"""What lesson 14's editor looks like: its widgets, their layout, and the images it shows.

The editor is a workspace (``page.py``): the code and what it draws share the first screen —
the code on the left (preset menu, Run, the editor, the error, what the shader printed, download
and open), where the shader runs and its image on the right; the built-in model and the
difference under them. ``build_editor_widgets(editor, source)`` makes them for a
``shader_lesson.ShaderEditor``; ``show_images`` puts a render's pictures up; ``sync_sites``
keeps the site selector true to the mode.
"""
from __future__ import annotations

import html

import panel as pn

from explorer.shaders import PRESETS
from explorer.shaders.compare import LIT_MODES

#: The heatmap's gain: 255 / 4 levels or more show white.
AMPLIFY = 4.0
#: The site selector: its labels and the mode each runs the shader in, and back.
SITES = {"per face": "flat", "per vertex": "gouraud", "per pixel": "phong"}
SITE_WORDS = {"flat": "per face", "gouraud": "per vertex", "phong": "per pixel"}
#: The preset menu's entry for code that is no preset.
CUSTOM = "custom"
#: How tall the code editor is (it and the image beside it fit a 1280x800 window).
EDITOR_HEIGHT = 430
MARKDOWN = "p { margin: 0.2em 0; font-size: 0.9rem; }"


def _label(text, **kw):
    return pn.pane.Markdown(text, margin=(0, 10), stylesheets=[MARKDOWN], **kw)


def build_editor_widgets(ed, source: str) -> None:
    """The widgets of ``ed`` (a ShaderEditor), their watchers, and ``ed.panel``."""
    from .shader_link import preset_name
    from .widgets import ClickImage

    W = pn.widgets
    options = {"your own code": CUSTOM, **{t: n for n, t in PRESETS.items()}}
    ed.preset = W.Select(label="Preset", options=options, value=preset_name(source) or CUSTOM,
                         width=250, css_classes=["pe-shader-preset"])
    if ed.preset.value == CUSTOM:
        ed._custom_source = source
    ed.editor = W.CodeEditor(value=source, language="python", theme="github_light_default",
                             on_keyup=False, height=EDITOR_HEIGHT, sizing_mode="stretch_width",
                             readonly=not ed.user_code, css_classes=["pe-shader-editor"])
    ed.run_button = W.Button(label="Run (Ctrl+Enter)", color="primary", width=150,
                             align="end", css_classes=["pe-shader-run"],
                             disabled=not ed.user_code)
    ed.download = W.FileDownload(callback=ed.download_source, filename="shader.py",
                                 label="download shader.py", embed=False, width=150,
                                 css_classes=["pe-shader-download"],
                                 description="the code in the editor, as a file")
    ed.open_file = W.FileInput(accept=".py", multiple=False, css_classes=["pe-shader-open"],
                               width=230, disabled=not ed.user_code,
                               description="open a shader file (.py) in the editor and run it")
    ed.sites = W.RadioButtonGroup(options=SITES, value=site_value(ed.state.mode) or "phong",
                                  color="default", css_classes=["pe-shader-sites"])
    ed.sites_note = pn.pane.HTML("", css_classes=["pe-shader-sites-note"], visible=False,
                                 width=384, styles={"font-size": "13px", "color": "#8a4b00"})
    ed.shader_image = ClickImage(css_classes=["pe-shader-image"], margin=(0, 5))
    ed.builtin_image = ClickImage(css_classes=["pe-shader-builtin"], margin=(0, 5))
    ed.diff_image = ClickImage(css_classes=["pe-shader-diff"], margin=(0, 5))
    ed.message = pn.pane.HTML("", css_classes=["pe-shader-message"], sizing_mode="stretch_width")
    ed.notice = pn.pane.HTML("", css_classes=["pe-shader-notice"], sizing_mode="stretch_width")
    ed.output = pn.pane.HTML("", css_classes=["pe-shader-output-pane"],
                             sizing_mode="stretch_width")
    ed.status = pn.pane.HTML("", css_classes=["pe-shader-status"], sizing_mode="stretch_width")
    ed.link_note = pn.pane.HTML("", css_classes=["pe-shader-link-note"],
                                sizing_mode="stretch_width")
    ed.preset.param.watch(ed._on_preset, "value")
    ed.editor.param.watch(ed._on_commit, "value")     # Ctrl+Enter (and leaving it)
    ed.run_button.on_click(ed._on_run)
    ed.open_file.param.watch(ed._on_file, "value")
    ed.sites.param.watch(ed._on_sites, "value")
    for kind, img in (("shader", ed.shader_image), ("builtin", ed.builtin_image),
                      ("diff", ed.diff_image)):
        img.param.watch(lambda e, kind=kind: ed._clicked(kind, e), "clicked")
    ed.panel = _layout(ed, AMPLIFY)
    sync_sites(ed)


def _layout(ed, amplify):
    off = ("" if ed.user_code else
           "<p class='pe-shader-off'><b>User code is turned off on this server</b> "
           "(<code>explorer serve --no-user-code</code>): pick a preset to see it run.</p>")
    code = pn.Column(pn.Row(ed.preset, ed.run_button), ed.editor, ed.notice, ed.message,
                     ed.output,
                     pn.Row(ed.download, ed.open_file), ed.link_note,
                     min_width=400, sizing_mode="stretch_width", styles={"flex": "1 1 400px"},
                     css_classes=["pe-shader-code"])
    result = pn.Column(_label("**Where it runs** (the mode: flat, Gouraud, Phong):"), ed.sites,
                       ed.sites_note,
                       _label("**Your shader** (click a pixel)"), ed.shader_image,
                       css_classes=["pe-shader-result"])
    return pn.Column(
        pn.pane.HTML(off, margin=0) if off else pn.Spacer(height=0),
        pn.FlexBox(code, result, flex_wrap="wrap", align_items="flex-start",
                   sizing_mode="stretch_width"),
        pn.FlexBox(pn.Column(_label("**Built-in model** (the engine's own shading)"),
                             ed.builtin_image),
                   pn.Column(_label(f"**Difference ×{amplify:g}** (black = equal)"),
                             ed.diff_image),
                   flex_wrap="wrap"),
        ed.status, sizing_mode="stretch_width", css_classes=["pe-shader-lesson"])


def show_images(ed, view, ms) -> None:
    """Put a render's pictures (``shader_lesson.pictures``) and its status line up."""
    with pn.io.hold():
        for img, url in ((ed.shader_image, view["shader"]), (ed.builtin_image, view["builtin"]),
                         (ed.diff_image, view["diff"])):
            img.param.update(src=url, version=ed.version)
        mode, worst, n_diff = view["mode"], view["worst"], view["n_diff"]
        ed.status.object = (
            f"<div class='pe-shader-status-line' data-version='{ed.version}' "
            f"data-runs='{ed.runs}' data-mode='{mode}' "
            f"data-max-levels='{worst}'>shader render {ms:.0f} ms, {mode} "
            f"({SITE_WORDS[mode]}); "
            + (f"differs from the built-in model at {n_diff} of {view['covered']} pixels, "
               f"by up to {worst} levels" if n_diff else
               "identical to the built-in model") + "</div>")


def site_value(mode: str):
    return mode if mode in LIT_MODES else None


def sync_sites(ed) -> None:
    """The site selector shows the mode's sites; in an unlit mode it is disabled and says why
    (no shading sites: no shader runs)."""
    mode = ed.state.mode
    value = site_value(mode)
    ed._syncing = True
    try:
        if value is not None and ed.sites.value != value:
            ed.sites.value = value
        ed.sites.disabled = value is None
        ed.sites_note.visible = value is None
        ed.sites_note.object = (
            "" if value is not None else
            f"<i>No shader runs in {html.escape(mode)} mode: the unlit modes paint a colour "
            f"without any lighting, so they have no shading sites. Choose flat, gouraud or "
            f"phong in the sidebar's Mode to run it.</i>")
    finally:
        ed._syncing = False
