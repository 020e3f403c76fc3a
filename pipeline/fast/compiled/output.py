"""Full images from per-visible-pixel values, compiled: the Frame's lazy buffers.

Stands for ``pipeline.frame.scatter_image`` (which the Frame uses on the NumPy path): ``values``
(P, ...) at the visible pixels ``pix`` of a (H, W, ...) float64 image, ``background``
elsewhere — the same array (values converted to float64, exactly). One pass that fills the
background, one that writes the visible rows: NumPy's fancy-index assignment of a
(P, 3) transposed float32 view into a float64 image costs ~15x more (``frame.color`` after a
material change is most of that update's time).
"""
from __future__ import annotations

import numpy as np

from .jit import kernel


@kernel
def scatter_rows(pix, values, background, out):
    """out[p, c] = background[c] for every pixel p, then out[pix[k], c] = values[c, k].
    ``values`` (C, P) component-major, ``background`` (C,) float64, ``out`` (N, C) float64."""
    for p in range(out.shape[0]):
        for c in range(out.shape[1]):
            out[p, c] = background[c]
    for k in range(len(pix)):
        for c in range(out.shape[1]):
            out[pix[k], c] = values[c, k]


def scatter(size, pix, values, background=0.0):
    """``frame.scatter_image``: ``values`` (P, ...) at the visible pixels ``pix`` (P,) int64 of a
    top-down (H, W, ...) float64 image (None: a term not computed, zeros (H, W, 3))."""
    width, height = size
    if values is None:
        return np.zeros((height, width, 3))
    values = np.asarray(values)
    tail = values.shape[1:]
    if values.ndim > 2 or values.dtype not in (np.float32, np.float64) or not len(values):
        img = np.empty((width * height,) + tail, dtype=np.float64)   # (what it was not made
        img[...] = background                                        # for: as NumPy does it)
        if len(values):
            img[pix] = values
        return img.reshape((height, width) + tail)
    cm = values.reshape(len(values), -1).T                  # (C, P): a view for (P, C) views
    cm = cm if cm.flags.c_contiguous else np.ascontiguousarray(cm)
    channels = cm.shape[0]
    bg = np.array(np.broadcast_to(np.asarray(background, np.float64), (channels,)))  # (a copy:
    # always a writable array, one kernel signature)
    img = np.empty((width * height,) + tail, dtype=np.float64)
    scatter_rows(np.asarray(pix, np.int64), cm, bg, img.reshape(width * height, channels))
    return img.reshape((height, width) + tail)
