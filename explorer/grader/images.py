"""Pictures of buffers for the feedback: the student's, the expected, the difference — as PNG
files next to results.json (a local grading) and as one small inline picture in the feedback
itself (Gradescope shows students results.json, never files), with a sentence that says the
same in words for a reader whose page shows no pictures.

All images are (H, W, 3) uint8, top-down. The colour heatmap is ``explorer.metrics
.error_heatmap`` (black = equal, red -> yellow -> white = growing error; cyan / magenta = covered
in only one image). Other buffers are shown on one shared scale for both sides. Grading needs
NumPy and Pillow only (no matplotlib: scalar buffers use the ramp below).
"""
from __future__ import annotations

import base64
import colorsys
import io

import numpy as np

from .assignments import buffer_kind, tolerance

#: Largest inline picture (bytes of PNG) put into the feedback; a larger one is left out and
#: only described.
MAX_INLINE_BYTES = 24 << 10
#: Dark blue -> teal -> green -> yellow: the ramp of scalar buffers (coverage, depth).
_RAMP = np.array([[0.27, 0.00, 0.33], [0.23, 0.32, 0.55], [0.13, 0.57, 0.55],
                  [0.37, 0.79, 0.38], [0.99, 0.91, 0.14]])


def to_rgb8(color) -> np.ndarray:
    """float in [0, 1] -> uint8, clamped, rounded half up (as the engine's output stage)."""
    return np.floor(np.clip(color, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def face_palette(face) -> np.ndarray:
    """A distinct colour per id, (N,) int -> (N, 3) float: hues step by the golden ratio."""
    ids, where = np.unique(np.asarray(face).ravel(), return_inverse=True)
    hues = (ids.astype(np.float64) * 0.6180339887498949) % 1.0
    table = np.array([colorsys.hsv_to_rgb(h, 0.65, 0.95) for h in hues]).reshape(-1, 3)
    return table[where]  # one colour per distinct id, then gathered


def _scalar_image(values, lo, hi, mask):
    t = np.clip((np.asarray(values, dtype=float) - lo) / (hi - lo if hi > lo else 1.0), 0, 1)
    x = t * (len(_RAMP) - 1)
    i = np.minimum(x.astype(int), len(_RAMP) - 2)
    f = (x - i)[..., None]
    img = _RAMP[i] * (1 - f) + _RAMP[i + 1] * f
    img[~mask] = 0
    return to_rgb8(img)


def picture(name, buf, mask, scale=None) -> np.ndarray:
    """One buffer as an image: coverage/depth on a ramp, face/mesh a colour per id,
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
    elif kind not in ("normal", "bary"):  # a term: one scale for both sides
        scale = max(float(np.abs(both).max()), 1e-6)
    return {"student": picture(name, got, mask_g, scale),
            "expected": picture(name, exp, mask_e, scale),
            "diff": _diff(name, exp, got, mask_e, mask_g)}


# ---------------------------------------------------------------------------------------------
def png_bytes(img: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(img)).save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def strip(pics: dict, gap: int = 2) -> np.ndarray:
    """yours | expected | difference side by side, with a grey gap between them."""
    panels = [pics["student"], pics["expected"], pics["diff"]]
    h = max(p.shape[0] for p in panels)
    sep = np.full((h, gap, 3), 128, np.uint8)
    parts = []
    for p in panels:
        parts += [np.pad(p, ((0, h - p.shape[0]), (0, 0), (0, 0))), sep]
    return np.concatenate(parts[:-1], axis=1)


def where_words(wrong: np.ndarray, covered: np.ndarray) -> str:
    """Where in the object the wrong pixels lie, in words ("in the upper left", "all over")."""
    if not wrong.any():
        return "nowhere"
    share = wrong.sum() / max(int(covered.sum()), 1)
    if share > 0.6:
        return "almost everywhere on the object"
    ys, xs = np.nonzero(covered if covered.any() else wrong)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    wy, wx = np.nonzero(wrong)
    cy = (wy.mean() - y0) / max(y1 - y0, 1)
    cx = (wx.mean() - x0) / max(x1 - x0, 1)
    spread = max(wy.std() / max(y1 - y0, 1), wx.std() / max(x1 - x0, 1))
    if spread > 0.3:
        return "spread over the object"
    vert = "upper " if cy < 0.36 else ("lower " if cy > 0.64 else "")
    horiz = "left" if cx < 0.36 else ("right" if cx > 0.64 else "")
    if not vert and not horiz:
        return "in the middle of the object"
    return f"in the {(vert + horiz).strip() or 'middle'} part of the object"


def inline(pics: dict, caption: str) -> str:
    """Markdown: the strip as a small PNG data URL (left out when too large) and the caption
    that says in words what it shows."""
    data = png_bytes(strip(pics))
    if len(data) > MAX_INLINE_BYTES:
        return f"*(Picture left out: too large for the feedback.)* {caption}"
    url = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
    return f"![yours | expected | difference]({url})\n\n{caption}"
