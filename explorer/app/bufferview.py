"""What the buffer view shows: ``buffer_view(frame, name, vrange) -> BufferView``.

The page's range boxes always show the range the picture was made with. With "auto range" on,
the range comes from the buffer itself (``auto_range``) and is passed to
``explorer.visualize.buffer_image`` explicitly, so the numbers in the boxes are exactly the ones
used:
- ``depth``: min..max window depth over the covered pixels (the shape shows even when depth
  crowds near 1);
- ``coverage``: 0..max overdraw;
- ``position``: the smallest and largest world coordinate of any covered pixel (one range for
  x, y and z, so the colours compare across channels);
- a term (``ambient``, ``diffuse[1]``, ...): 0..its largest value, so a dim term (k_a I_a C is
  ~0.1) fills the picture instead of looking black.
Buffers with a fixed mapping (colour, normal, barycentrics, ids, front/back, invalid) have no
range: ``auto_range`` returns None.

A buffer whose own range is within rounding of a single value (the depth of a plane seen
face-on: 1e-16 of spread) is shown as that constant (the colour scale's middle), never
stretched over the whole scale: ``BufferView.constant`` says so.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from explorer.visualize import apply_colormap, buffer_image, rounding_constant

#: Buffers whose picture depends on a value range.
RANGED = ("depth", "coverage", "position")

class BufferView(NamedTuple):
    """``image`` (H, W, 3) uint8; ``used`` the (lo, hi) range it was made with (None: a fixed
    mapping); ``constant`` the buffer's one value where its spread is rounding (else None) and
    ``spread`` that spread (hi - lo of the buffer's own values)."""

    image: np.ndarray
    used: tuple | None
    constant: float | None = None
    spread: float = 0.0




def has_range(frame, name: str) -> bool:
    return name in RANGED or name in frame.terms


def auto_range(frame, name: str):
    """(lo, hi) floats of the buffer's own values (see the module docstring), or None."""
    covered = frame.face >= 0
    if name == "depth":
        d = frame.depth[covered]
        return (float(d.min()), float(d.max())) if d.size else (0.0, 1.0)
    if name == "coverage":
        return 0.0, float(max(int(frame.coverage.max()), 1))
    if name == "position":
        p = frame.position[covered]
        return (float(p.min()), float(p.max())) if p.size else (0.0, 1.0)
    if name in frame.terms:
        t = frame.terms[name][covered]
        hi = float(t.max()) if t.size else 0.0
        return 0.0, (hi if hi > 0 else 1.0)
    return None


def buffer_view(frame, name: str, vrange=None) -> BufferView:
    """The picture of buffer ``name`` (see ``BufferView``). ``vrange`` None: the auto range."""
    if not has_range(frame, name):
        return BufferView(buffer_image(frame, name), None)
    used = auto_range(frame, name) if vrange is None else (float(vrange[0]), float(vrange[1]))
    lo, hi = used
    if vrange is None and name == "depth":
        value = rounding_constant(lo, hi)
        if value is not None:   # one value: the scale's middle colour, on the covered pixels
            covered = frame.face >= 0
            img = apply_colormap(np.where(covered, 0.5, 0.0), 0.0, 1.0, "magma", covered)
            return BufferView(img, (value, value), value, hi - lo)
    if name == "coverage":  # both ends of the range apply (buffer_image maps 0..hi)
        c = frame.coverage
        return BufferView(apply_colormap(c.astype(float), lo, hi, "viridis", c > 0), used)
    if name in frame.terms:  # (term - lo) / (hi - lo), rounded half up like the output stage
        span = hi - lo if hi > lo else 1.0
        x = np.clip(np.nan_to_num((frame.terms[name] - lo) / span), 0.0, 1.0)
        return BufferView(np.floor(x * 255.0 + 0.5).astype(np.uint8), used)
    return BufferView(np.asarray(buffer_image(frame, name, used)), used)
