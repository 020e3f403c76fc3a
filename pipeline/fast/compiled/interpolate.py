"""Interpolation, compiled: the G-buffer's position, normal and weights, one pass over pixels.

Stands for ``pipeline.fast.interpolate.interpolate`` (the NumPy fast path): the same visible
pixels, faces and facing, and position, normal and weights equal bit for bit — every value is
computed by the same operations in the same order and precision as there:

- per vertex, in the shading dtype: window x - 0.5, window y - 0.5, 1/w, the world position
  (minus the origin, subtracted in float64) and the normal (``interpolation_inputs``), made
  each frame (no copies kept: the NumPy path keeps a static mesh's);
- per pixel, with d_k = vertex_k - pixel centre: q_k = (dx_a dy_b - dy_a dx_b) / w_k,
  w_k = q_k * (1 / ((q_0 + q_1) + q_2)) (1/3 each where that reciprocal is not finite), then
  a = (a_0 w_0 + a_1 w_1) + a_2 w_2 and n / max(|n|, tiny), |n|^2 = (n_0^2 + n_1^2) + n_2^2.

The constants reach the kernel typed in the shading dtype (one, tiny, 1/3), so float32 frames
compute in float32 throughout, as NumPy 2 does with Python scalars. Pixels of clipped faces
(their sub-triangles) are left to the readable stage, as on the NumPy path.
"""
from __future__ import annotations

import numpy as np

from ...clip import MAX_SUB
from ...interpolate import GBuffer, run_interpolate
from ..interpolate import fill_clipped
from .jit import kernel
from .raster import pool

SUB_SHIFT = MAX_SUB.bit_length() - 1


@kernel
def gather_pixels(winner, width, pix, face):
    """The visible pixels in image order: ``pix`` (P,) their top-down indices, ``face`` (P,)
    their faces (winner >> SUB_SHIFT)."""
    k = 0
    for p in range(len(winner)):
        if winner[p] >= 0:
            pix[k] = p
            face[k] = winner[p] >> SUB_SHIFT
            k += 1
    return k


@kernel
def vertex_attributes(window_cm, inv_w, world, normal, origin, attr):
    """What the interpolation reads per vertex (``fast.interpolate.interpolation_inputs``), in
    the shading dtype of ``attr`` (V, 9), one row per vertex (the three vertices of a pixel's
    face are three cache lines): window x - 0.5, window y - 0.5, 1/w, world position minus
    ``origin`` (subtracted in float64), normal. ``window_cm`` (3, V), ``inv_w`` (V,),
    ``world``, ``normal`` (V, 3) float64, ``origin`` (3,) float64."""
    for v in range(attr.shape[0]):
        attr[v, 0] = window_cm[0, v] - 0.5
        attr[v, 1] = window_cm[1, v] - 0.5
        attr[v, 2] = inv_w[v]
        for c in range(3):
            attr[v, 3 + c] = world[v, c] - origin[c]
            attr[v, 6 + c] = normal[v, c]


