"""engine | PyVista/VTK reference | amplified difference, as one picture: ``explorer compare``.

``compare(scene, cam, mode, size)`` renders both sides and returns the numbers (a
``Comparison``) without drawing; ``compare_picture(...)`` draws three panels, each labelled with
what it really is, the difference heatmap with its colour scale, and the agreement metrics
written underneath. With ``scale=1`` the left panel IS ``Frame.rgb8()``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline import MODES, render

from explorer.metrics import (NEITHER, ONLY_A, ONLY_B, DepthMetrics, Metrics, compare_depth,
                              compare_images, error_heatmap, heat_colors)
from explorer.reference.agreement import COLOUR_LEVELS, COVERAGE_SHARE, DEPTH_MAX, DEPTH_MEDIAN

from .sheet import (ACCENT, FRAME, INK, MODE_TITLES, MUTED, Sheet, Style, block_height,
                    describe_scene, font, heading_height, line_height, text_width,
                    wrap)

#: What the engine does with each set of conventions (panel subtitles).
ENGINE_LABELS = {
    "vtk": "pipeline.render(conventions=\"vtk\"): VTK's rules: two-sided, Phong r·v specular "
           "(max(1e-5, ·) floor), local viewer, flat = face normal lit per pixel, bottom-left ties, "
           "GL_LEQUAL",
    "textbook": "pipeline.render(conventions=\"textbook\"): the lecture's model: one-sided, "
                "{specular} specular, flat = one colour per face, Gouraud = lit per vertex, "
                "top-left ties, GL_LESS",
}

SPECULAR_NAMES = {"blinn": "Blinn-Phong n·h", "phong": "Phong r·v"}


@dataclass
class Comparison:
    """Engine frame against the reference for one scene, mode and size.

    ``metrics`` compares ``frame.rgb8()`` (a) with ``ref.color`` (b) on each one's coverage;
    ``depth`` compares the window depths where both are covered; ``heatmap`` is
    ``error_heatmap(a, b, amplify)`` (H, W, 3) uint8; ``engine_ms``/``reference_ms`` are the wall
    times of this one frame each (same process)."""

    mode: str
    size: tuple
    conventions: str
    specular: str
    frame: object
    ref: object
    metrics: Metrics
    depth: DepthMetrics
    heatmap: np.ndarray
    amplify: float
    engine_ms: float
    reference_ms: float

    def __repr__(self):
        return (f"Comparison({self.mode}, {self.size[0]}x{self.size[1]}, {self.conventions} "
                f"conventions: {self.metrics.summary()})")


def default_amplify(conventions: str) -> float:
    """Heatmap gain: x32 for vtk conventions (1 level already shows as dark red), x4 for
    textbook (real model differences run to tens of levels)."""
    return 32.0 if conventions == "vtk" else 4.0


def compare(scene, cam, mode: str = "phong", size=(384, 384), conventions: str = "vtk",
            specular: str | None = None, amplify: float | None = None,
            cull_backfaces: bool = False) -> Comparison:
    """Render ``scene`` with the engine and the reference and measure the difference.

    ``specular``: the engine's model; default VTK's ``phong`` (r·v) for ``conventions="vtk"``
    and the lecture's ``blinn`` (n·h) for textbook. VTK itself only has Phong r·v."""
    import time

    from explorer.reference import reference_render

    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if conventions not in ENGINE_LABELS:
        raise ValueError(f"conventions must be vtk or textbook, got {conventions!r}")
    specular = specular or ("phong" if conventions == "vtk" else "blinn")
    amplify = float(amplify) if amplify else default_amplify(conventions)
    t0 = time.perf_counter()
    frame = render(scene, cam, mode=mode, size=size, conventions=conventions, specular=specular,
                   cull_backfaces=cull_backfaces, cache=False)
    e_ms = (time.perf_counter() - t0) * 1e3
    ref = reference_render(scene, cam, mode=mode, size=size, cull_backfaces=cull_backfaces)
    a, ma = frame.rgb8(), frame.depth < 1.0
    m = compare_images(a, ref.color, ma, ref.coverage)
    d = compare_depth(frame.depth, ref.depth)
    heat = error_heatmap(a, ref.color, amplify, ma, ref.coverage)
    return Comparison(mode=mode, size=tuple(size), conventions=conventions, specular=specular,
                      frame=frame, ref=ref, metrics=m, depth=d, heatmap=heat, amplify=amplify,
                      engine_ms=e_ms, reference_ms=ref.ms)


def _nice_ticks(top: float) -> list[float]:
    """About 4-6 round tick values from 0 to ``top`` inclusive of 0."""
    raw = top / 4.0
    mag = 10 ** math.floor(math.log10(raw)) if raw > 0 else 1
    step = min((s * mag for s in (1, 2, 2.5, 5, 10) if s * mag >= raw), default=raw)
    ticks = list(np.arange(0, top + 1e-9, step))
    return [float(t) for t in ticks]


