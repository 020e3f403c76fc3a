"""Image-comparison metrics shared by the agreement tests, the autograder and the comparison pictures.

Images are top-down, shape (H, W, 3): either uint8 levels 0..255, or floats in [0, 1] that are
quantised the way the engine's output stage and the GPU do it: ``floor(clip(x, 0, 1) * 255 + 0.5)``
(round half up). Every error below is in 8-bit levels (1 level = 1/255).

Masks are (H, W) bool coverage: True where a triangle was drawn (e.g. ``Frame.depth < 1`` or
``RefResult.coverage``). Colour errors are measured only where BOTH images are covered, so that a
silhouette that differs by one pixel is reported once, as a coverage mismatch, and not again as a
255-level colour error. Without masks every pixel is compared (background included).

Pure NumPy: no matplotlib, no VTK.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def to_levels(img) -> np.ndarray:
    """(H, W, 3) uint8 or float in [0, 1] -> (H, W, 3) int16 levels 0..255.

    Floats are clamped to [0, 1] and rounded half up (``floor(x * 255 + 0.5)``); NaN becomes 0.
    A 4th (alpha) channel is dropped. int16 so that differences cannot wrap around."""
    a = np.asarray(img)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValueError(f"an image must have shape (H, W, 3), got {a.shape}")
    a = a[:, :, :3]
    if a.dtype == np.uint8:
        return a.astype(np.int16)
    if np.issubdtype(a.dtype, np.integer) or a.dtype == bool:
        raise ValueError(f"integer images must be uint8, got {a.dtype}")
    f = np.nan_to_num(a.astype(np.float64), nan=0.0)
    return np.floor(np.clip(f, 0.0, 1.0) * 255.0 + 0.5).astype(np.int16)


def _mask(mask, shape, name):
    if mask is None:
        return None
    m = np.asarray(mask)
    if m.shape != shape:
        raise ValueError(f"{name} must have shape {shape} (H, W), got {m.shape}")
    return m.astype(bool)


@dataclass(frozen=True)
class Metrics:
    """The difference between two images ``a`` and ``b``.

    - ``shape``              (H, W) of the images.
    - ``covered_a``, ``covered_b``  pixels covered in each (H*W when no masks were given).
    - ``covered_either``     pixels covered in at least one of the two.
    - ``coverage_mismatch``  pixels covered in exactly one of the two images.
    - ``coverage_mismatch_share``  that count / pixels covered in either (0.0 if none is covered).
    - ``compared``           pixels compared for colour: covered in both (all pixels without masks).
    - ``max_abs``            int, largest |a - b| over compared pixels and channels, in levels.
    - ``mean_abs``           float, mean |a - b| over compared pixels and channels, in levels.
    - ``psnr``               float dB, ``10 log10(255^2 / MSE)`` over compared pixels and channels;
      ``inf`` when the compared pixels are equal.
    - ``share_over_2``       share of compared pixels whose largest channel error exceeds 2 levels.
    - ``worst_pixel``        (x, y) = (column, row, top-down) of a pixel with error ``max_abs``,
      or None if nothing was compared or the images are equal there.

    With ``compared == 0`` the colour statistics are ``max_abs = 0`` and NaN for the others.
    """

    shape: tuple
    covered_a: int
    covered_b: int
    covered_either: int
    coverage_mismatch: int
    coverage_mismatch_share: float
    compared: int
    max_abs: int
    mean_abs: float
    psnr: float
    share_over_2: float
    worst_pixel: tuple | None

    def summary(self) -> str:
        """One line of text, e.g. ``"compared 1200 px: max 1 level at (12, 30), mean 0.013, PSNR
        61.2 dB, 0.00% > 2 levels; coverage mismatch 0 of 1200 px (0.000%)"``."""
        if self.compared == 0:
            colour = "no pixel covered in both images"
        else:
            where = f" at {self.worst_pixel}" if self.worst_pixel is not None else ""
            psnr = "inf" if math.isinf(self.psnr) else f"{self.psnr:.1f}"
            colour = (f"compared {self.compared} px: max {self.max_abs} "
                      f"level{'s' if self.max_abs != 1 else ''}{where}, mean {self.mean_abs:.3f}, "
                      f"PSNR {psnr} dB, {100 * self.share_over_2:.2f}% > 2 levels")
        return (f"{colour}; coverage mismatch {self.coverage_mismatch} of "
                f"{self.covered_either} px "
                f"({100 * self.coverage_mismatch_share:.3f}%)")


