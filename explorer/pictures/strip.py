"""The lecture's progression minimal | z-buffer | flat | Gouraud | Phong, as one picture:
``explorer strip``."""
from __future__ import annotations

from pipeline import render

from .sheet import (MODE_TITLES, MUTED, Sheet, Style, block_height, describe_scene, font,
                    heading_height, line_height, wrap)

STRIP_MODES = ("minimal", "zbuffer", "flat", "gouraud", "phong")
STRIP_NOTES = {
    "minimal": "no depth test: the last triangle drawn wins",
    "zbuffer": "nearest fragment wins",
    "flat": "one normal, one colour per face",
    "gouraud": "lit per vertex, colours interpolated",
    "phong": "normals interpolated, lit per pixel",
}

#: ``explorer strip`` without a scene: a coarse torus. It is not convex, so the minimal
#: pipeline's draw order shows the far side through the near one, and its 256 triangles are
#: coarse enough that Gouraud misses the highlight Phong draws.
STRIP_SCENE, STRIP_TESSELLATION = "torus", 16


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
    head_h = line_height(fh) + 6 + max(block_height(n, fs) for n in notes)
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
    height = (heading_height(st, ft, fs) + head_h + ph + st.gap
              + block_height(caption, fb) + st.margin)
    sh = Sheet(width, height)
    y = sh.heading(title, describe_scene(scene, cam, size), st, ft, fs)
    for i, (m, note) in enumerate(zip(STRIP_MODES, notes)):
        x = st.margin + i * (pw + st.gap)
        sh.text((x, y), f"{i + 1}. {MODE_TITLES[m]}", fh)
        sh.lines(x, y + line_height(fh) + 6, note, fs, MUTED)
        sh.paste(m, frames[m].rgb8(), x, y + head_h, scale)
    y += head_h + ph + st.gap
    sh.lines(st.margin, y, caption, fb, MUTED)
    img = sh.finish()
    img.info["frames"] = frames
    return img
