"""Interpolation, fast: the G-buffer's position and normal, component-major.

Stands for ``pipeline.interpolate.run_interpolate``: the same visible pixels, faces and facing,
the same barycentrics and depth (computed by the readable stage when read); position and normal
by a different arrangement of the same formula (offsets from the pixel centre, so float32 keeps
its digits), equal to the readable stage's to rounding (tests check 1e-10 in float64).
"""
from __future__ import annotations

import weakref

import numpy as np

from ..clip import MAX_SUB
from ..interpolate import GBuffer, blocks, readonly, run_interpolate
from ..project import face_vertices

#: MAX_SUB = 2**SUB_SHIFT: a draw key's face is key >> SUB_SHIFT (a shift, not an int64 division).
SUB_SHIFT = MAX_SUB.bit_length() - 1
assert MAX_SUB == 1 << SUB_SHIFT


def interpolation_inputs(vert, proj, dtype, origin=None) -> dict:
    """What the fast interpolation reads per vertex, component-major, in ``dtype``, each (V,):
    window x, y of the vertex minus 0.5 (so that subtracting a pixel's column and GL row gives
    its offset from the pixel centre, in pixels), 1/w, world position P0..P2 (minus ``origin``,
    subtracted in float64, when given) and normal N0..N2 (the last six kept while they are a
    static mesh's: the same read-only arrays)."""
    return {"wx": (proj.window[:, 0] - 0.5).astype(dtype),
            "wy": (proj.window[:, 1] - 0.5).astype(dtype),
            "inv_w": proj.inv_w.astype(dtype),
            **_surface_inputs(vert.world, vert.normal, dtype, origin)}


#: (weak references to world and normal, {(dtype, origin): their component-major copies}) of the last
#: frame's mesh (one tuple, replaced whole: threads see one or the other; dropped with the
#: mesh's arrays).
_LAST_SURFACE = (None, None, {})


def _surface_inputs(world, normal, dtype, origin=None) -> dict:
    """P0..P2, N0..N2 of ``interpolation_inputs``: reused while ``world`` and ``normal`` are
    the same read-only arrays (a static mesh's, frame after frame), in either precision (and
    for the last origin only)."""
    global _LAST_SURFACE
    static = not (world.flags.writeable or normal.flags.writeable)
    last = _LAST_SURFACE
    same = (static and last[0] is not None and last[0]() is world
            and last[1]() is normal)
    key = (np.dtype(dtype), None if origin is None else tuple(float(o) for o in origin))
    out = last[2].get(key) if same else None
    if out is None:
        P = [world[:, c] if origin is None else world[:, c] - origin[c] for c in range(3)]
        out = {**{f"P{c}": np.ascontiguousarray(P[c], dtype=dtype) for c in range(3)},
               **{f"N{c}": np.ascontiguousarray(normal[:, c], dtype=dtype) for c in range(3)}}
        if static:
            readonly(*out.values())
            refs = last[:2] if same else (weakref.ref(world, _forget_surface),
                                          weakref.ref(normal, _forget_surface))
            kept = {k: v for k, v in (last[2] if same else {}).items()
                    if k[0] != key[0] or k[1] is None}    # (one moving origin per dtype)
            _LAST_SURFACE = refs + ({**kept, key: out},)
    return out


def _forget_surface(ref) -> None:
    """One of the mesh's arrays is gone: so are the copies (unless others took their place)."""
    global _LAST_SURFACE
    if ref is _LAST_SURFACE[0] or ref is _LAST_SURFACE[1]:
        _LAST_SURFACE = (None, None, {})


def interpolate_pixels(vert, attrs: dict, pix, face, top_row, size, position, normal, weights):
    """The fast interpolation of pixels of unclipped faces, written into the caller's arrays.

    ``attrs`` from ``interpolation_inputs``; ``pix`` (n,) int64 top-down pixel indices, ``face``
    (n,) int64 their visible faces, ``top_row`` (n,) int their top-down rows (the caller has them
    cheaper than ``pix // width``); ``position``, ``normal``, ``weights`` (3, n) arrays (or views)
    of the shading dtype to fill: world position, unit normal (0 where it vanishes) and the
    perspective-correct barycentrics — or None, for what is not wanted (the weights are found
    first: with position and normal None, nothing else is computed). Block by block
    (cache-sized temporaries)."""
    width, height = size
    wx, wy, inv_w = attrs["wx"], attrs["wy"], attrs["inv_w"]
    P = [attrs[f"P{c}"] for c in range(3)]
    N = [attrs[f"N{c}"] for c in range(3)]
    dtype = wx.dtype.type
    tiny = np.finfo(dtype).tiny

    def block(sl):
        fk = list(face_vertices(vert, face[sl]))   # vertex k of each pixel's face, (B,)
        r = top_row[sl]
        col = (pix[sl] - r * width).astype(dtype)
        row = (height - 1 - r).astype(dtype)
        dx = [wx.take(f) - col for f in fk]
        dy = [wy.take(f) - row for f in fk]
        q = []
        for k in range(3):
            a, b = (k + 1) % 3, (k + 2) % 3
            qk = dx[a] * dy[b]
            qk -= dy[a] * dx[b]
            qk *= inv_w.take(fk[k])
            q.append(qk)
        total = q[0] + q[1]
        total += q[2]
        with np.errstate(divide="ignore"):
            inv = np.divide(1.0, total, out=total)
        w = [np.multiply(qk, inv, out=qk) for qk in q]
        if not np.isfinite(inv).all():            # a degenerate triangle: any weights summing to 1
            bad = ~np.isfinite(inv)
            for wk in w:
                wk[bad] = 1 / 3
        if weights is not None:
            for k in range(3):
                weights[k, sl] = w[k]
        if position is None and normal is None:
            return

        def interp(a):
            v = a.take(fk[0]) * w[0]
            v += a.take(fk[1]) * w[1]
            v += a.take(fk[2]) * w[2]
            return v

        if position is not None:
            for c in range(3):
                position[c, sl] = interp(P[c])
        if normal is None:
            return
        nv = [interp(N[c]) for c in range(3)]
        # 1 / |n|, and 0 for a vanishing normal: a zero vector times a finite number stays 0.
        length = nv[0] * nv[0]
        length += nv[1] * nv[1]
        length += nv[2] * nv[2]
        np.sqrt(length, out=length)
        np.clip(length, tiny, np.inf, out=length)     # (faster than np.maximum here)
        inv = np.divide(1.0, length, out=length)
        for c, v in enumerate(nv):
            np.multiply(v, inv, out=normal[c, sl])

    for sl in blocks(len(pix)):
        block(sl)