def compare_images(a, b, mask_a=None, mask_b=None) -> Metrics:
    """Compare two (H, W, 3) images (uint8, or float in [0, 1]; see ``to_levels``).

    ``mask_a`` / ``mask_b``: (H, W) bool coverage of each image. If only one is given it is used
    for both. Without masks, all pixels are compared and the coverage mismatch is 0.
    """
    la, lb = to_levels(a), to_levels(b)
    if la.shape != lb.shape:
        raise ValueError(f"images differ in shape: {la.shape} vs {lb.shape}")
    hw = la.shape[:2]
    ma, mb = _mask(mask_a, hw, "mask_a"), _mask(mask_b, hw, "mask_b")
    if ma is None and mb is None:
        ma = mb = np.ones(hw, dtype=bool)
    elif ma is None:
        ma = mb
    elif mb is None:
        mb = ma
    both = ma & mb
    union = int(np.count_nonzero(ma | mb))
    mismatch = int(np.count_nonzero(ma ^ mb))

    err = np.abs(la - lb)                     # (H, W, 3) int16 levels
    e = err[both]                             # (N, 3)
    n = int(e.shape[0])
    if n == 0:
        max_abs, mean_abs, psnr, over2, worst = 0, math.nan, math.nan, math.nan, None
    else:
        max_abs = int(e.max())
        mean_abs = float(e.mean())
        mse = float(np.mean(e.astype(np.float64) ** 2))
        psnr = math.inf if mse == 0 else 10.0 * math.log10(255.0 ** 2 / mse)
        over2 = float(np.count_nonzero(e.max(axis=1) > 2)) / n
        worst = None
        if max_abs > 0:
            per_pixel = np.where(both, err.max(axis=2), -1)
            row, col = np.unravel_index(int(np.argmax(per_pixel)), hw)
            worst = (int(col), int(row))
    return Metrics(shape=tuple(int(s) for s in hw), covered_a=int(ma.sum()),
                   covered_b=int(mb.sum()), covered_either=union, coverage_mismatch=mismatch,
                   coverage_mismatch_share=(mismatch / union) if union else 0.0,
                   compared=n, max_abs=max_abs, mean_abs=mean_abs, psnr=psnr,
                   share_over_2=over2, worst_pixel=worst)


# --------------------------------------------------------------------------------------------
#: Heatmap colours for pixels that are not compared (see ``error_heatmap``), uint8 RGB.
ONLY_A = (0, 255, 255)      # cyan: covered in a only
ONLY_B = (255, 0, 255)      # magenta: covered in b only
NEITHER = (40, 40, 40)      # dark grey: covered in neither (background)


def heat_colors(levels, amplify: float = 8.0) -> np.ndarray:
    """The heatmap scale: error ``levels`` (any shape, in 8-bit levels) -> (..., 3) uint8 RGB.

    ``t = clip(levels * amplify / 255, 0, 1)`` through black -> red -> yellow -> white
    ("hot"): R = clip(3t), G = clip(3t - 1), B = clip(3t - 2). So 0 is black, an error of
    ``255 / (3 amplify)`` levels is pure red, ``2 * 255 / (3 amplify)`` yellow, and
    ``255 / amplify`` levels or more white. With the default ``amplify=8``: 1 level is a dark red
    (R = 24), about 10.6 levels red, 21 yellow, 32 or more white."""
    if not (amplify > 0 and math.isfinite(amplify)):
        raise ValueError(f"amplify must be a finite number > 0, got {amplify!r}")
    t = np.clip(np.asarray(levels, dtype=np.float64) * (amplify / 255.0), 0.0, 1.0)
    rgb = np.stack([np.clip(3 * t, 0, 1), np.clip(3 * t - 1, 0, 1), np.clip(3 * t - 2, 0, 1)],
                   axis=-1)
    return np.floor(rgb * 255.0 + 0.5).astype(np.uint8)


def error_heatmap(a, b, amplify: float = 8.0, mask_a=None, mask_b=None) -> np.ndarray:
    """(H, W, 3) uint8 RGB picture of where and how much ``a`` and ``b`` differ, top-down.

    Each compared pixel shows its largest channel error through ``heat_colors`` (black = equal,
    white = ``255 / amplify`` levels or more). With masks: pixels covered in ``a`` only are
    ``ONLY_A`` (cyan), in ``b`` only ``ONLY_B`` (magenta), in neither ``NEITHER`` (dark grey).
    Masks follow ``compare_images``: one mask given is used for both; none compares every pixel.
    """
    la, lb = to_levels(a), to_levels(b)
    if la.shape != lb.shape:
        raise ValueError(f"images differ in shape: {la.shape} vs {lb.shape}")
    hw = la.shape[:2]
    ma, mb = _mask(mask_a, hw, "mask_a"), _mask(mask_b, hw, "mask_b")
    out = heat_colors(np.abs(la - lb).max(axis=2), amplify)
    if ma is None and mb is None:
        return out
    ma = mb if ma is None else ma
    mb = ma if mb is None else mb
    out[ma & ~mb] = ONLY_A
    out[~ma & mb] = ONLY_B
    out[~ma & ~mb] = NEITHER
    return out


# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DepthMetrics:
    """|depth_a - depth_b| in window-depth units ([0, 1]) over ``compared`` pixels: ``max_abs``,
    ``median_abs`` and ``mean_abs`` (NaN when nothing is compared)."""

    compared: int
    max_abs: float
    median_abs: float
    mean_abs: float

    def summary(self) -> str:
        return (f"depth over {self.compared} px: max {self.max_abs:.3g}, "
                f"median {self.median_abs:.3g}, mean {self.mean_abs:.3g}")


def compare_depth(depth_a, depth_b, mask=None) -> DepthMetrics:
    """Compare two (H, W) float window-depth buffers (1.0 = background). ``mask`` (H, W) bool
    selects the pixels (default: where both are < 1, i.e. covered in both)."""
    da = np.asarray(depth_a, dtype=np.float64)
    db = np.asarray(depth_b, dtype=np.float64)
    if da.shape != db.shape or da.ndim != 2:
        raise ValueError(f"depth buffers must both be (H, W), got {da.shape} and {db.shape}")
    m = (da < 1.0) & (db < 1.0) if mask is None else _mask(mask, da.shape, "mask")
    d = np.abs(da[m] - db[m])
    if d.size == 0:
        return DepthMetrics(0, math.nan, math.nan, math.nan)
    return DepthMetrics(int(d.size), float(d.max()), float(np.median(d)), float(d.mean()))
