"""The pixel inspector: ``story_html(story)`` turns ``Frame.explain(x, y)`` (a ``PixelStory``) into
HTML for the page's pixel dock — for the visible fragment, at each shading site, every dot
product and term per light (what a student compares first), then the vectors l, h, r and I,
the fragments that reached the pixel with their depth-test verdicts, and the visible fragment.

The blocks sit side by side as far as the dock is wide and wrap under each other; each table
is narrow enough for a 1280-pixel window (the dot products and the vectors are two tables), so
nothing hides behind a sideways scroll bar. Numbers are printed with ``fmt`` (4 decimals), the
same function the browser tests use to find them in the page.
"""
from __future__ import annotations

import html

import numpy as np


def fmt(v) -> str:
    """A number or vector as text: 4 decimals, vectors in parentheses."""
    a = np.asarray(v, dtype=float).ravel()
    if a.size == 1:
        return f"{a[0]:.4f}"
    return "(" + ", ".join(f"{c:.4f}" for c in a) + ")"


def _swatch(rgb) -> str:
    r, g, b = (int(round(255 * min(max(c, 0.0), 1.0))) for c in rgb)
    return (f'<span style="display:inline-block;width:0.9em;height:0.9em;border:1px solid #888;'
            f'background:rgb({r},{g},{b});vertical-align:middle"></span>')


def _table(head, rows, cls="") -> str:
    th = "".join(f"<th>{h}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return (f'<table class="pe-table {cls}"><thead><tr>{th}</tr></thead>'
            f"<tbody>{body}</tbody></table>")


STORY_CSS = """
.pe-table {border-collapse:collapse;font-size:12px}
.pe-table td, .pe-table th {border:1px solid #ccc;padding:1px 5px;text-align:left;
  font-family:monospace;white-space:nowrap}
.pe-table th {background:#f0f0f0;font-family:inherit}
.pe-off td {color:#888}
.pe-h {font-size:13px;font-weight:600;margin:4px 0 2px}
.pe-blocks {display:flex;flex-wrap:wrap;gap:4px 22px;align-items:flex-start}
.pe-block {min-width:0}
.pe-line {font-size:13px;margin:0 0 4px}
"""


def _light_name(li, off) -> str:
    i = li["light"]
    return f"{i} (off)" if i in off else str(i)


def _site_block(s, off) -> str:
    weight = f", weight {s['weight']:.4f}" if "weight" in s else ""
    out = [f"<div class='pe-block pe-site'><div class='pe-h'>Shading site: "
           f"{html.escape(str(s['site']))}{weight}</div>",
           f"<div class='pe-line'>P {fmt(s['P'])} &nbsp; n {fmt(s['n'])} &nbsp; v {fmt(s['v'])}"]
    if "ambient" in s:
        out.append(f" &nbsp; ambient k<sub>a</sub>I<sub>a</sub>C {fmt(s['ambient'])}")
    out.append("</div>")
    lights = s["lights"]
    if not lights:
        out.append("<p>No light is on: only the ambient term.</p>")
    elif "n.l" in lights[0]:    # the built-in model: its dot products and terms first
        rows = [[_light_name(li, off), html.escape(li["type"].replace("Light", "")),
                 fmt(li["n.l"]), fmt(li["n.h"]), fmt(li["v.r"]), fmt(li["diffuse"]),
                 fmt(li["specular"])] for li in lights]
        out.append(_table(["light", "type", "n·l", "n·h", "v·r", "diffuse", "specular"],
                          rows, "pe-lights"))
    vectors = [[_light_name(li, off), fmt(li["l"]), fmt(li["h"]), fmt(li["r"]), fmt(li["I"])]
               for li in lights]
    if vectors:
        out.append(_table(["light", "l", "h", "r = 2(n·l)n − l", "I"], vectors,
                          "pe-vectors"))
    if "shader_rgb" in s:
        out.append(f"<div class='pe-line'>your shader returned {fmt(s['shader_rgb'])} "
                   f"{_swatch(s['shader_rgb'])}</div>")
    out.append("</div>")
    return "".join(out)


def _fragments_block(story) -> str:
    out = ["<div class='pe-block'><div class='pe-h'>Fragments (draw order)</div>"]
    if not story.fragments:
        out.append("<p>No fragment reached this pixel: background.</p>")
    else:
        rows = [[str(f["face"]), html.escape(str(f["mesh"])), f"{f['depth']:.9f}",
                 html.escape(f["verdict"])] for f in story.fragments]
        out.append(_table(["face", "mesh", "depth", "depth test"], rows, "pe-fragments"))
    out.append("</div>")
    return "".join(out)


def _visible_block(v) -> str:
    rows = [["face", f"<span class='pe-face'>{v['face']}</span>"],
            ["mesh", html.escape(v["mesh"])], ["bary", fmt(v["bary"])],
            ["depth", f"{v['depth']:.9f}"], ["side", "front" if v["front"] else "back"],
            ["position (world)", fmt(v["position"])], ["normal (world)", fmt(v["normal"])]]
    return ("<div class='pe-block'><div class='pe-h'>Visible fragment</div>"
            + _table(["", ""], rows, "pe-visible-table") + "</div>")


def _terms_block(story) -> str:
    rows = [[html.escape(k), f"<span class='pe-term' data-term='{html.escape(k)}'>{fmt(t)}"
             f"</span>"] for k, t in story.terms.items()]
    return ("<div class='pe-block'><div class='pe-h'>Terms at this pixel (as the engine "
            "computed them)</div>" + _table(["term", "RGB"], rows, "pe-terms") + "</div>")


def story_html(story, off=()) -> str:
    """HTML for a ``PixelStory`` (pixel (x, y): column x, row y from the top). ``off``: the
    numbers of the lights that are switched off (shown as such; they keep their numbers)."""
    off = set(off)
    out = [f'<div class="pe-story" data-x="{story.x}" data-y="{story.y}">',
           f"<div class='pe-line'><b>Pixel ({story.x}, {story.y})</b> — mode "
           f"{html.escape(story.mode)}"]
    if story.rgb8 is not None:
        out.append(f" — colour {_swatch(story.color)} {fmt(story.color)} → rgb8 "
                   f"<span class='pe-rgb8'>{story.rgb8}</span>")
    out.append("</div>")
    if story.note:
        out.append(f"<div class='pe-line'><i>{html.escape(story.note)}</i></div>")
    out.append("<div class='pe-blocks'>")
    out += [_site_block(s, off) for s in story.sites]
    if story.terms:
        out.append(_terms_block(story))
    out.append(_fragments_block(story))
    if story.visible:
        out.append(_visible_block(story.visible))
    out.append("</div></div>")
    return "".join(out)
