"""Pictures a notebook displays: ``frame.show("depth")``, and PNG bytes without Pillow.

``png_bytes(img)`` writes an (H, W, 3) uint8 image as a PNG with zlib alone (the standard
library), so a Frame shows in Jupyter with NumPy as the engine's only dependency.

``Picture`` is one buffer drawn as the lesson app draws it (``view.buffer_view``: the same colour
maps, the same automatic range): Jupyter shows the picture with a caption naming the buffer, what
its colours mean and the range in use (with the colour bar of a colour-mapped buffer).
``Pictures`` is a row of them. ``.array`` is the (H, W, 3) uint8 picture, ``.save(path)`` writes
the PNG; neither ever resamples: the PNG holds exactly the picture's pixels (``zoom`` only
enlarges the HTML view, nearest neighbour).
"""
from __future__ import annotations

import base64
import html
import struct
import zlib

import numpy as np

from . import view


def png_bytes(img: np.ndarray, level: int = 1) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 RGB image (top-down), written directly: every row with
    filter type 0 (none) and one zlib stream at ``level``. Lossless like any PNG, and about twice
    as fast as Pillow's ``compress_level=1`` (which tries the adaptive row filters): ~8 ms for
    512x512 instead of ~17 ms."""
    img = np.ascontiguousarray(img, dtype=np.uint8)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"png_bytes needs an (H, W, 3) uint8 image, got {img.shape}")
    h, w, _ = img.shape
    raw = np.zeros((h, w * 3 + 1), dtype=np.uint8)  # column 0: the filter byte (0 = none)
    raw[:, 1:] = img.reshape(h, w * 3)
    data = zlib.compress(raw.tobytes(), level)

    def chunk(kind: bytes, body: bytes) -> bytes:
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(kind + body)))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", data) + chunk(b"IEND", b""))


def data_url(img: np.ndarray) -> str:
    """``data:image/png;base64,...`` of an (H, W, 3) uint8 image."""
    return "data:image/png;base64," + base64.b64encode(png_bytes(img)).decode("ascii")


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def _colour_bar(colormap: str, lo: float, hi: float, width: int) -> str:
    """HTML: the colour map as a gradient from lo to hi, the two ends labelled."""
    from .colormaps import lookup_table

    table = lookup_table(colormap)
    stops = ", ".join(f"rgb({r},{g},{b}) {100 * i / 15:.1f}%" for i, (r, g, b) in
                      enumerate(table[np.linspace(0, 255, 16).round().astype(int)]))
    return (f'<div style="width:{width}px;max-width:100%;margin-top:3px">'
            f'<div style="height:10px;background:linear-gradient(to right, {stops});'
            f'border:1px solid #aaa"></div><div style="display:flex;'
            f'justify-content:space-between"><span>{_fmt(lo)}</span><span>{colormap}</span>'
            f'<span>{_fmt(hi)}</span></div></div>')


class Picture:
    """One buffer's picture: ``array`` (H, W, 3) uint8 (read-only), ``name`` (the buffer),
    ``range`` the (lo, hi) the picture was drawn with (None for a fixed mapping), ``note`` what
    its colours mean, ``colormap`` ("magma", "viridis") or None, ``zoom`` the HTML enlargement.
    Jupyter shows it as HTML (picture + caption) or PNG; ``np.asarray(picture)`` is the array."""

    def __init__(self, array, name: str = "", range=None, note: str = "",
                 colormap: str | None = None, zoom: int = 1):
        a = np.array(array, dtype=np.uint8)
        if a.ndim != 3 or a.shape[2] != 3:
            raise ValueError(f"a Picture is an (H, W, 3) uint8 image, got shape {a.shape}")
        if int(zoom) != zoom or zoom < 1:
            raise ValueError(f"zoom must be a whole number >= 1, got {zoom!r}")
        a.flags.writeable = False
        self.array, self.name, self.note = a, str(name), str(note)
        self.range = None if range is None else (float(range[0]), float(range[1]))
        self.colormap, self.zoom = colormap, int(zoom)

    @property
    def width(self) -> int:
        return self.array.shape[1]

    @property
    def height(self) -> int:
        return self.array.shape[0]

    def png(self) -> bytes:
        """The picture as PNG bytes (its pixels exactly)."""
        return png_bytes(self.array)

    def save(self, path) -> None:
        """Write the picture as a PNG file."""
        with open(path, "wb") as f:
            f.write(self.png())

    def caption(self) -> str:
        """One line: the buffer, what its colours mean, the range in use."""
        parts = [p for p in (self.name, self.note) if p]
        text = " — ".join(parts)
        if self.range is not None and self.range[0] == self.range[1]:
            text += f" (constant {_fmt(self.range[0])}: its spread is rounding)"
        elif self.range is not None:
            text += f" (range {_fmt(self.range[0])} .. {_fmt(self.range[1])})"
        return text

    def __array__(self, dtype=None, copy=None):
        return self.array if dtype is None else self.array.astype(dtype)

    def _repr_png_(self) -> bytes:
        return self.png()

    def _repr_html_(self) -> str:
        w, h = self.width * self.zoom, self.height * self.zoom
        bar = (_colour_bar(self.colormap, *self.range, w)
               if self.colormap and self.range is not None and self.range[0] < self.range[1]
               else "")
        return (f'<figure style="display:inline-block;vertical-align:top;margin:0 12px 8px 0">'
                f'<img src="{data_url(self.array)}" width="{w}" height="{h}" '
                f'alt="{html.escape(self.name, quote=True)}" style="image-rendering:pixelated;'
                f'max-width:none"><figcaption style="font-size:12px;color:#444;'
                f'max-width:{max(w, 160)}px">{html.escape(self.caption())}{bar}'
                f'</figcaption></figure>')

    def __repr__(self):
        rng = "" if self.range is None else f", range {_fmt(self.range[0])}..{_fmt(self.range[1])}"
        return f"Picture({self.name!r}, {self.width}x{self.height}{rng})"


class Pictures(list):
    """A row of ``Picture``s (a list): Jupyter shows them side by side, each with its caption
    (HTML), or as one PNG with 8 white pixels between them (``composite()``)."""

    GAP = 8

    def composite(self) -> np.ndarray:
        """(H, W, 3) uint8: the pictures left to right, top-aligned, on white."""
        if not self:
            return np.full((1, 1, 3), 255, dtype=np.uint8)
        h = max(p.height for p in self)
        w = sum(p.width for p in self) + self.GAP * (len(self) - 1)
        out = np.full((h, w, 3), 255, dtype=np.uint8)
        x = 0
        for p in self:
            out[:p.height, x:x + p.width] = p.array
            x += p.width + self.GAP
        return out

    def _repr_png_(self) -> bytes:
        return png_bytes(self.composite())

    def _repr_html_(self) -> str:
        return ('<div style="display:flex;flex-wrap:wrap;align-items:flex-start">'
                + "".join(p._repr_html_() for p in self) + "</div>")

    def __repr__(self):
        return "Pictures(" + ", ".join(repr(p) for p in self) + ")"


def show(frame, *buffers: str, vrange=None, zoom: int = 1):
    """``Frame.show``: buffer ``buffers[0]`` (default "color") as a ``Picture``, drawn as the
    lesson app draws it; several names give ``Pictures`` side by side. ``vrange`` (lo, hi) fixes
    the range of ranged buffers (default: each buffer's own, ``view.auto_range``)."""
    names = buffers or ("color",)
    pics = []
    for name in names:
        if not isinstance(name, str):
            raise TypeError(f"buffer names are strings, e.g. 'depth', got {name!r}")
        if name not in view.buffer_names(frame):
            raise ValueError(f"unknown buffer {name!r}; choose one of "
                             f"{', '.join(view.buffer_names(frame))}")
        shown = view.buffer_view(frame, name, vrange)
        pics.append(Picture(shown.image, name, shown.used, view.note(name),
                            view.COLORMAP_OF.get(name), zoom))
    return pics[0] if len(pics) == 1 else Pictures(pics)