def pixel_rows(visible: np.ndarray, size) -> np.ndarray:
    """(P,) int32 top-down row of each visible pixel, in ``flatnonzero(visible)`` order
    (``visible`` (H*W,) bool: ``DepthOut.visible``): from the number of visible pixels per
    row (an int64 division per pixel costs more). int32: these are (P,) arrays at the frame's
    peak."""
    width, height = size
    per_row = np.count_nonzero(visible.reshape(height, width), axis=1)
    return np.repeat(np.arange(height, dtype=np.int32), per_row)


def interpolate(raster, vert, proj, size, dtype=np.float64, weights=True,
                origin=None) -> GBuffer:
    """``interpolate.run_interpolate`` (with the default ``perspective_barycentrics``) for
    position and normal, component-major, in the shading precision ``dtype``.

    The same mathematics as the readable stage, arranged for speed (``interpolate_pixels``):
    - every array is one component of one quantity, (B,), never (B, 3): NumPy's inner loops
      then run over the block instead of over three components;
    - vertex positions are taken relative to the pixel centre, so the edge functions are small
      numbers (no cancellation in float32): with d_k = vertex_k - pixel,
      lam_0 ~ d_1 x d_2, lam_1 ~ d_2 x d_0, lam_2 ~ d_0 x d_1 (2-D cross products; the common
      factor, the triangle's area, cancels in b = q / sum q, q_k = lam_k / w_k — sign included);
    - barycentrics and depth are not needed for shading: they are computed (float64, by the
      readable stage) only if someone reads them.
    Pixels of clipped faces (sub-triangles) go through the readable stage.

    ``weights``: keep the barycentrics computed on the way (Gouraud's interpolation uses them);
    else they are computed again only if read (``GBuffer.weights``).
    ``origin`` (3,) float64 or None: store positions relative to it (``GBuffer.origin``).
    """
    pix = np.flatnonzero(raster.visible)
    face = raster.winner.take(pix) >> SUB_SHIFT     # draw key -> face (MAX_SUB is 2^SUB_SHIFT)
    position, normal, w = _fast_arrays(raster, vert, proj, size, pix, face, dtype, True,
                                       weights, origin)

    def bary_depth():
        g = run_interpolate(raster, vert, proj, size, pix=pix)
        return g.bary, g.depth

    def lazy_weights():     # (the same numbers as computed with position and normal)
        return _fast_arrays(raster, vert, proj, size, pix, face, dtype, False, True)[2].T

    return GBuffer(pix, face, ~raster.flags["back"].take(face), position.T, normal.T,
                   lazy=bary_depth, weights=None if w is None else w.T,
                   lazy_weights=None if w is not None else lazy_weights, origin=origin)


def _fast_arrays(raster, vert, proj, size, pix, face, dtype, surface, weights, origin=None):
    """(position, normal, weights) (3, P) in ``dtype`` of ``interpolate``, the first
    two only when ``surface``, the last only when ``weights`` (else None)."""
    n = len(pix)

    def new_arrays():
        return (np.empty((3, n), dtype) if surface else None,
                np.empty((3, n), dtype) if surface else None,
                np.empty((3, n), dtype) if weights else None)

    # (Gathered only when some face is clipped: the common frame has none.)
    clipped_px = raster.flags["clipped"].take(face) if raster.flags["clipped"].any() else None
    top_row = pixel_rows(raster.visible, size)
    attrs = interpolation_inputs(vert, proj, dtype, origin)
    if clipped_px is None or not clipped_px.any():
        wanted = new_arrays()
        interpolate_pixels(vert, attrs, pix, face, top_row, size, *wanted)
    else:
        wanted = new_arrays()
        simple = np.flatnonzero(~clipped_px)
        out = [None if a is None else np.empty((3, len(simple)), dtype) for a in wanted]
        interpolate_pixels(vert, attrs, pix.take(simple), face.take(simple),
                           top_row.take(simple), size, *out)
        for a, o in zip(wanted, out):
            if a is not None:
                a[:, simple] = o
        fill_clipped(wanted, raster, vert, proj, size, pix, np.flatnonzero(clipped_px), origin)
    return wanted


def fill_clipped(wanted, raster, vert, proj, size, pix, other, origin=None) -> None:
    """The pixels ``pix[other]`` of clipped faces (their sub-triangles): the readable stage
    interpolates them, and their position (minus ``origin``), normal and weights are copied
    into the (3, P) arrays ``wanted`` (None: not wanted)."""
    g = run_interpolate(raster, vert, proj, size, pix=pix[other])
    P = g.position if origin is None else g.position - origin
    for a, v in zip(wanted, (P, g.normal, g.bary)):
        if a is not None:
            a[:, other] = v.T
