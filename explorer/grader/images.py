"""Pictures of buffers for the feedback artifacts: the student's, the expected, the difference.

All outputs are (H, W, 3) uint8, top-down. The colour heatmap is ``explorer.metrics
.error_heatmap`` (black = equal, red -> yellow -> white = growing error; cyan / magenta = covered
in only one image). Other buffers are shown on one shared scale for both sides.
"""
from __future__ import annotations

import numpy as np

import colorsys


def to_rgb8(color) -> np.ndarray:
    """float in [0, 1] -> uint8, clamped, rounded half up (as the engine's output stage)."""
    return np.floor(np.clip(color, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def face_palette(face) -> np.ndarray:
    """A distinct colour per id, (N,) int -> (N, 3) float: hues step by the golden ratio."""
    ids, where = np.unique(np.asarray(face).ravel(), return_inverse=True)
    hues = (ids.astype(np.float64) * 0.6180339887498949) % 1.0
    table = np.array([colorsys.hsv_to_rgb(h, 0.65, 0.95) for h in hues]).reshape(-1, 3)
    return table[where]  # one colour per distinct id, then gathered

from .assignments import buffer_kind, tolerance


def _scalar_image(values, lo, hi, mask):
    from explorer.visualize import apply_colormap
    return apply_colormap(np.asarray(values, dtype=float), lo, hi, "viridis", mask)


def picture(name, buf, mask, scale=None) -> np.ndarray:
    """One buffer as an image: coverage/depth through viridis, face/mesh a colour per id,
    vectors/terms as RGB (terms divided by ``scale``)."""
    kind = buffer_kind(name)
    if kind == "color":
        return np.asarray(buf, dtype=np.uint8)
    if kind == "coverage":
        return _scalar_image(buf, 0, max(int(scale or 1), 1), buf > 0)
    if kind == "depth":
        lo, hi = scale or (0.0, 1.0)
        return _scalar_image(buf, lo, hi, buf < 1.0)
    if kind in ("face", "mesh"):
        img = np.zeros(buf.shape + (3,))
        sel = buf >= 0
        img[sel] = face_palette(buf[sel])
        return to_rgb8(img)
    if kind == "normal":
        img = (np.asarray(buf) + 1) / 2
        img[~mask] = 0
        return to_rgb8(img)
    if kind == "position":
        lo, hi = scale
        return to_rgb8((np.asarray(buf) - lo) / np.where(hi > lo, hi - lo, 1))
    return to_rgb8(np.clip(np.asarray(buf, dtype=float) / (scale or 1.0), 0, 1))


def _diff(name, exp, got, mask_e, mask_g) -> np.ndarray:
    from explorer.metrics import heat_colors

    e, g = np.asarray(exp, dtype=float), np.asarray(got, dtype=float)
    err = np.abs(e - g)
    err = err.max(axis=-1) if err.ndim == 3 else err
    tol = tolerance(name)
    # 0 at the tolerance, white at 32x the largest error's share of the scale
    big = float(err.max()) if err.size else 0.0
    levels = np.where(err > tol, 4 + 251 * err / big if big > 0 else 0, 0) / 8.0
    out = heat_colors(levels, amplify=8.0)
    out[~mask_e & ~mask_g & (err <= tol)] = (40, 40, 40)
    return out


def buffer_pictures(name, exp, got, mask_e, mask_g) -> dict:
    """{"student": img, "expected": img, "diff": img} for buffer ``name``."""
    kind = buffer_kind(name)
    if kind == "color":
        from explorer.metrics import error_heatmap
        return {"student": np.asarray(got, np.uint8), "expected": np.asarray(exp, np.uint8),
                "diff": error_heatmap(exp, got, mask_a=mask_e, mask_b=mask_g)}
    scale = None
    both = np.concatenate([np.ravel(exp), np.ravel(got)]).astype(float)
    if kind == "coverage":
        scale = max(int(both.max()), 1)
    elif kind == "depth":
        d = both[both < 1.0]
        scale = (float(d.min()), float(d.max())) if d.size else (0.0, 1.0)
        if scale[1] <= scale[0]:
            scale = (scale[0], scale[0] + 1e-9)
    elif kind == "position":
        pts = np.concatenate([np.asarray(exp)[mask_e], np.asarray(got)[mask_g]])
        scale = (pts.min(axis=0), pts.max(axis=0)) if len(pts) else (np.zeros(3), np.ones(3))
    elif kind in ("ambient", "diffuse", "specular"):
        scale = max(float(np.abs(both).max()), 1e-6)
    return {"student": picture(name, got, mask_g, scale),
            "expected": picture(name, exp, mask_e, scale),
            "diff": _diff(name, exp, got, mask_e, mask_g)}
