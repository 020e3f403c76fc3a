"""A clickable, pixel-exact image for the lesson app.

``ClickImage`` shows a PNG (a ``data:`` URL, lossless, so the browser shows exactly the
engine's uint8 pixels, ``image-rendering: pixelated``, at its natural size) and reports a click as
``clicked = [x, y, t]`` in IMAGE pixels (column x, row y from the top; t a click counter from the
browser), whatever the displayed size.
"""
from __future__ import annotations

import base64
import io
import os

import numpy as np
import param
from panel.pane import HTML
from panel.reactive import ReactiveHTML

from pipeline.picture import png_bytes  # (the app's pictures are the engine's PNGs)

__all__ = ["png_bytes", "bmp_bytes", "data_url", "ClickImage", "IMAGE_FORMAT"]


def picture_png(img) -> bytes:
    """PNG bytes of a Pillow image (a picture of ``explorer.pictures``), fast to encode."""
    buf = io.BytesIO()
    img.save(buf, format="png", compress_level=1)
    return buf.getvalue()


def bmp_bytes(img: np.ndarray) -> bytes:
    """Uncompressed 24-bit BMP bytes of an (H, W, 3) uint8 RGB image (top-down)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(img, dtype=np.uint8)).save(buf, format="bmp")
    return buf.getvalue()


#: Image format of the data URLs: "png" (``png_bytes``) or "bmp" (uncompressed, 1 MB at 512x512:
#: measured no faster end to end).
IMAGE_FORMAT = os.environ.get("EXPLORER_IMAGE_FORMAT", "png")


def data_url(img: np.ndarray, fmt: str | None = None) -> str:
    """``data:image/png;base64,...`` (or bmp) of an (H, W, 3) uint8 image: lossless either way."""
    fmt = fmt or IMAGE_FORMAT
    data = bmp_bytes(img) if fmt == "bmp" else png_bytes(img)
    return f"data:image/{fmt};base64," + base64.b64encode(data).decode("ascii")


class Undesigned:
    """A pane that is updated with every slider press (the final image, the status line) and
    has nothing for a design to style: it skips Panel's design lookup on each update (~1 ms of
    the server's time per update; ``_update_design`` and ``_design`` are Panel internals,
    checked with Panel 1.9)."""

    def _update_design(self, *_):
        self._design = None


class ClickImage(Undesigned, ReactiveHTML):
    """An <img> whose clicks come back as image-pixel coordinates."""

    src = param.String(default="", doc="data: URL of the PNG")
    clicked = param.List(default=[], doc="[x, y, t]: image pixel of the last click")
    version = param.Integer(default=0, doc="bumped with every new image (tests wait on it)")

    # src and version are set by scripts, not templated attributes: a templated attribute is
    # watched by a MutationObserver that would send every new data URL back to the server.
    _template = """<img id="img" class="pe-img"
      style="image-rendering: pixelated; cursor: crosshair; display: block; max-width: none"
      onpointerdown="${script('click')}"></img>"""

    _scripts = {
        "render": "if (data.src) { img.src = data.src }; img.dataset.version = data.version",
        "src": "img.src = data.src",
        "version": "img.dataset.version = data.version",
        "click": """
          // pointer events carry fractional offsetX/Y (click events are rounded to whole CSS
          // pixels, which misses by one when the image's box starts at a fractional position).
          const cw = img.clientWidth || 1, ch = img.clientHeight || 1;
          const w = img.naturalWidth || cw, h = img.naturalHeight || ch;
          const x = Math.floor(event.offsetX * w / cw);
          const y = Math.floor(event.offsetY * h / ch);
          state.count = (state.count || 0) + 1;
          data.clicked = [Math.min(Math.max(x, 0), w - 1), Math.min(Math.max(y, 0), h - 1),
                          state.count];
        """,
    }


class PlainHTML(Undesigned, HTML):
    """An HTML pane without a design (see ``Undesigned``), for text that changes often."""
