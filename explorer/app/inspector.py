"""The pixel inspector: ``story_html(story)`` turns ``Frame.explain(x, y)`` (a ``PixelStory``) into
an HTML table — every fragment that reached the pixel with its depth-test verdict, then for the
visible one n, l, v, h, r, each dot product and each term, per light and per shading site.

Numbers are printed with ``fmt`` (4 decimals), the same function the browser tests use to find
them in the page.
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
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return (f'<table class="pe-table {cls}" style="border-collapse:collapse;font-size:12px">'
            f"<thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>")


STYLE = """<style>
.pe-table td, .pe-table th {border:1px solid #ccc;padding:1px 5px;text-align:left;
  font-family:monospace;white-space:nowrap}
.pe-table th {background:#f0f0f0}
.pe-visible {background:#e6f4e6}
.pe-h {font-size:13px;font-weight:600;margin:8px 0 2px}
</style>"""


def story_html(story) -> str:
    """HTML for a ``PixelStory`` (pixel (x, y): column x, row y from the top)."""
    out = [STYLE, f'<div class="pe-story" data-x="{story.x}" data-y="{story.y}">',
           f"<b>Pixel ({story.x}, {story.y})</b> — mode {html.escape(story.mode)}"]
    if story.rgb8 is not None:
        out.append(f" — colour {_swatch(story.color)} {fmt(story.color)} → rgb8 "
                   f"<span class='pe-rgb8'>{story.rgb8}</span>")
    out.append("<h4 class='pe-h'>Fragments (draw order)</h4>")
    if not story.fragments:
        out.append("<p>No fragment reached this pixel: background.</p>")
    else:
        rows = []
        for f in story.fragments:
            rows.append([str(f["face"]), html.escape(str(f["mesh"])), f"{f['depth']:.9f}",
                         html.escape(f["verdict"])])
        out.append(_table(["face", "mesh", "depth", "depth test"], rows, "pe-fragments"))
    v = story.visible
    if v:
        out.append("<h4 class='pe-h'>Visible fragment</h4>")
        out.append(_table(["face", "mesh", "bary", "depth", "side", "position (world)",
                           "normal (world)"],
                          [[f"<span class='pe-face'>{v['face']}</span>", html.escape(v["mesh"]),
                            fmt(v["bary"]), f"{v['depth']:.9f}",
                            "front" if v["front"] else "back", fmt(v["position"]),
                            fmt(v["normal"])]], "pe-visible-table"))
    if story.note:
        out.append(f"<p><i>{html.escape(story.note)}</i></p>")
    for s in story.sites:
        weight = f", weight {s['weight']:.4f}" if "weight" in s else ""
        out.append(f"<h4 class='pe-h'>Shading site: {html.escape(str(s['site']))}"
                   f"{weight}</h4>")
        out.append(f"<div>P {fmt(s['P'])} &nbsp; n {fmt(s['n'])} &nbsp; v {fmt(s['v'])} &nbsp; "
                   f"ambient k<sub>a</sub>I<sub>a</sub>C {fmt(s['ambient'])}</div>")
        rows = []
        for li in s["lights"]:
            rows.append([str(li["light"]), html.escape(li["type"]), fmt(li["l"]), fmt(li["h"]),
                         fmt(li["r"]), fmt(li["I"]), fmt(li["n.l"]), fmt(li["n.h"]),
                         fmt(li["v.r"]), fmt(li["diffuse"]), fmt(li["specular"])])
        if rows:
            out.append(_table(["light", "type", "l", "h", "r = 2(n·l)n − l", "I", "n·l", "n·h",
                               "v·r", "diffuse", "specular"], rows, "pe-lights"))
        else:
            out.append("<p>No light is on: only the ambient term.</p>")
    if story.terms:
        out.append("<h4 class='pe-h'>Terms at this pixel (as the engine computed "
                   "them)</h4>")
        out.append(_table(["term", "RGB"], [[html.escape(k), f"<span class='pe-term' "
                                             f"data-term='{html.escape(k)}'>{fmt(t)}</span>"]
                                            for k, t in story.terms.items()], "pe-terms"))
    out.append("</div>")
    return "".join(out)
