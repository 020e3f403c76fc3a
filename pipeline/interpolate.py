"""Stage "interpolate" — the G-buffer: what deferred shading reads at every visible pixel.

For each visible pixel (the depth stage's winner), the screen-space barycentrics lam of the pixel
centre in its triangle (edge functions, ``rasterize.screen_barycentrics``), then the
perspective-correct ones b = perspective_barycentrics(lam, 1/w) (a substitutable stage), then
every vertex attribute as sum_k b_k a_k: world position, normal (renormalised), window depth.
Pixels of clipped faces use their sub-triangle's vertices and map b back to the parent face.

``pipeline/fast/interpolate.py`` computes position and normal the same way, component-major and
in the shading precision (used unless ``perspective_barycentrics`` is substituted).
"""
from __future__ import annotations

import numpy as np

from .clip import MAX_SUB
from .project import SUBPIXEL, RasterTriangles, signed_area2, unsnapped
from .rasterize import perspective_barycentrics, screen_barycentrics
from .stages_error import StageError
from .vertex import normalize

#: Pixels per block in the per-pixel stages (interpolate, lighting): cache-sized temporaries.
BLOCK = 1 << 15


def readonly(*arrays):
    """Mark the stage outputs read-only (they are cached and shared between frames)."""
    for a in arrays:
        a.flags.writeable = False


class GBuffer:
    """The visible fragment of every covered pixel (P of them), the input of deferred shading.

    - ``pix`` (P,) int64 top-down pixel index; ``face`` (P,) int64 scene face id;
      ``front`` (P,) bool front-facing on screen;
    - ``position``, ``normal`` (P, 3) world space (normal interpolated, unit, 0 if the
      interpolated normal vanishes), in the shading precision (float64 or float32). The fast
      path stores them component-major, (3, P), and these are transposed views of that storage
      (``position.T`` is the contiguous (3, P) array).
    - ``origin`` None, or (3,) float64: then ``position`` is relative to it (world axes; the
      float32 frames store positions relative to the eye, so that a scene far from the world
      origin keeps float32's digits for l and v). ``world()`` gives float64 world positions.
    - ``bary`` (P, 3) float64 perspective-correct barycentrics in the ORIGINAL face and
      ``depth`` (P,) float64 window depth: shading needs neither, so the fast path computes them
      only when first read (the Frame's bary / depth buffers, ``explain``).
    - ``weights`` (P, 3) the same barycentrics in the shading precision, as the fast path
      computed them on the way to position and normal (a transposed view of (3, P)), for
      Gouraud's interpolation of vertex colours — kept when the mode needs them, else computed
      again when first read; None on the readable path (use ``bary``).
    """

    def __init__(self, pix, face, front, position, normal, bary=None, depth=None, lazy=None,
                 weights=None, lazy_weights=None, origin=None):
        self.pix, self.face, self.front = pix, face, front
        self.position, self.normal = position, normal
        self.origin = origin
        self._bary, self._depth, self._lazy = bary, depth, lazy
        self._weights, self._lazy_weights = weights, lazy_weights
        readonly(*(a for a in (pix, face, front, position, normal, weights) if a is not None))

    def world(self, rows=slice(None)) -> np.ndarray:
        """(R, 3) float64 world-space positions of the rows ``rows`` (``origin`` added back)."""
        P = np.asarray(self.position[rows], dtype=np.float64)
        return P if self.origin is None else P + self.origin

    @property
    def weights(self) -> np.ndarray | None:
        if self._weights is None and self._lazy_weights is not None:
            self._weights, self._lazy_weights = self._lazy_weights(), None
            readonly(self._weights)
        return self._weights

    def _fill(self):
        if self._bary is None:
            self._bary, self._depth = self._lazy()
            readonly(self._bary, self._depth)

    @property
    def bary(self) -> np.ndarray:
        self._fill()
        return self._bary

    @property
    def depth(self) -> np.ndarray:
        self._fill()
        return self._depth


def triangle_data(keys, faces, proj, subs, clipped_face):
    """For draw keys (N,): the RasterTriangles they name (gathered from the per-vertex
    projection, or from the sub-triangles of clipped faces), and the barycentric matrix
    (N, 3, 3) mapping sub-triangle barycentrics to the parent's (None if none is clipped)."""
    parent = keys // MAX_SUB
    f = rows(faces, parent)
    wf = rows(proj.window, f)
    X, Y, inv_w = proj.X.take(f), proj.Y.take(f), proj.inv_w.take(f)
    z, fx, fy = wf[..., 2].copy(), unsnapped(wf[..., 0]), unsnapped(wf[..., 1])
    sub = clipped_face[parent]
    mat = None
    if sub.any():
        s = np.searchsorted(subs.key, keys[sub])
        for mine, theirs in ((X, subs.X), (Y, subs.Y), (z, subs.z), (inv_w, subs.inv_w),
                             (fx, subs.fx), (fy, subs.fy)):
            mine[sub] = theirs[s]
        mat = np.broadcast_to(np.eye(3), (len(keys), 3, 3)).copy()
        mat[sub] = subs.bary[s]
    return RasterTriangles(X, Y, z, inv_w, keys, signed_area2(X, Y), fx, fy), mat


