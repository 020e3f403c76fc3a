"""Stage 7 — output: clamp, quantise to 8 bits, and colours for unlit modes.

Colours stay linear floats in [0, 1] through shading; only here are they turned into bytes.
Rounding is half up (floor(c * 255 + 0.5)), as the OpenGL reference does, never truncation.
No gamma is applied.
"""
from __future__ import annotations

import numpy as np


def to_rgb8(color: np.ndarray) -> np.ndarray:
    """(H, W, 3) float in [0, 1] -> (H, W, 3) uint8, clamped, rounded half up."""
    return np.floor(np.clip(color, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def compose(terms: dict) -> np.ndarray:
    """The colour of every visible pixel, (P, 3) clamped to [0, 1]: the lighting model's sum,
    ambient + each light's diffuse and specular term (``terms`` of the shading stage), or the
    unlit colour, or a shader's. Summed channel by channel, in place: (3, P) rows (the result is their
    transposed view), no (P, 3) temporaries, in the shading precision (float64 for unlit)."""
    if "unlit" in terms or "shader" in terms:     # the unlit colour, or a shader's output
        lit = np.array(terms["unlit" if "unlit" in terms else "shader"], dtype=np.float64)
    else:
        amb = np.asarray(terms["ambient"])
        dt = np.float32 if amb.dtype == np.float32 else np.float64
        todo = [t for t in terms["diffuse"] + terms["specular"] if t is not None]
        if amb.strides[0] == 0 and len(amb) and todo and hasattr(todo[0], "scale"):
            # One ambient colour (the usual case): the first term written, then the ambient
            # added to it — a + t is t + a, so the same numbers, one pass fewer per channel
            # than copying the ambient out first.
            first = todo.pop(0)
            lit = np.empty((3, len(amb)), dtype=dt)
            for c in range(3):
                np.multiply(first.scale, float(first.rgb[c]), out=lit[c])
                lit[c] += amb[0, c]
        else:
            lit = np.array(amb.T, dtype=dt)
        for t in todo:
            if hasattr(t, "scale"):         # a ScaledColor: scale (P,) x rgb (3,)
                for c in range(3):
                    lit[c] += t.scale * float(t.rgb[c])
            else:
                lit += np.asarray(t).T
        lit = lit.T
    return np.clip(lit, 0.0, 1.0, out=lit)


def pack_rgb8(color: np.ndarray) -> np.ndarray:
    """(N, 3) float in [0, 1] (already clamped) -> (N,) little-endian uint32 with R, G, B in
    bytes 0, 1, 2 (byte 3 zero), rounded half up exactly as ``to_rgb8``: c * 255 + 0.5 is at
    least 0.5, so the integer conversion's truncation is the floor. One 4-byte word per pixel
    lets an image be filled with one 1-D scatter instead of a scatter of 3-byte rows (~3x
    faster at 512x512)."""
    out = None
    for c in range(3):
        v = color[:, c] * 255.0
        v += 0.5
        word = v.astype("<u4")
        if out is None:
            out = word
        else:
            word <<= 8 * c
            out |= word
    return out if out is not None else np.zeros(0, "<u4")


def face_palette(face: np.ndarray) -> np.ndarray:
    """A distinct, stable colour per face id: (N,) int -> (N, 3) float64 in [0, 1].
    Hues step by the golden ratio so neighbouring ids differ strongly (used to show draw order
    in the minimal pipeline, and face ids)."""
    hue = (np.asarray(face, dtype=np.float64) * 0.6180339887498949) % 1.0
    return hsv_to_rgb(hue, 0.65, 0.95)


def hsv_to_rgb(h, s, v) -> np.ndarray:
    """Vectorised HSV -> RGB, h (N,) in [0, 1), s and v scalars or (N,)."""
    h6 = np.asarray(h) * 6.0
    i = np.floor(h6).astype(int) % 6
    f = h6 - np.floor(h6)
    s, v = np.broadcast_to(s, h6.shape), np.broadcast_to(v, h6.shape)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    table = np.stack([np.stack(c, axis=-1) for c in
                      ((v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q))])
    return table[i, np.arange(len(h6))]
