"""A material matrix, rows k_s, columns n, as one picture: ``explorer grid`` (and lesson 10's
k_s x n tab)."""
from __future__ import annotations

from dataclasses import replace

from pipeline import render

from .sheet import (BACKGROUND, MUTED, Sheet, Style, block_height, describe_scene, font,
                    heading_height, line_height, text_width, wrap)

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
    label_w = max(text_width(t, fh) for t in row_labels)
    axis_h = line_height(fh)        # height of the rotated "specular coefficient" axis title
    left = st.margin + axis_h + st.gap + label_w + st.gap
    title = title or "Specular highlight: k_s against the shininess n"
    # (as wide as the title and the scene line too: a grid of few small panels is narrower)
    width = max(left + len(n) * pw + (len(n) - 1) * st.gap // 2 + st.margin,
                2 * st.margin + max(text_width(title, ft),
                                    text_width(describe_scene(scene, cam, size), fs)))
    spec = specular or ("phong" if conventions == "vtk" else "blinn")
    mat0 = original[0]
    text_w = width - 2 * st.margin
    caption = wrap(f"Engine, {conventions} conventions, {mode} mode, "
                   f"{'Blinn-Phong n·h' if spec == 'blinn' else 'Phong r·v'} specular; all other "
                   f"material parameters as in the scene (first mesh: k_a = {mat0.ka:g}, "
                   f"k_d = {mat0.kd:g}). Larger n: a smaller, sharper highlight; larger k_s: a "
                   "brighter one.", fb, text_w)
    top = heading_height(st, ft, fs) + line_height(fb) + 6 + line_height(fh) + 8
    grid_h = len(ks) * ph + (len(ks) - 1) * st.gap // 2
    height = top + grid_h + st.gap + block_height(caption, fb) + st.margin
    sh = Sheet(width, height)
    y = sh.heading(title, describe_scene(scene, cam, size), st, ft, fs)
    grid_w = len(n) * pw + (len(n) - 1) * st.gap // 2
    sh.text((left + grid_w // 2, y), "shininess n  →", fb, MUTED, anchor="ma")
    y += line_height(fb) + 6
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

    tw, th = text_width(text, f) + 4, line_height(f)
    tile = Image.new("RGB", (tw, th), BACKGROUND)
    ImageDraw.Draw(tile).text((2, 0), text, font=f, fill=MUTED)
    tile = tile.rotate(-90, expand=True)  # reads top to bottom, like the k_s axis runs
    sheet.img.paste(tile, (int(x), int(y + (length - tile.height) / 2)))
