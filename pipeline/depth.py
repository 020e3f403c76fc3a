"""Stage 5 — depth: from many fragments per pixel to one visible fragment.

- ``minimal`` pipeline (no z test): every fragment is written, so the LAST one drawn wins —
  whatever its depth. Draw order = face order in the scene (see ``RasterTriangles.key``).
- ``zbuffer``: a fragment is written only if it is NEARER (smaller window depth) than what the
  pixel holds: the nearest wins; at exactly equal depth the first drawn wins (OpenGL's GL_LESS,
  the textbook test) — or, with ``later_wins_ties`` (VTK's GL_LEQUAL), the last drawn.

Both also count the fragments each pixel received (``coverage``: the overdraw).

The readable z-test, ``resolve_in_order``, replays the fragments in draw order, layer by layer,
calling ``depth_test(z_new, z_old) -> bool`` — the substitutable stage of the raster homework:

    for each layer k (the k-th fragment of every pixel, in draw order):
        passed = depth_test(z_new, zbuf[pix])       # nearer than what the pixel holds?
        zbuf[pix[passed]] = z_new[passed];  winner[pix[passed]] = key[passed]

``run_depth`` is the stage: it resolves the rasterize stage's fragments into a ``DepthOut``.
``pipeline/fast/zbuffer.py`` gets the same winners from packed (depth, draw key) integers and
``ufunc.at``, and ``pipeline/fast/raster.py`` interleaves it with rasterization (hierarchical z).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np


def depth_test_less(z_new: np.ndarray, z_old: np.ndarray) -> np.ndarray:
    """The z-buffer test: a fragment passes when it is strictly nearer than the stored depth."""
    return z_new < z_old


def depth_test_lequal(z_new: np.ndarray, z_old: np.ndarray) -> np.ndarray:
    """VTK's test (GL_LEQUAL): a fragment also passes at exactly the stored depth."""
    return z_new <= z_old


def resolve_in_order(pix, z, draw_key, n_pixels: int, depth_test=depth_test_less):
    """Readable resolve: replay fragments in draw order with an explicit depth buffer.

    Fragments are sorted by (pixel, draw key); the k-th fragment of every pixel forms layer k, and
    the layers are applied in order, each as one vectorised step:
    ``passed = depth_test(z_new, z_buffer[pix])``, then the passing ones are written. The loop is
    over layers (the maximum overdraw, a small number), never over pixels or fragments.

    Returns (winner draw key (P,) int64 with -1 background, coverage (P,) int64,
    passed (N,) bool per fragment in the input order).
    """
    order = np.lexsort((draw_key, pix))
    p, zs, ks = pix[order], z[order], draw_key[order]
    first = np.r_[True, p[1:] != p[:-1]]
    start = np.flatnonzero(first)
    layer = np.arange(len(p)) - np.repeat(start, np.diff(np.r_[start, len(p)]))
    zbuf = np.full(n_pixels, np.inf)  # cleared: anything drawn passes the first test
    winner = np.full(n_pixels, -1, dtype=np.int64)
    passed = np.zeros(len(p), dtype=bool)
    for k in range(int(layer.max()) + 1 if len(layer) else 0):
        sel = np.flatnonzero(layer == k)
        ok = np.asarray(depth_test(zs[sel], zbuf[p[sel]]), dtype=bool).reshape(-1)
        if ok.shape != sel.shape:
            raise ValueError(f"depth_test must return one bool per fragment: expected shape "
                             f"{sel.shape}, got {ok.shape}")
        win = sel[ok]
        zbuf[p[win]] = zs[win]
        winner[p[win]] = ks[win]
        passed[win] = True
    coverage = np.bincount(pix, minlength=n_pixels).astype(np.int64)
    out_passed = np.empty_like(passed)
    out_passed[order] = passed
    return winner, coverage, out_passed


# -- the stage -----------------------------------------------------------------------------------
@dataclass
class DepthOut:
    """Output of the depth stage (and of rasterize + depth on the fast path): one visible
    fragment per pixel.

    - ``winner`` (H*W,) int64 draw key of the visible fragment (face * MAX_SUB + sub-triangle),
      -1 background (top-down pixel order); ``visible`` (H*W,) bool ``winner >= 0``.
    - ``coverage`` (H*W,) int64 fragments per pixel before the depth test (the overdraw), 0
      background: counted while resolving (``drawn_coverage``), or, on the fast path, when first
      read (``lazy_coverage``, a function: only the overdraw view needs it).
    - ``flags``, ``subs`` as in ``rasterize.RasterOut``; ``counts`` the rasterize and depth
      stages' numbers; ``ms`` {"rasterize": ..., "depth": ...} their times.
    """

    winner: np.ndarray
    drawn_coverage: np.ndarray | None
    flags: dict
    subs: object
    counts: dict
    ms: dict
    lazy_coverage: object = None
    visible: np.ndarray | None = None

    @property
    def coverage(self) -> np.ndarray:
        if self.drawn_coverage is None:
            self.drawn_coverage, self.lazy_coverage = self.lazy_coverage(), None
        return self.drawn_coverage


def frame_counts(counts: dict, flags: dict, n_subs: int, visible: np.ndarray) -> dict:
    """The rasterize and depth stages' counts, completed from the flags and the winners."""
    counts = dict(counts)
    for name, flag in (("offscreen", "offscreen"), ("clipped", "clipped"), ("culled", "culled"),
                       ("degenerate", "degenerate"), ("no_pixel_centre", "outside")):
        counts[name] = int(np.count_nonzero(flags[flag]))
    counts["sub_triangles"] = n_subs
    counts["covered_pixels"] = int(np.count_nonzero(visible))
    return counts


def run_depth(raster, size, z_test: bool = True, depth_test=depth_test_less) -> DepthOut:
    """Stage 5: the visible fragment of every pixel from the rasterize stage's fragments
    (``rasterize.RasterOut``): nearest wins by ``depth_test`` (z test), or the last drawn
    (minimal pipeline)."""
    t0 = time.perf_counter()
    width, height = size
    if z_test:
        winner, coverage, _ = resolve_in_order(raster.pix, raster.z, raster.key,
                                               width * height, depth_test)
    else:  # no z test: every fragment is written, the last drawn (largest key) stays
        winner = np.full(width * height, -1, dtype=np.int64)
        np.maximum.at(winner, raster.pix, raster.key)
        coverage = np.bincount(raster.pix, minlength=width * height).astype(np.int64)
    visible = winner >= 0
    ms = dict(raster.ms, depth=(time.perf_counter() - t0) * 1e3)
    return DepthOut(winner, coverage, raster.flags, raster.subs,
                    frame_counts(raster.counts, raster.flags, len(raster.subs), visible), ms,
                    visible=visible)
