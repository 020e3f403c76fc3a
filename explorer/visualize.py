"""Turn any Frame buffer into an 8-bit RGB picture (for the CLI, the app and the pictures).

``buffer_image(frame, name, vrange=None) -> (H, W, 3) uint8``, top-down like the buffers.
- ``color``: the final image (rounded half up, like ``Frame.rgb8``).
- ``depth``: window depth through the magma colormap over ``vrange`` (default: the covered
  pixels' min..max, so the shape shows even when depth crowds near 1); background black.
- ``coverage``: overdraw count 0..max through viridis (0 = black).
- ``normal``: world-space normal n mapped (n + 1) / 2 to RGB; background black.
- ``position``: world position mapped over ``vrange`` (default: its bounding box) to RGB.
- ``bary``: the barycentrics as RGB.
- ``face`` / ``mesh``: a distinct colour per id (golden-ratio hues); background black.
- ``front``: front-facing green, back-facing red.
- a term (``ambient``, ``diffuse``, ``specular``, ``diffuse[i]``, ``specular[i]``): its RGB
  value scaled by 1 / vrange[1] (default 1), clamped.
- ``invalid``: the colour image with NaN/inf pixels magenta, negative values cyan (what a
  RenderDoc overlay shows; the engine itself never produces either).
"""
from __future__ import annotations

import numpy as np

from pipeline.output import face_palette, to_rgb8

BUFFERS = ("color", "depth", "coverage", "normal", "position", "bary", "face", "mesh", "front",
           "ambient", "diffuse", "specular", "invalid")


def colormap(name: str) -> np.ndarray:
    """(256, 3) float64 LUT of a matplotlib colormap."""
    import matplotlib

    return np.asarray(matplotlib.colormaps[name](np.linspace(0, 1, 256)))[:, :3]


def apply_colormap(values: np.ndarray, lo: float, hi: float, name: str = "viridis",
                   mask: np.ndarray | None = None) -> np.ndarray:
    """Scalars (H, W) -> (H, W, 3) uint8 through a colormap over [lo, hi]; ~mask -> black."""
    lut = colormap(name)
    span = hi - lo if hi > lo else 1.0
    idx = np.clip(np.nan_to_num((values - lo) / span) * 255, 0, 255).astype(np.int64)
    img = lut[idx]
    if mask is not None:
        img[~mask] = 0
    return to_rgb8(img)


def buffer_names(frame) -> list[str]:
    """Every buffer name ``buffer_image`` accepts for this frame (per-light terms included)."""
    return list(BUFFERS[:9]) + list(frame.terms.keys()) + ["invalid"]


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


def buffer_image(frame, name: str, vrange=None) -> np.ndarray:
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
        p = frame.position
        if vrange is None:
            lo = p[covered].min(axis=0) if covered.any() else np.zeros(3)
            hi = p[covered].max(axis=0) if covered.any() else np.ones(3)
        else:
            lo, hi = np.full(3, vrange[0]), np.full(3, vrange[1])
        img = (p - lo) / np.where(hi > lo, hi - lo, 1)
        img[~covered] = 0
        return to_rgb8(img)
    if name == "bary":
        return to_rgb8(frame.bary)
    if name in ("face", "mesh"):
        ids = frame.face if name == "face" else frame.mesh
        img = np.zeros(ids.shape + (3,))
        img[covered] = face_palette(ids[covered])
        return to_rgb8(img)
    if name == "front":
        img = np.zeros(covered.shape + (3,))
        img[covered & frame.front] = (0.2, 0.8, 0.3)
        img[covered & ~frame.front] = (0.9, 0.2, 0.2)
        return to_rgb8(img)
    if name == "invalid":
        img = frame.color.copy()
        bad = ~np.isfinite(img).all(axis=-1)
        neg = (np.nan_to_num(img) < 0).any(axis=-1)
        out = to_rgb8(np.nan_to_num(img))
        out[neg] = (0, 255, 255)
        out[bad] = (255, 0, 255)
        return out
    if name in frame.terms:
        scale = vrange[1] if vrange else 1.0
        return to_rgb8(frame.terms[name] / (scale or 1.0))
    raise ValueError(f"unknown buffer {name!r}; choose one of {', '.join(buffer_names(frame))}")


def save_png(img: np.ndarray, path, compress_level: int = 6) -> None:
    from PIL import Image

    Image.fromarray(np.ascontiguousarray(img)).save(path, compress_level=compress_level)
