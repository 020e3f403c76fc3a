"""Buffers as pictures: how the app, the command line and a notebook draw every Frame buffer.

``buffer_image(frame, name, vrange=None) -> (H, W, 3) uint8``, top-down like the buffers:
- ``color``: the final image (rounded half up, like ``Frame.rgb8``).
- ``depth``: window depth through the magma colour map over ``vrange`` (default: the covered
  pixels' min..max, so the shape shows even when depth crowds near 1); background black.
- ``coverage``: overdraw count 0..max through viridis (0 = black).
- ``normal``: world-space normal n mapped (n + 1) / 2 to RGB; background black.
- ``position``: world position mapped over ``vrange`` (default: its bounding box) to RGB.
- ``bary``: the barycentrics as RGB.
- ``face`` / ``mesh``: a distinct colour per id (golden-ratio hues); background black.
- ``front``: front-facing green, back-facing red.
- a term (``ambient``, ``diffuse``, ``specular``, ``diffuse[i]``, ``specular[i]``, ``shader``):
  its RGB value scaled by 1 / vrange[1] (default 1), clamped.
- ``invalid``: the colour image with NaN/inf pixels magenta, negative values cyan (what a
  RenderDoc overlay shows; the engine itself never produces either).

``buffer_view(frame, name, vrange=None) -> BufferView`` (the picture and the range in use) is
what the lesson app's buffer view shows (and ``Frame.show``): with ``vrange`` None the range
comes from the buffer itself (``auto_range``), and the range returned is exactly the one the
picture was made with:
- ``depth``: min..max window depth over the covered pixels;
- ``coverage``: 0..max overdraw;
- ``position``: the smallest and largest world coordinate of any covered pixel (one range for
  x, y and z, so the colours compare across channels);
- a term: 0..its largest value, so a dim term (k_a I_a C is ~0.1) fills the picture instead of
  looking black; with a range, (term - lo) / (hi - lo).
Buffers with a fixed mapping (colour, normal, barycentrics, ids, front/back, invalid) have no
range: ``auto_range`` returns None. A buffer whose own range is within rounding of a single
value (the depth of a plane seen face-on: ~1e-16 of spread) is drawn as that constant (the
colour scale's middle), never stretched over the whole scale: ``BufferView.constant`` says so.
NumPy only (the colour maps are tables in ``colormaps``).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .colormaps import apply_colormap
from .output import face_palette, to_rgb8

BUFFERS = ("color", "depth", "coverage", "normal", "position", "bary", "face", "mesh", "front",
           "ambient", "diffuse", "specular", "invalid")

#: Buffers whose picture depends on a value range (and every term).
RANGED = ("depth", "coverage", "position")

#: What each picture shows, one line per buffer (a term's per-light buffers share its line).
NOTES = {
    "color": "final colour: clamped and rounded to 8 bits",
    "depth": "window depth in [0, 1] (0 = near plane) through magma over the range; "
             "background black",
    "coverage": "overdraw: fragments per pixel before the depth test (viridis, 0 = black)",
    "normal": "world-space normal n as (n + 1) / 2",
    "position": "world-space position over its bounding box (or the range)",
    "bary": "perspective-correct barycentrics of the visible fragment as RGB",
    "face": "a distinct colour per visible triangle (face id)",
    "mesh": "a distinct colour per mesh",
    "front": "front-facing green, back-facing red",
    "ambient": "k_a I_a C, scaled by 1 / range max",
    "diffuse": "sum over lights of k_d I_i C max(0, n·l_i), scaled by 1 / range max",
    "specular": "sum over lights of k_s I_i C_s spec_i^n, scaled by 1 / range max",
    "shader": "the shader's output at the pixels, scaled by 1 / range max",
    "invalid": "NaN/inf magenta, negative cyan, else the colour",
}

#: The colour map of each scalar buffer (the others are drawn as RGB).
COLORMAP_OF = {"depth": "magma", "coverage": "viridis"}


#: A value range whose spread is at most this fraction of its magnitude (at least of 1) is
#: rounding: a float64 computation's noise is ~1e-16 of the value, any real variation over a
#: picture of a few hundred pixels far more than this.
ROUNDING = 1e-9


def rounding_constant(lo: float, hi: float) -> float | None:
    """The one value a range stands for if its spread is rounding (``ROUNDING``), else None
    (the depth of a plane seen face-on varies by ~1e-16: shown as constant, not stretched)."""
    if hi - lo <= ROUNDING * max(1.0, abs(lo), abs(hi)):
        return (lo + hi) / 2
    return None


class BufferView(NamedTuple):
    """``image`` (H, W, 3) uint8; ``used`` the (lo, hi) range it was made with (None: a fixed
    mapping); ``constant`` the buffer's one value where its spread is rounding (else None) and
    ``spread`` that spread (hi - lo of the buffer's own values)."""

    image: np.ndarray
    used: tuple | None
    constant: float | None = None
    spread: float = 0.0


def buffer_names(frame) -> list[str]:
    """Every buffer name ``buffer_image`` accepts for this frame (per-light terms included)."""
    return list(BUFFERS[:9]) + list(frame.terms.keys()) + ["invalid"]


#: The per-light terms ``diffuse[i]`` and ``specular[i]``.
LIGHT_NOTES = {
    "diffuse": "light {i}'s own term k_d I_{i} C max(0, n·l_{i}), scaled by 1 / range max",
    "specular": "light {i}'s own term k_s I_{i} C_s spec_{i}^n, scaled by 1 / range max",
}


def note(name: str) -> str:
    """The one-line description of buffer ``name``'s picture."""
    base, _, rest = name.partition("[")
    if rest and base in LIGHT_NOTES:
        return LIGHT_NOTES[base].format(i=rest.rstrip("]"))
    return NOTES.get(base, "")


def _ids_image(ids, covered) -> np.ndarray:
    img = np.zeros(ids.shape + (3,))
    img[covered] = face_palette(ids[covered])
    return to_rgb8(img)


def _position_image(frame, covered, vrange) -> np.ndarray:
    p = frame.position
    if vrange is None:
        lo = p[covered].min(axis=0) if covered.any() else np.zeros(3)
        hi = p[covered].max(axis=0) if covered.any() else np.ones(3)
    else:
        lo, hi = np.full(3, vrange[0]), np.full(3, vrange[1])
    img = (p - lo) / np.where(hi > lo, hi - lo, 1)
    img[~covered] = 0
    return to_rgb8(img)


def _invalid_image(frame) -> np.ndarray:
    img = frame.color.copy()
    bad = ~np.isfinite(img).all(axis=-1)
    neg = (np.nan_to_num(img) < 0).any(axis=-1)
    out = to_rgb8(np.nan_to_num(img))
    out[neg] = (0, 255, 255)
    out[bad] = (255, 0, 255)
    return out


def buffer_image(frame, name: str, vrange=None) -> np.ndarray:
    """(H, W, 3) uint8 picture of buffer ``name`` of ``frame`` (see the module docstring)."""
    covered = frame.face >= 0
    if name == "color":
        return frame.rgb8()
    if name == "depth":
        d = frame.depth
        if vrange is None:
            vrange = (float(d[covered].min()), float(d[covered].max())) if covered.any() else (0, 1)
            c = rounding_constant(*vrange)
            if c is not None:   # constant: the middle of the scale, not rounding noise stretched
                vrange = (c - 1.0, c + 1.0)
        return apply_colormap(d, *vrange, "magma", covered)
    if name == "coverage":
        c = frame.coverage
        hi = vrange[1] if vrange else max(int(c.max()), 1)
        return apply_colormap(c.astype(float), 0, hi, "viridis", c > 0)
    if name == "normal":
        img = (frame.normal + 1) / 2
        img[~covered] = 0
        return to_rgb8(img)
    if name == "position":
        return _position_image(frame, covered, vrange)
    if name == "bary":
        return to_rgb8(frame.bary)
    if name in ("face", "mesh"):
        return _ids_image(frame.face if name == "face" else frame.mesh, covered)
    if name == "front":
        img = np.zeros(covered.shape + (3,))
        img[covered & frame.front] = (0.2, 0.8, 0.3)
        img[covered & ~frame.front] = (0.9, 0.2, 0.2)
        return to_rgb8(img)
    if name == "invalid":
        return _invalid_image(frame)
    if name in frame.terms:
        scale = vrange[1] if vrange else 1.0
        return to_rgb8(frame.terms[name] / (scale or 1.0))
    raise ValueError(f"unknown buffer {name!r}; choose one of {', '.join(buffer_names(frame))}")


def has_range(frame, name: str) -> bool:
    """Does buffer ``name``'s picture depend on a value range?"""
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