def _fmt_level(v: float) -> str:
    return f"{v:.0f}" if abs(v - round(v)) < 1e-9 else f"{v:.1f}"


def _colour_bar(sheet, x, y, width, amplify, st) -> int:
    """The heatmap's scale under the heatmap panel: gradient 0 .. 255/amplify levels, ticks with
    numbers, a caption and swatches for the coverage colours. Returns the y below it. With
    ``sheet=None`` nothing is drawn (to measure the height first)."""
    top = 255.0 / amplify
    bar_h = max(10, st.small)
    f = font(st.small)
    if sheet is not None:
        levels = np.linspace(0, top, width)
        bar = np.repeat(heat_colors(levels, amplify)[None], bar_h, axis=0)
        sheet.paste("colour_bar", bar, x, y)
    ty = y + bar_h + 3
    ticks = [t for t in _nice_ticks(top) if t <= 0.85 * top] + [top]
    for t in ticks if sheet is not None else ():
        px = x + int(round(t / top * (width - 1)))
        sheet.draw.line([px, y + bar_h, px, y + bar_h + 3], fill=INK)
        label = _fmt_level(t) + ("+" if abs(t - top) < 1e-9 else "")
        anchor = "la" if px - x < 8 else ("ra" if x + width - px < 8 else "ma")
        sheet.text((px, ty + 1), label, f, MUTED, anchor=anchor)
    y = ty + line_height(f) + 4
    cap = barcomparison_caption(amplify, f, width)
    step = int(round(line_height(f) * 1.15))
    if sheet is not None:
        sheet.lines(x, y, cap, f, MUTED, spacing=1.15)
    y += step * len(cap)
    sx = x
    sw = line_height(f) - 4
    for colour, label in ((ONLY_A, "engine only"), (ONLY_B, "reference only"),
                          (NEITHER, "background")):
        item = sw + 5 + text_width(label, f)
        if sx > x and sx + item > x + width:  # next line
            sx, y = x, y + step
        if sheet is not None:
            sheet.draw.rectangle([sx, y + 2, sx + sw, y + 2 + sw], fill=colour, outline=FRAME)
            sheet.text((sx + sw + 5, y), label, f, MUTED)
        sx += item + 14
    return y + line_height(f) + 2


def barcomparison_caption(amplify, f, width) -> list[str]:
    return wrap(f"|engine − reference| in 8-bit levels, ×{amplify:g}: white = "
                f"{_fmt_level(255.0 / amplify)} levels or more", f, width)


def _metric_lines(c: Comparison) -> list[str]:
    m, d = c.metrics, c.depth
    psnr = "∞" if math.isinf(m.psnr) else ("—" if math.isnan(m.psnr) else f"{m.psnr:.1f} dB")
    where = f" at pixel {m.worst_pixel}" if m.worst_pixel is not None else ""
    colour = ("no pixel covered in both" if m.compared == 0 else
              f"max {m.max_abs} level{'s' if m.max_abs != 1 else ''}{where}, mean "
              f"{m.mean_abs:.3f}, PSNR {psnr}, {100 * m.share_over_2:.2f} % of pixels > 2 levels "
              f"({m.compared} pixels covered in both)")
    depth = ("no pixel covered in both" if d.compared == 0 else
             f"max {d.max_abs:.2e}, median {d.median_abs:.2e} (window depth, 0 = near, 1 = far)")
    return [
        f"Coverage mismatches: {m.coverage_mismatch} of {m.covered_either} covered pixels "
        f"({100 * m.coverage_mismatch_share:.3f} %)",
        f"Colour |error|: {colour}",
        f"Depth |error|: {depth}",
        f"Time for this one frame: engine {c.engine_ms:.0f} ms, reference {c.reference_ms:.0f} ms "
        "(a reference's first frame per window and light set includes VTK's shader compile; "
        "`explorer agreement` reports medians)",
    ]