@kernel
def interpolate_pixels(pix, face, skip, faces_cm, attr, width, height, one, tiny, third,
                       surface, want_weights, position, normal_out, weights):
    """Fill ``position``, ``normal_out`` (3, P) (when ``surface``) and ``weights`` (3, P) (when
    ``want_weights``) for the pixels ``pix`` whose face is not ``skip`` (F,) bool (a clipped
    face: the caller fills those), from ``attr`` (V, 9) of ``vertex_attributes``; ``one``,
    ``tiny``, ``third`` scalars of the shading dtype (the dtype of ``attr`` and the outputs)."""
    row_start = 0
    r = 0
    for k in range(len(pix)):
        f = face[k]
        if skip[f]:
            continue
        p = pix[k]
        while p >= row_start + width:            # pixels come in image order
            row_start += width
            r += 1
        col = type(one)(p - row_start)
        row = type(one)(height - 1 - r)
        v0, v1, v2 = faces_cm[0, f], faces_cm[1, f], faces_cm[2, f]
        dx0, dx1, dx2 = attr[v0, 0] - col, attr[v1, 0] - col, attr[v2, 0] - col
        dy0, dy1, dy2 = attr[v0, 1] - row, attr[v1, 1] - row, attr[v2, 1] - row
        q0 = (dx1 * dy2 - dy1 * dx2) * attr[v0, 2]
        q1 = (dx2 * dy0 - dy2 * dx0) * attr[v1, 2]
        q2 = (dx0 * dy1 - dy0 * dx1) * attr[v2, 2]
        inv = one / (q0 + q1 + q2)
        w0, w1, w2 = q0 * inv, q1 * inv, q2 * inv
        if not np.isfinite(inv):                 # a degenerate triangle: weights summing to 1
            w0 = w1 = w2 = third
        if want_weights:
            weights[0, k], weights[1, k], weights[2, k] = w0, w1, w2
        if not surface:
            continue
        for c in range(3):
            position[c, k] = (attr[v0, 3 + c] * w0 + attr[v1, 3 + c] * w1) \
                + attr[v2, 3 + c] * w2
        n0 = (attr[v0, 6] * w0 + attr[v1, 6] * w1) + attr[v2, 6] * w2
        n1 = (attr[v0, 7] * w0 + attr[v1, 7] * w1) + attr[v2, 7] * w2
        n2 = (attr[v0, 8] * w0 + attr[v1, 8] * w1) + attr[v2, 8] * w2
        length = np.sqrt((n0 * n0 + n1 * n1) + n2 * n2)
        if length < tiny:                        # (NaN stays NaN, as np.clip leaves it)
            length = tiny
        inv_n = one / length
        normal_out[0, k], normal_out[1, k], normal_out[2, k] = n0 * inv_n, n1 * inv_n, n2 * inv_n


def _arrays(raster, vert, proj, size, pix, face, dtype, surface, weights, origin, threads=1):
    """(position, normal, weights) (3, P) of ``interpolate``, as ``fast.interpolate``'s;
    ``threads`` > 1 splits the pixels between that many threads (``render(..., threads=)``)."""
    width, height = size
    n = len(pix)
    position = np.empty((3, n if surface else 0), dtype)
    normal = np.empty((3, n if surface else 0), dtype)
    w = np.empty((3, n if weights else 0), dtype)
    clipped = raster.flags["clipped"]
    o = np.zeros(3) if origin is None else np.asarray(origin, dtype=np.float64)
    attr = np.empty((len(vert.world), 9), dtype)
    vertex_attributes(proj.window.T, proj.inv_w, np.ascontiguousarray(vert.world),
                      np.ascontiguousarray(vert.normal), o, attr)
    def part(a, b):
        interpolate_pixels(pix[a:b], face[a:b], clipped, vert.faces_cm, attr, width, height,
                           dtype(1), dtype(np.finfo(dtype).tiny), dtype(1 / 3), surface,
                           weights, position[:, a:b], normal[:, a:b], w[:, a:b])

    edges = np.linspace(0, n, threads + 1).astype(int)
    if threads > 1:
        list(pool(threads).map(part, edges[:-1], edges[1:]))
    else:
        part(0, n)
    wanted = (position if surface else None, normal if surface else None,
              w if weights else None)
    if clipped.any():
        other = np.flatnonzero(clipped.take(face))
        if len(other):
            fill_clipped(wanted, raster, vert, proj, size, pix, other, origin)
    return wanted


def interpolate(raster, vert, proj, size, dtype=np.float64, weights=True,
                origin=None, threads=1) -> GBuffer:
    """``pipeline.fast.interpolate.interpolate``, compiled (see the module docstring);
    ``threads``: see ``_arrays`` (``render``'s, default 1)."""
    dtype = np.dtype(dtype).type
    n = raster.counts["covered_pixels"]
    pix = np.empty(n, dtype=np.int64)
    face = np.empty(n, dtype=np.int64)
    gather_pixels(raster.winner, size[0], pix, face)
    position, normal, w = _arrays(raster, vert, proj, size, pix, face, dtype, True, weights,
                                  origin, threads)

    def bary_depth():
        g = run_interpolate(raster, vert, proj, size, pix=pix)
        return g.bary, g.depth

    def lazy_weights():
        return _arrays(raster, vert, proj, size, pix, face, dtype, False, True, origin)[2].T

    return GBuffer(pix, face, ~raster.flags["back"].take(face), position.T, normal.T,
                   lazy=bary_depth, weights=None if w is None else w.T,
                   lazy_weights=None if w is not None else lazy_weights, origin=origin)