def rows(a: np.ndarray, idx) -> np.ndarray:
    """a[idx] along the first axis (``np.take``: several times faster than fancy indexing for
    row gathers)."""
    return np.take(a, idx, axis=0)


def blocks(n: int, size: int = BLOCK):
    """Slices covering range(n) in blocks of ``size``: per-pixel stages work block by block so
    their temporaries stay in cache (a Python loop over blocks, never over pixels)."""
    return [slice(a, min(a + size, n)) for a in range(0, n, size)]


def interpolate_sites(b: np.ndarray, values: np.ndarray, f: np.ndarray) -> np.ndarray:
    """sum_k b[:, k] * values[f[:, k]] for a scalar per site: ``b`` (N, 3) weights, ``values``
    (S,), ``f`` (N, 3) site ids -> (N,). One component at a time (columns of component-major
    arrays are contiguous)."""
    out = values.take(f[:, 0]) * b[:, 0]
    out += values.take(f[:, 1]) * b[:, 1]
    out += values.take(f[:, 2]) * b[:, 2]
    return out


def interpolate3(b: np.ndarray, values: np.ndarray, f: np.ndarray) -> np.ndarray:
    """sum_k b[:, k] * values[f[:, k]]: barycentric interpolation of per-vertex rows.
    ``b`` (N, 3) weights, ``values`` (V, C), ``f`` (N, 3) vertex ids -> (N, C). Three row gathers
    and multiply-adds: several times faster than an einsum over a gathered (N, 3, C) array."""
    out = rows(values, f[:, 0]) * b[:, 0:1]
    out += rows(values, f[:, 1]) * b[:, 1:2]
    out += rows(values, f[:, 2]) * b[:, 2:3]
    return out


def run_interpolate(raster, vert, proj, size, perspective_barycentrics=perspective_barycentrics,
                    pix=None) -> GBuffer:
    """Stage "interpolate": the G-buffer of the visible fragments (of the visible pixels ``pix``,
    default all of ``raster.visible``; ``raster`` a ``depth.DepthOut``). For each pixel, the screen barycentrics lam from the triangle's edge
    functions, then b = perspective_barycentrics(lam, 1/w), then attributes = sum b_k a_k.
    Block by block, so memory stays bounded whatever the triangle count."""
    width, height = size
    if pix is None:
        pix = np.flatnonzero(raster.visible)
    n = len(pix)
    face = raster.winner[pix] // MAX_SUB
    bary, position, normal = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    depth = np.empty(n)
    clipped = raster.flags["clipped"]
    for sl in blocks(n):
        fa = face[sl]
        f = rows(vert.faces, fa)
        if clipped.take(fa).any():   # sub-triangles: their own vertices and a barycentric map
            t, mat = triangle_data(raster.winner[pix[sl]], vert.faces, proj, raster.subs,
                                   clipped)
            fx, fy, z, inv_w = t.fx, t.fy, t.z, t.inv_w
        else:                   # the common case: gather only what is needed
            wf = rows(proj.window, f)
            fx, fy, z, inv_w = unsnapped(wf[..., 0]), unsnapped(wf[..., 1]), wf[..., 2], \
                proj.inv_w.take(f)
            mat = None
        px = (pix[sl] % width) * SUBPIXEL
        py = (height - 1 - pix[sl] // width) * SUBPIXEL
        lam = screen_barycentrics(fx, fy, px, py)
        depth[sl] = np.clip(lam[:, 0] * z[:, 0] + lam[:, 1] * z[:, 1] + lam[:, 2] * z[:, 2],
                            0.0, 1.0)
        b = np.asarray(perspective_barycentrics(lam, inv_w), dtype=np.float64)
        if b.shape != lam.shape:
            raise StageError("perspective_barycentrics",
                                    f"returned shape {b.shape}, expected {lam.shape}")
        if mat is not None:
            b = np.einsum("nk,nkj->nj", b, mat)
        bary[sl] = b
        position[sl] = interpolate3(b, vert.world, f)
        normal[sl] = normalize(interpolate3(b, vert.normal, f))
    front = ~raster.flags["back"][face]
    return GBuffer(pix, face, front, position, normal, bary, depth)