def comparison_caption(c: Comparison) -> str:
    """What the differences of ``c`` mean: the caption under its picture."""
    if c.conventions == "vtk":
        m, d = c.metrics, c.depth
        broken = [name for name, bad in (
            ("coverage", m.coverage_mismatch > COVERAGE_SHARE * m.covered_either),
            ("colour", m.max_abs > COLOUR_LEVELS),
            ("depth", d.compared > 0 and not (d.max_abs <= DEPTH_MAX
                                              and d.median_abs <= DEPTH_MEDIAN))) if bad]
        text = ("The engine follows VTK's conventions here, so what should remain is rounding: "
                "the agreement bounds (docs/reference.md) are colour ≤ 1 level, coverage "
                "mismatches ≤ 0.01 %, depth max ≤ 1e-4 and median ≤ 1e-6.")
        if broken:
            text += (f" This frame is outside the {' and '.join(broken)} bound: see "
                     "docs/reference.md for the two known reference-side differences (VTK's "
                     "float32 vertex transform near a 1/256 px snapping boundary; llvmpipe's "
                     "clipping of triangles that leave the viewport).")
        return text
    return ("The engine uses the textbook conventions and VTK uses its own, so these differences "
            "are real differences between the two models (one-sided vs two-sided lighting, "
            f"{SPECULAR_NAMES[c.specular]} vs Phong r·v specular, flat = one colour per face vs "
            "face normal lit per pixel, top-left vs bottom-left ties, GL_LESS vs GL_LEQUAL), not "
            "errors of either renderer.")


def draw_comparison(c: Comparison, title: str | None = None, scale: int = 1, scene=None,
                    cam=None):
    """The three-panel picture of a ``Comparison`` (see ``compare_picture``)."""
    w, h = c.size
    pw, ph = w * scale, h * scale
    st = Style(pw)
    fh, fb, fs, ft = font(st.head, True), font(st.body), font(st.small), font(st.title, True)
    eng_label = ENGINE_LABELS[c.conventions].format(specular=SPECULAR_NAMES[c.specular])
    heads = [(f"Engine, {c.conventions} conventions", eng_label),
             ("PyVista / VTK reference", c.ref.label),
             (f"Difference ×{c.amplify:g}", "largest channel |error| per pixel, black = equal; "
                                            "cyan / magenta: covered by one side only")]
    wrapped = [wrap(sub, fs, pw) for _, sub in heads]
    heads_w = [wrap(head, fh, pw) for head, _ in heads]
    head_h = (max(block_height(hl, fh, 1.1) for hl in heads_w) + 6
              + max(block_height(wl, fs) for wl in wrapped))
    width = 2 * st.margin + 3 * pw + 2 * st.gap
    text_w = width - 2 * st.margin
    title = title or f"{MODE_TITLES.get(c.mode, c.mode).capitalize()} — engine vs PyVista reference"
    subtitle = describe_scene(scene, cam, c.size) if scene is not None and cam is not None else \
        f"{w}x{h} px"
    metrics = [ln for m in _metric_lines(c) for ln in wrap(m, fb, text_w)]
    caption = wrap(comparison_caption(c), fb, text_w)
    bar_h = _colour_bar(None, 0, 0, pw, c.amplify, st)
    height = (heading_height(st, ft, fs) + head_h + ph + 8 + bar_h
              + st.gap + block_height(metrics, fb) + st.gap // 2 + block_height(caption, fb)
              + st.margin)
    sh = Sheet(width, height)
    y = sh.heading(title, subtitle, st, ft, fs)
    xs = [st.margin + i * (pw + st.gap) for i in range(3)]
    hh = max(block_height(hl, fh, 1.1) for hl in heads_w)
    for x, hl, wl in zip(xs, heads_w, wrapped):
        sh.lines(x, y, hl, fh, spacing=1.1)
        sh.lines(x, y + hh + 6, wl, fs, MUTED)
    y += head_h
    sh.paste("engine", c.frame.rgb8(), xs[0], y, scale)
    sh.paste("reference", c.ref.color, xs[1], y, scale)
    sh.paste("heatmap", c.heatmap, xs[2], y, scale)
    y += ph + 8
    _colour_bar(sh, xs[2], y, pw, c.amplify, st)
    y += bar_h + st.gap
    y = sh.lines(st.margin, y, metrics, fb)
    y += st.gap // 2
    colour = INK if c.conventions == "vtk" else ACCENT
    sh.lines(st.margin, y, caption, fb, colour)
    return sh.finish()


def compare_picture(scene, cam, mode: str = "phong", size=(384, 384), conventions: str = "vtk",
                    specular: str | None = None, amplify: float | None = None, scale: int = 1,
                    title: str | None = None, cull_backfaces: bool = False):
    """engine | reference | amplified difference, labelled, with the metrics underneath.

    Returns a ``PIL.Image.Image``; ``img.info["panels"]`` has the boxes of "engine",
    "reference", "heatmap" and "colour_bar". With ``scale=1`` the engine panel's pixels are
    exactly ``render(scene, cam, mode, size, conventions=...).rgb8()``. ``img.info["comparison"]``
    is the ``Comparison`` (numbers, frame, reference result)."""
    c = compare(scene, cam, mode, size, conventions, specular, amplify, cull_backfaces)
    img = draw_comparison(c, title, scale, scene, cam)
    img.info["comparison"] = c
    return img
