"""Pictures for slides, papers and bug reports: ``explorer compare | strip | grid | agreement``.

Library functions (reusable by the app and the grader) return ``PIL.Image.Image`` objects; the CLI
glue at the end only parses options and saves PNGs.

- ``compare_picture(scene, cam, mode, size)``: three panels, engine | PyVista/VTK reference |
  amplified difference heatmap with its colour scale, each labelled with what it really is, and
  the agreement metrics written underneath. ``compare(...)`` returns the numbers without drawing.
- ``strip_picture(scene, cam, size)``: the lecture's progression minimal | z-buffer | flat |
  Gouraud | Phong (engine, textbook conventions by default).
- ``grid_picture(scene, cam, size, ks=..., n=...)``: a material matrix, rows k_s, columns n.

Every picture is drawn on a white background with the same margins and fonts (DejaVu Sans from
matplotlib's bundled fonts, else Pillow's bundled font). Image panels are pasted pixel for pixel
(optionally enlarged by an integer ``scale``, nearest neighbour), never resampled: the left panel of
a compare picture IS ``Frame.rgb8()``. Where each panel sits is recorded in ``img.info["panels"]``
({name: (x0, y0, x1, y1)}), and ``save_picture`` writes it into the PNG as a text chunk
``panels`` (JSON) so that tests and tools can crop panels back out of the file.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from pipeline import MODES, render

from explorer.metrics import (NEITHER, ONLY_A, ONLY_B, DepthMetrics, Metrics, compare_depth,
                              compare_images, error_heatmap, heat_colors)

# -- look ---------------------------------------------------------------------------------------
BACKGROUND = (255, 255, 255)
INK = (25, 25, 30)
MUTED = (95, 95, 105)
FRAME = (200, 200, 205)
ACCENT = (170, 40, 40)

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

MODE_TITLES = {"minimal": "minimal (no z test)", "zbuffer": "z-buffer", "flat": "flat",
               "gouraud": "Gouraud", "phong": "Phong"}


@lru_cache(maxsize=32)
def font(size: int, bold: bool = False):
    """A TrueType font of ``size`` px: DejaVu Sans from matplotlib's bundled fonts, else Pillow's
    bundled default font (needs FreeType for sizes)."""
    from PIL import ImageFont

    try:
        import matplotlib

        name = "DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf"
        return ImageFont.truetype(str(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / name),
                                  size)
    except Exception:  # no matplotlib: Pillow's own font
        return ImageFont.load_default(size=size)


def _text_w(text, f) -> int:
    x0, _, x1, _ = f.getbbox(text)
    return int(math.ceil(x1 - min(0, x0)))


def _line_h(f) -> int:
    asc, desc = f.getmetrics()
    return int(asc + desc)


def wrap(text: str, f, width: int) -> list[str]:
    """Split ``text`` into lines no wider than ``width`` pixels in font ``f`` (words kept whole,
    an over-long word gets its own line)."""
    out = []
    for para in text.split("\n"):
        line = ""
        for word in para.split(" "):
            cand = word if not line else f"{line} {word}"
            if _text_w(cand, f) <= width or not line:
                line = cand
            else:
                out.append(line)
                line = word
        out.append(line)
    return out


@dataclass
class Style:
    """Sizes of one picture, derived from the panel width so small panels get small text."""

    panel_w: int
    margin: int = 0
    gap: int = 0
    title: int = 0
    head: int = 0
    body: int = 0
    small: int = 0

    def __post_init__(self):
        b = int(min(19, max(13, round(self.panel_w / 20))))
        self.body = self.body or b
        self.small = self.small or max(11, b - 2)
        self.head = self.head or b + 3
        self.title = self.title or b + 9
        self.margin = self.margin or max(18, 2 * b)
        self.gap = self.gap or max(12, b)


class _Sheet:
    """A white canvas with text helpers; ``panels`` records where image panels went."""

    def __init__(self, width, height):
        from PIL import Image, ImageDraw

        self.img = Image.new("RGB", (int(width), int(height)), BACKGROUND)
        self.draw = ImageDraw.Draw(self.img)
        self.panels: dict = {}

    def text(self, xy, text, f, fill=INK, anchor="la"):
        self.draw.text(xy, text, font=f, fill=fill, anchor=anchor)

    def lines(self, x, y, lines, f, fill=INK, spacing=1.25) -> int:
        """Draw lines from (x, y) down; returns the y below them."""
        step = int(round(_line_h(f) * spacing))
        for ln in lines:
            self.text((x, y), ln, f, fill)
            y += step
        return y

    def paste(self, name, arr, x, y, scale=1):
        from PIL import Image

        a = np.ascontiguousarray(_enlarge(np.asarray(arr, dtype=np.uint8), scale))
        self.img.paste(Image.fromarray(a), (int(x), int(y)))
        h, w = a.shape[:2]
        self.draw.rectangle([x - 1, y - 1, x + w, y + h], outline=FRAME)
        self.panels[name] = (int(x), int(y), int(x + w), int(y + h))

    def finish(self):
        self.img.info["panels"] = dict(self.panels)
        return self.img


def _enlarge(a, scale):
    s = int(scale)
    if s < 1:
        raise ValueError(f"scale must be an integer >= 1, got {scale!r}")
    return a if s == 1 else np.repeat(np.repeat(a, s, axis=0), s, axis=1)


def _block_h(lines, f, spacing=1.25) -> int:
    return int(round(_line_h(f) * spacing)) * len(lines)


def save_picture(img, path) -> None:
    """Save a picture as PNG, with its panel boxes as a ``panels`` text chunk (JSON)."""
    from PIL.PngImagePlugin import PngInfo

    info = PngInfo()
    info.add_text("panels", json.dumps(img.info.get("panels", {})))
    img.save(path, pnginfo=info)


def panels_of(path_or_img) -> dict:
    """{name: (x0, y0, x1, y1)} of a picture or a PNG written by ``save_picture``."""
    from PIL import Image

    img = path_or_img if hasattr(path_or_img, "info") else Image.open(path_or_img)
    p = img.info.get("panels", {})
    p = json.loads(p) if isinstance(p, str) else p
    return {k: tuple(v) for k, v in p.items()}


def _scene_desc(scene, cam, size):
    tris = sum(len(m.faces) for m in scene.meshes)
    kinds = {}
    for lt in scene.lights:
        kinds[type(lt).__name__] = kinds.get(type(lt).__name__, 0) + 1
    lights = ", ".join(f"{v} {k.replace('Light', '').lower()}" for k, v in kinds.items()) or "none"
    proj = (f"perspective fov {cam.fov:g}°" if cam.projection == "perspective"
            else f"orthographic height {cam.height:g}")
    return f"{size[0]}x{size[1]} px · {tris} triangles · lights: {lights} · {proj}"


# -- compare ----------------------------------------------------------------------------------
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
    y = ty + _line_h(f) + 4
    cap = bar_caption(amplify, f, width)
    step = int(round(_line_h(f) * 1.15))
    if sheet is not None:
        sheet.lines(x, y, cap, f, MUTED, spacing=1.15)
    y += step * len(cap)
    sx = x
    sw = _line_h(f) - 4
    for colour, label in ((ONLY_A, "engine only"), (ONLY_B, "reference only"),
                          (NEITHER, "background")):
        item = sw + 5 + _text_w(label, f)
        if sx > x and sx + item > x + width:  # next line
            sx, y = x, y + step
        if sheet is not None:
            sheet.draw.rectangle([sx, y + 2, sx + sw, y + 2 + sw], fill=colour, outline=FRAME)
            sheet.text((sx + sw + 5, y), label, f, MUTED)
        sx += item + 14
    return y + _line_h(f) + 2


def bar_caption(amplify, f, width) -> list[str]:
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


def _caption(c: Comparison) -> str:
    if c.conventions == "vtk":
        from explorer.reference.agreement import COLOUR_LEVELS, COVERAGE_SHARE, DEPTH_MAX, DEPTH_MEDIAN

        m, d = c.metrics, c.depth
        broken = [name for name, bad in (
            ("coverage", m.coverage_mismatch > COVERAGE_SHARE * m.covered_either),
            ("colour", m.max_abs > COLOUR_LEVELS),
            ("depth", d.compared > 0 and not (d.max_abs <= DEPTH_MAX
                                              and d.median_abs <= DEPTH_MEDIAN))) if bad]
        text = ("The engine follows VTK's conventions here, so what should remain is rounding: "
                "the agreement bounds (docs/reference.md) are colour ≤ 1 level, coverage mismatches ≤ 0.01 %, depth max "
                "≤ 1e-4 and median ≤ 1e-6.")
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
    head_h = (max(_block_h(hl, fh, 1.1) for hl in heads_w) + 6
              + max(_block_h(wl, fs) for wl in wrapped))
    width = 2 * st.margin + 3 * pw + 2 * st.gap
    text_w = width - 2 * st.margin
    title = title or f"{MODE_TITLES.get(c.mode, c.mode).capitalize()} — engine vs PyVista reference"
    subtitle = _scene_desc(scene, cam, c.size) if scene is not None and cam is not None else \
        f"{w}x{h} px"
    metrics = [ln for m in _metric_lines(c) for ln in wrap(m, fb, text_w)]
    caption = wrap(_caption(c), fb, text_w)
    bar_h = _colour_bar(None, 0, 0, pw, c.amplify, st)
    height = (st.margin + _line_h(ft) + 4 + _line_h(fs) + st.gap + head_h + ph + 8 + bar_h
              + st.gap + _block_h(metrics, fb) + st.gap // 2 + _block_h(caption, fb) + st.margin)
    sh = _Sheet(width, height)
    y = st.margin
    sh.text((st.margin, y), title, ft)
    y += _line_h(ft) + 4
    sh.text((st.margin, y), subtitle, fs, MUTED)
    y += _line_h(fs) + st.gap
    xs = [st.margin + i * (pw + st.gap) for i in range(3)]
    hh = max(_block_h(hl, fh, 1.1) for hl in heads_w)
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


# -- strip ------------------------------------------------------------------------------------
STRIP_MODES = ("minimal", "zbuffer", "flat", "gouraud", "phong")
STRIP_NOTES = {
    "minimal": "no depth test: the last triangle drawn wins",
    "zbuffer": "nearest fragment wins",
    "flat": "one normal, one colour per face",
    "gouraud": "lit per vertex, colours interpolated",
    "phong": "normals interpolated, lit per pixel",
}


def strip_picture(scene, cam, size=(320, 320), conventions: str = "textbook",
                  specular: str | None = None, unlit: str = "face", scale: int = 1,
                  title: str | None = None):
    """The lecture's progression minimal | z-buffer | flat | Gouraud | Phong, all from the engine.

    ``unlit``: colour of the two unlit stages: ``face`` (one colour per triangle, so the
    minimal pipeline's draw order shows and the z-buffer panel differs from it only by the depth
    test) or ``material``. Panels are named by mode in ``img.info["panels"]``."""
    w, h = size
    pw, ph = w * scale, h * scale
    st = Style(pw)
    fh, fs, fb, ft = font(st.head, True), font(st.small), font(st.body), font(st.title, True)
    frames = {m: render(scene, cam, mode=m, size=size, conventions=conventions, specular=specular,
                        unlit=unlit) for m in STRIP_MODES}
    notes = [wrap(STRIP_NOTES[m], fs, pw) for m in STRIP_MODES]
    head_h = _line_h(fh) + 6 + max(_block_h(n, fs) for n in notes)
    width = 2 * st.margin + 5 * pw + 4 * st.gap
    text_w = width - 2 * st.margin
    spec = specular or ("phong" if conventions == "vtk" else "blinn")
    unlit_text = ("one colour per triangle (golden-ratio hues by face index, so the draw order "
                  "shows)" if unlit == "face" else "the material colour")
    caption = wrap(f"All five panels: this project's NumPy engine, {conventions} conventions, "
                   f"{'Blinn-Phong n·h' if spec == 'blinn' else 'Phong r·v'} specular. The "
                   f"minimal and z-buffer stages are unlit and show {unlit_text}; the last three "
                   "add ambient + Lambert diffuse + specular with the scene's lights.", fb, text_w)
    title = title or "From the minimal pipeline to Phong shading"
    height = (st.margin + _line_h(ft) + 4 + _line_h(fs) + st.gap + head_h + ph + st.gap
              + _block_h(caption, fb) + st.margin)
    sh = _Sheet(width, height)
    y = st.margin
    sh.text((st.margin, y), title, ft)
    y += _line_h(ft) + 4
    sh.text((st.margin, y), _scene_desc(scene, cam, size), fs, MUTED)
    y += _line_h(fs) + st.gap
    for i, (m, note) in enumerate(zip(STRIP_MODES, notes)):
        x = st.margin + i * (pw + st.gap)
        sh.text((x, y), f"{i + 1}. {MODE_TITLES[m]}", fh)
        sh.lines(x, y + _line_h(fh) + 6, note, fs, MUTED)
        sh.paste(m, frames[m].rgb8(), x, y + head_h, scale)
    y += head_h + ph + st.gap
    sh.lines(st.margin, y, caption, fb, MUTED)
    img = sh.finish()
    img.info["frames"] = frames
    return img


# -- grid -------------------------------------------------------------------------------------
DEFAULT_KS = (0.1, 0.4, 0.8)
DEFAULT_N = (4.0, 16.0, 64.0, 256.0)


def grid_picture(scene, cam, size=(200, 200), ks=DEFAULT_KS, n=DEFAULT_N, mode: str = "phong",
                 conventions: str = "textbook", specular: str | None = None, scale: int = 1,
                 title: str | None = None):
    """A material matrix: row i has specular coefficient ``ks[i]``, column j exponent ``n[j]``,
    every mesh's other material parameters unchanged. Panels are named ``"ks=<k>,n=<n>"``; the
    scene's materials are restored afterwards."""
    ks, n = [float(k) for k in ks], [float(e) for e in n]
    if not ks or not n:
        raise ValueError("grid needs at least one k_s and one n value")
    w, h = size
    pw, ph = w * scale, h * scale
    st = Style(max(pw, 240))
    fh, fb, fs, ft = font(st.head, True), font(st.body), font(st.small), font(st.title, True)
    original = [m.material for m in scene.meshes]
    images = {}
    try:
        for k in ks:
            for e in n:
                for m, mat in zip(scene.meshes, original):
                    m.material = replace(mat, ks=k, n=e)
                images[(k, e)] = render(scene, cam, mode=mode, size=size, conventions=conventions,
                                        specular=specular).rgb8()
    finally:
        for m, mat in zip(scene.meshes, original):
            m.material = mat
    row_labels = [f"k_s = {k:g}" for k in ks]
    label_w = max(_text_w(t, fh) for t in row_labels)
    axis_h = _line_h(fh)        # height of the rotated "specular coefficient" axis title
    left = st.margin + axis_h + st.gap + label_w + st.gap
    title = title or "Specular highlight: k_s against the shininess n"
    # (as wide as the title and the scene line too: a grid of few small panels is narrower)
    width = max(left + len(n) * pw + (len(n) - 1) * st.gap // 2 + st.margin,
                2 * st.margin + max(_text_w(title, ft), _text_w(_scene_desc(scene, cam, size), fs)))
    spec = specular or ("phong" if conventions == "vtk" else "blinn")
    mat0 = original[0]
    text_w = width - 2 * st.margin
    caption = wrap(f"Engine, {conventions} conventions, {mode} mode, "
                   f"{'Blinn-Phong n·h' if spec == 'blinn' else 'Phong r·v'} specular; all other "
                   f"material parameters as in the scene (first mesh: k_a = {mat0.ka:g}, "
                   f"k_d = {mat0.kd:g}). Larger n: a smaller, sharper highlight; larger k_s: a "
                   "brighter one.", fb, text_w)
    top = st.margin + _line_h(ft) + 4 + _line_h(fs) + st.gap + _line_h(fb) + 6 + _line_h(fh) + 8
    grid_h = len(ks) * ph + (len(ks) - 1) * st.gap // 2
    height = top + grid_h + st.gap + _block_h(caption, fb) + st.margin
    sh = _Sheet(width, height)
    y = st.margin
    sh.text((st.margin, y), title, ft)
    y += _line_h(ft) + 4
    sh.text((st.margin, y), _scene_desc(scene, cam, size), fs, MUTED)
    y += _line_h(fs) + st.gap
    grid_w = len(n) * pw + (len(n) - 1) * st.gap // 2
    sh.text((left + grid_w // 2, y), "shininess n  →", fb, MUTED, anchor="ma")
    y += _line_h(fb) + 6
    step_x, step_y = pw + st.gap // 2, ph + st.gap // 2
    for j, e in enumerate(n):
        sh.text((left + j * step_x + pw // 2, y), f"n = {e:g}", fh, anchor="ma")
    for i, k in enumerate(ks):
        yy = top + i * step_y
        sh.text((left - st.gap, yy + ph // 2), row_labels[i], fh, anchor="rm")
        for j, e in enumerate(n):
            sh.paste(f"ks={k:g},n={e:g}", images[(k, e)], left + j * step_x, yy, scale)
    _vertical_text(sh, "specular coefficient k_s  →", st.margin, top, grid_h, fb)
    sh.lines(st.margin, top + grid_h + st.gap, caption, fb, MUTED)
    return sh.finish()


def _vertical_text(sheet, text, x, y, length, f):
    """``text`` rotated 90° clockwise (it reads top-down, the way the k_s axis runs), centred on
    the span y .. y + length at column x."""
    from PIL import Image, ImageDraw

    tw, th = _text_w(text, f) + 4, _line_h(f)
    tile = Image.new("RGB", (tw, th), BACKGROUND)
    ImageDraw.Draw(tile).text((2, 0), text, font=f, fill=MUTED)
    tile = tile.rotate(-90, expand=True)  # reads top to bottom, like the k_s axis runs
    sheet.img.paste(tile, (int(x), int(y + (length - tile.height) / 2)))


# -- CLI glue -----------------------------------------------------------------------------------
def _values(items) -> list[float]:
    out = []
    for item in items:
        out += [float(v) for v in str(item).replace(",", " ").split()]
    return out


def _scene(args):
    from explorer.cli.common import scene_from_args

    return scene_from_args(args)


def cmd_compare(args) -> int:
    from explorer.cli.common import check_out, progress, scene_triangles

    check_out(args.out)
    scene, cam = _scene(args)
    specular = None if args.conventions == "vtk" else args.specular
    with progress(args.size, "compare", scale=args.scale, triangles=scene_triangles(scene)):
        img = compare_picture(scene, cam, args.mode, args.size, args.conventions, specular,
                              args.amplify, args.scale, cull_backfaces=args.cull)
    save_picture(img, args.out)
    c = img.info["comparison"]
    print(f"wrote {args.out} ({img.width}x{img.height}): {args.scene}, mode {args.mode}, "
          f"{args.conventions} conventions")
    print(c.metrics.summary())
    print(c.depth.summary())
    return 0


#: ``explorer strip`` without a scene: a coarse torus. It is not convex, so the minimal
#: pipeline's draw order shows the far side through the near one, and its 256 triangles are
#: coarse enough that Gouraud misses the highlight Phong draws.
STRIP_SCENE, STRIP_TESSELLATION = "torus", 16


def cmd_strip(args) -> int:
    from explorer.cli.common import check_out, progress, scene_triangles

    check_out(args.out)
    if args.scene is None:
        args.scene = STRIP_SCENE
        if args.tessellation is None:
            args.tessellation = STRIP_TESSELLATION
    scene, cam = _scene(args)
    with progress(args.size, "strip", scale=args.scale, triangles=scene_triangles(scene)):
        img = strip_picture(scene, cam, args.size, args.conventions, args.specular, args.unlit,
                            args.scale)
    save_picture(img, args.out)
    print(f"wrote {args.out} ({img.width}x{img.height}): {args.scene}, "
          f"{' | '.join(STRIP_MODES)}")
    return 0


def cmd_grid(args) -> int:
    from explorer.cli.common import check_out, progress, scene_triangles

    check_out(args.out)
    scene, cam = _scene(args)
    ks = _values(args.ks_values) if args.ks_values else DEFAULT_KS
    n = _values(args.n_values) if args.n_values else DEFAULT_N
    with progress(args.size, "grid", panels=len(ks) * len(n) / 12, scale=args.scale,
                  triangles=scene_triangles(scene)):
        img = grid_picture(scene, cam, args.size, ks, n, args.mode, args.conventions,
                           args.specular, args.scale)
    save_picture(img, args.out)
    print(f"wrote {args.out} ({img.width}x{img.height}): {args.scene}, rows k_s "
          f"{', '.join(f'{k:g}' for k in ks)}, columns n {', '.join(f'{e:g}' for e in n)}")
    return 0


def cmd_agreement(args) -> int:
    import shlex
    import sys

    from explorer.reference import agreement as ag
    from explorer.cli.common import check_out

    if args.out:
        check_out(args.out)

    def pick(given, allowed, what, default=None):
        if not given:
            return list(default or allowed)
        vals = [v for item in given for v in item.replace(",", " ").split()]
        bad = [v for v in vals if v not in allowed]
        if bad:
            raise ValueError(f"unknown {what} {', '.join(bad)}: choose from {', '.join(allowed)}")
        return vals

    from explorer.scenes import SCENES

    case_list = ag.cases(pick(args.scenes, SCENES, "scene", ag.CATALOG), pick(args.cameras, ag.CAMERAS,
                                                                  "camera"),
                         pick(args.lights, ag.LIGHT_SETUPS, "light setup"),
                         pick(args.modes, MODES, "mode", ag.REPORT_MODES))
    print(ag.HEADER)
    print(ag.RULE)
    results = ag.run_agreement(case_list, args.size, args.repeats,
                               progress=lambda r: print(ag.row(r), flush=True))
    s = ag.summary(results)
    print(f"\n{s['within_bounds']} of {s['cases']} cases within all bounds")
    for b in s["broken"]:
        print(f"  outside: {b}")
    if args.out:
        command = "explorer " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        Path(args.out).write_text(ag.markdown(results, command, ag.machine_meta()))
        print(f"wrote {args.out}")
    return 0


def register(subparsers) -> None:
    """Add ``compare``, ``strip``, ``grid`` and ``agreement`` to the ``explorer`` CLI."""
    from explorer.cli.common import add_out_option, add_scene_options, parse_size, positive_int

    scale_help = "enlarge every panel by this whole factor (default 1: the engine's pixels)"

    p = subparsers.add_parser("compare", help="engine | PyVista reference | difference heatmap, "
                                              "with metrics, as one PNG",
                              description="Render a scene with the engine and with the PyVista "
                                          "(VTK) reference; write engine | reference | "
                                          "amplified difference, with the metrics, as one PNG.")
    add_scene_options(p, default_size="384x384", command="compare")
    p.add_argument("--mode", choices=MODES, default="phong", help="pipeline mode (default phong)")
    p.add_argument("--conventions", choices=("vtk", "textbook"), default="vtk",
                   help="the engine's conventions: vtk (like-for-like; the engine then uses VTK's "
                        "Phong r·v specular whatever --specular says) or textbook (differences "
                        "are real model differences)")
    p.add_argument("--amplify", type=float, metavar="GAIN",
                   help="heatmap gain (default 32 with vtk conventions, 4 with textbook)")
    p.add_argument("--scale", type=positive_int, default=1, metavar="K", help=scale_help)
    p.add_argument("--cull", action="store_true", help="cull back faces on both sides")
    add_out_option(p, "compare.png")
    p.set_defaults(func=cmd_compare)

    p = subparsers.add_parser("strip", help="minimal | z-buffer | flat | Gouraud | Phong as one "
                                            "PNG",
                              description="The lecture's progression minimal | z-buffer | flat "
                                          "| Gouraud | Phong of one scene, from the engine, as "
                                          "one PNG.")
    add_scene_options(p, default_size="320x320", command="strip",
                      default_scene=f"{STRIP_SCENE} with tessellation {STRIP_TESSELLATION}, "
                                    "coarse enough that every step shows")
    p.add_argument("--conventions", choices=("textbook", "vtk"), default="textbook",
                   help="the engine's conventions (default textbook)")
    p.add_argument("--unlit", choices=("face", "material"), default="face",
                   help="colour of the unlit minimal and z-buffer panels (default: one per face)")
    p.add_argument("--scale", type=positive_int, default=1, metavar="K", help=scale_help)
    add_out_option(p, "strip.png")
    p.set_defaults(func=cmd_strip)

    # --ks and --n are lists here: they replace the single values of the shared options.
    p = subparsers.add_parser("grid", help="material matrix: rows k_s, columns n",
                              conflict_handler="resolve",
                              description="A material matrix from the engine: one row per k_s, "
                                          "one column per shininess n, as one PNG.")
    add_scene_options(p, default_size="200x200", command="grid")
    p.add_argument("--ks", nargs="+", dest="ks_values", metavar="KS",
                   help="row values of k_s, e.g. --ks 0.1 0.4 0.8 (default) or --ks 0.1,0.4")
    p.add_argument("--n", nargs="+", dest="n_values", metavar="N",
                   help="column values of n, e.g. --n 4 16 64 256 (default)")
    p.add_argument("--mode", choices=("phong", "gouraud", "flat"), default="phong",
                   help="shading mode (default phong)")
    p.add_argument("--conventions", choices=("textbook", "vtk"), default="textbook",
                   help="the engine's conventions (default textbook)")
    p.add_argument("--scale", type=positive_int, default=1, metavar="K", help=scale_help)
    add_out_option(p, "grid.png")
    p.set_defaults(func=cmd_grid, ks=None, shininess=None)

    p = subparsers.add_parser("agreement", help="engine (vtk conventions) vs reference over the "
                                                "catalog: coverage, colour, depth, timings",
                              description="Engine (vtk conventions) against the PyVista "
                                          "reference over the catalog: coverage, colour and "
                                          "depth errors and timings, one row per case.")
    p.add_argument("--size", type=parse_size, default=parse_size("256x256"), metavar="WxH",
                   help="image size of every case (default 256x256)")
    p.add_argument("--scenes", nargs="+", help="default: sphere cube cube-60 torus overlap ant "
                                               "airplane nut")
    p.add_argument("--cameras", nargs="+", help="default: default oblique ortho near-clip")
    p.add_argument("--lights", nargs="+", help="default: directional point mixed")
    p.add_argument("--modes", nargs="+", help="default: phong flat gouraud")
    p.add_argument("--repeats", type=positive_int, default=3,
                   help="timed runs per case (median; default 3)")
    p.add_argument("--out", metavar="FILE",
                   help="also write the Markdown table to this file (its folder must exist)")
    p.set_defaults(func=cmd_agreement)
