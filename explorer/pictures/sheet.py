"""The drawing of every picture for slides: a white sheet with the same margins and fonts (DejaVu
Sans from matplotlib's bundled fonts, else Pillow's bundled font), sizes derived from the panel
width (``Style``), text that wraps to a width (``wrap``, ``text_width``, ``line_height``,
``block_height``) and image panels pasted pixel for pixel (``Sheet.paste``: optionally enlarged
by an integer ``scale``, nearest neighbour, never resampled). Where each panel sits is recorded in
``img.info["panels"]`` ({name: (x0, y0, x1, y1)}), and ``save_picture`` writes it into the PNG as
a text chunk ``panels`` (JSON) so that tests and tools can crop panels back out of the file
(``panels_of``).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

# -- look ---------------------------------------------------------------------------------------
BACKGROUND = (255, 255, 255)
INK = (25, 25, 30)
MUTED = (95, 95, 105)
FRAME = (200, 200, 205)
ACCENT = (170, 40, 40)

#: How the pictures name each mode.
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


def text_width(text, f) -> int:
    """Width in pixels of ``text`` in font ``f``."""
    x0, _, x1, _ = f.getbbox(text)
    return int(math.ceil(x1 - min(0, x0)))


def line_height(f) -> int:
    """Height in pixels of one line of font ``f`` (ascent + descent)."""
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
            if text_width(cand, f) <= width or not line:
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


class Sheet:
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
        step = int(round(line_height(f) * spacing))
        for ln in lines:
            self.text((x, y), ln, f, fill)
            y += step
        return y

    def heading(self, title, subtitle, st, ft, fs) -> int:
        """The title (font ``ft``) and the line under it (``fs``, muted) at the top margin of
        ``st``; returns the y below them (``heading_height``)."""
        y = st.margin
        self.text((st.margin, y), title, ft)
        y += line_height(ft) + 4
        self.text((st.margin, y), subtitle, fs, MUTED)
        return y + line_height(fs) + st.gap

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


def block_height(lines, f, spacing=1.25) -> int:
    """Height in pixels of ``lines`` drawn by ``Sheet.lines`` with this ``spacing``."""
    return int(round(line_height(f) * spacing)) * len(lines)


def heading_height(st, ft, fs) -> int:
    """The height ``Sheet.heading`` takes, its top margin included."""
    return st.margin + line_height(ft) + 4 + line_height(fs) + st.gap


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


def describe_scene(scene, cam, size) -> str:
    """The line under a picture's title: size, triangles, lights, projection."""
    tris = sum(len(m.faces) for m in scene.meshes)
    kinds = {}
    for lt in scene.lights:
        kinds[type(lt).__name__] = kinds.get(type(lt).__name__, 0) + 1
    lights = ", ".join(f"{v} {k.replace('Light', '').lower()}" for k, v in kinds.items()) or "none"
    proj = (f"perspective fov {cam.fov:g}°" if cam.projection == "perspective"
            else f"orthographic height {cam.height:g}")
    return f"{size[0]}x{size[1]} px · {tris} triangles · lights: {lights} · {proj}"
