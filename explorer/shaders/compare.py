"""A user's shader against the built-in model: ``explorer compare SCENE --shader FILE.py``.

Renders the same scene, camera and mode twice — once with ``shader=fragment``, once with the
built-in lecture model — and draws the picture

    your shader | built-in model | difference (largest channel |error| per pixel, amplified)

with the numbers underneath. Both images come from the same geometry stages (the second render
re-runs shading only), so every difference is the shader's.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline import render

#: The modes in which a shader runs (the unlit modes draw the material colour).
LIT_MODES = ("flat", "gouraud", "phong")
SITE_NAMES = {"flat": "per face", "gouraud": "per vertex, colours interpolated",
              "phong": "per pixel"}


def check_mode(mode: str) -> str:
    if mode not in LIT_MODES:
        raise ValueError(f"a shader runs in the lit modes ({', '.join(LIT_MODES)}); mode "
                         f"{mode!r} is unlit (no shading sites)")
    return mode


@dataclass
class ShaderComparison:
    """``shaded`` and ``builtin``: the two Frames; ``heatmap`` (H, W, 3) uint8 top-down;
    ``metrics``: ``explorer.metrics.Metrics`` of shaded vs built-in in 8-bit levels."""

    mode: str
    shaded: object
    builtin: object
    heatmap: np.ndarray
    metrics: object
    amplify: float
    specular: str = "blinn"

    def __repr__(self):
        return f"ShaderComparison({self.mode}: {self.metrics.summary()})"


def compare_shader(scene, cam, shader, mode: str = "phong", size=(384, 384),
                   specular: str = "blinn", amplify: float = 4.0) -> ShaderComparison:
    """Render with ``shader`` and with the built-in model, and measure the difference."""
    from explorer.metrics import compare_images, error_heatmap

    check_mode(mode)
    shaded = render(scene, cam, mode=mode, size=size, specular=specular, shader=shader)
    builtin = render(scene, cam, mode=mode, size=size, specular=specular)
    a, b = shaded.rgb8(), builtin.rgb8()
    mask = builtin.face >= 0
    return ShaderComparison(mode, shaded, builtin, error_heatmap(a, b, amplify, mask),
                            compare_images(a, b, mask), float(amplify), specular)


def draw_shader_comparison(c: ShaderComparison, shader_name: str, scale: int = 1):
    """The three-panel picture (PIL Image; ``info["panels"]`` has the boxes of "shader",
    "builtin" and "heatmap", each exactly the frame's 8-bit image when ``scale`` is 1)."""
    from explorer.pictures.sheet import Sheet, Style, block_height, font, line_height, wrap

    h, w = c.builtin.color.shape[:2]
    pw, ph = w * scale, h * scale
    st = Style(pw)
    ft, fh, fb, fs = font(st.title, True), font(st.head, True), font(st.body), font(st.small)
    heads = [(f"Shader {shader_name}", f"run {SITE_NAMES[c.mode]} ({c.mode} mode)"),
             ("Built-in model", "the lecture's model with "
              + ("Blinn-Phong n·h" if c.specular == "blinn" else "Phong v·r")
              + " specular, same scene and mode"),
             (f"Difference ×{c.amplify:g}", "largest channel |error| per pixel, black = equal")]
    width = 2 * st.margin + 3 * pw + 2 * st.gap
    text = [ln for t in (c.metrics.summary(),) for ln in wrap(t, fb, width - 2 * st.margin)]
    head_h = max(block_height(wrap(a, fh, pw), fh, 1.1) + 6 + block_height(wrap(b, fs, pw), fs)
                 for a, b in heads)
    height = (st.margin + line_height(ft) + st.gap + head_h + ph + st.gap + block_height(text, fb)
              + st.margin)
    sh = Sheet(width, height)
    y = st.margin
    sh.text((st.margin, y), f"{shader_name} vs the built-in model — {c.mode}", ft)
    y += line_height(ft) + st.gap
    xs = [st.margin + i * (pw + st.gap) for i in range(3)]
    for x, (a, b) in zip(xs, heads):
        la = wrap(a, fh, pw)
        sh.lines(x, y, la, fh, spacing=1.1)
        sh.lines(x, y + block_height(la, fh, 1.1) + 6, wrap(b, fs, pw), fs)
    y += head_h
    sh.paste("shader", c.shaded.rgb8(), xs[0], y, scale)
    sh.paste("builtin", c.builtin.rgb8(), xs[1], y, scale)
    sh.paste("heatmap", c.heatmap, xs[2], y, scale)
    y += ph + st.gap
    sh.lines(st.margin, y, text, fb)
    return sh.finish()
