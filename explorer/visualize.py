"""Turn any Frame buffer into an 8-bit RGB picture (for the CLI, the app and the pictures).

``buffer_image(frame, name, vrange=None) -> (H, W, 3) uint8``, top-down like the buffers. The
mapping itself lives in the engine (``pipeline.view``: pure NumPy, so ``Frame.show`` draws the
same pictures without this package); this module re-exports it, adds ``colormap`` (any
matplotlib colour map as a float table) and ``save_png`` (Pillow).
"""
from __future__ import annotations

import numpy as np

from pipeline import colormaps
from pipeline.view import BUFFERS, buffer_image, buffer_names, rounding_constant

__all__ = ["BUFFERS", "buffer_image", "buffer_names", "rounding_constant", "colormap",
           "apply_colormap", "save_png"]


def colormap(name: str) -> np.ndarray:
    """(256, 3) float64 LUT of a matplotlib colormap."""
    import matplotlib

    return np.asarray(matplotlib.colormaps[name](np.linspace(0, 1, 256)))[:, :3]


def apply_colormap(values: np.ndarray, lo: float, hi: float, name: str = "viridis",
                   mask: np.ndarray | None = None) -> np.ndarray:
    """Scalars (H, W) -> (H, W, 3) uint8 through a colormap over [lo, hi]; ~mask -> black.
    ``magma`` and ``viridis`` come from the engine's tables; any other matplotlib name works."""
    table = name if name in colormaps.COLORMAPS else colormap(name)
    return colormaps.apply_colormap(values, lo, hi, table, mask)


def save_png(img: np.ndarray, path, compress_level: int = 6) -> None:
    from PIL import Image

    Image.fromarray(np.ascontiguousarray(img)).save(path, compress_level=compress_level)
