"""Rasterize + depth, compiled: one loop over triangles, rows and pixels into the packed z-buffer.

Stands for ``pipeline.fast.raster.rasterize_and_resolve`` (the NumPy fast path, itself standing
for ``depth.run_depth(rasterize.run_rasterize(...))``): the same ``DepthOut`` — the same winner
at every pixel, the same flags, the same coverage — computed by the same rules:

- set-up per triangle: twice the signed area of the snapped vertices (exact int64), the flags
  back, degenerate, culled and outside (no pixel centre in the clipped bounding box);
- coverage per row, exactly: with the vertices counter-clockwise, edge k (vertex k -> k + 1,
  direction dx, dy) holds pixel column i on the row at Yp = 256 j when
  -256 dy i >= c_k - dx Yp, c_k = t_k + dx Y_k - dy X_k, t_k = 0 if the tie rule gives the edge
  to this triangle, else 1 (``spans.rasterize_spans``). Here the bounds are integer divisions
  (floor and ceiling of exact integers); the NumPy path's float64 quotients round to the same
  integers (its docstring proves it);
- the depth of a fragment as the NumPy path evaluates it, operation for operation:
  z = 256 zx i + (zO + zy Yp), zO = z0 - zx fx0 - zy fy0 from ``rasterize.depth_planes``,
  clipped to [0, 1];
- the z-buffer's packed keys of ``zbuffer.DepthBuffer``: (int64(z * scale) << key_bits) | draw
  key (flipped for VTK's GL_LEQUAL), the smallest per pixel; the largest draw key without a
  z test. The smallest key wins whatever order fragments come in, so triangles are drawn in
  face order, back faces included: no hierarchical z (a rejected fragment costs one compare
  here, less than the tiles would).

The stage record's work counts are this loop's own: every kept triangle is rasterized
("rasterized", "fragments" = the coverage's sum), none is rejected by hierarchical z.
"""
from __future__ import annotations

import time
from functools import partial

import numpy as np

from ...clip import MAX_SUB
from ...depth import DepthOut, frame_counts
from ...project import SUBPIXEL_BITS, sub_triangles, window_cm
from ..raster import face_flags
from ..zbuffer import EMPTY
from .jit import kernel

#: MAX_SUB = 2**SUB_SHIFT: a draw key's face is key >> SUB_SHIFT.
SUB_SHIFT = MAX_SUB.bit_length() - 1
#: What the triangle loop does with each fragment.
Z_TEST, LAST_DRAWN, COUNT = 0, 1, 2
#: Bounding boxes narrower than this (pixel columns) are tested centre by centre; wider ones
#: are drawn by spans (a division per edge and row).
NARROW = 8


@kernel
def set_up_and_draw(tv, cols, keys, X, Y, fx, fy, z, width, height, bottom_left, cull, mode,
                    key_bits, flip, depth_scale, buf, back, degenerate, culled, outside, band0,
                    band1):
    """Set up and rasterize triangles i = 0 .. len(cols) - 1 into ``buf`` on the GL rows
    band0..band1 (the whole image: 0, height - 1); returns (kept triangles, fragments).

    Triangle i has the vertices tv[0..2, cols[i]] (indices into the per-vertex arrays X, Y
    int64 snapped, fx, fy float64 unsnapped sub-pixel units, z float64 window depth) and the
    draw key keys[i] (face * MAX_SUB + sub-triangle); its face's flags (F,) bool back,
    degenerate, culled, outside are set (OR: sub-triangles share their face's). ``mode``:
    Z_TEST (buf (W*H,) int64 keeps the smallest packed key), LAST_DRAWN (the largest draw key),
    COUNT (buf counts fragments)."""
    kept = 0
    frags = 0
    for t in range(len(cols)):
        c = cols[t]
        v0, v1, v2 = tv[0, c], tv[1, c], tv[2, c]
        X0, X1, X2 = X[v0], X[v1], X[v2]
        Y0, Y1, Y2 = Y[v0], Y[v1], Y[v2]
        area2 = (X1 - X0) * (Y2 - Y0) - (X2 - X0) * (Y1 - Y0)
        face = keys[t] >> SUB_SHIFT
        if area2 < 0:
            back[face] = True
        if area2 == 0:
            degenerate[face] = True
            continue
        if cull and area2 < 0:
            culled[face] = True
            continue
        # pixel centres of the bounding box, clipped to the image (>> floors, as // 256)
        i0 = max(-((-min(X0, X1, X2)) >> SUBPIXEL_BITS), 0)
        i1 = min(max(X0, X1, X2) >> SUBPIXEL_BITS, width - 1)
        j0 = max(-((-min(Y0, Y1, Y2)) >> SUBPIXEL_BITS), 0)
        j1 = min(max(Y0, Y1, Y2) >> SUBPIXEL_BITS, height - 1)
        if i0 > i1 or j0 > j1:
            outside[face] = True
            continue
        kept += 1
        j0, j1 = max(j0, band0), min(j1, band1)
        if j0 <= j1:
            frags += draw_triangle(X0, X1, X2, Y0, Y1, Y2, area2, fx[v0], fx[v1], fx[v2],
                                   fy[v0], fy[v1], fy[v2], z[v0], z[v1], z[v2], i0, i1, j0, j1,
                                   width, height, bottom_left, mode, key_bits, keys[t] ^ flip,
                                   depth_scale, buf)
    return kept, frags


@kernel
def owned(dx, dy, bottom_left):
    """The tie rule (``rasterize.owns_edge``): does a counter-clockwise triangle own its edge of
    direction (dx, dy)? top-left: left or top edges; bottom-left: left or bottom edges."""
    if dy < 0:
        return True
    if dy == 0:
        return dx > 0 if bottom_left else dx < 0
    return False


@kernel
def draw_triangle(X0, X1, X2, Y0, Y1, Y2, area2, fx0, fx1, fx2, fy0, fy1, fy2, z0, z1, z2,
                  i0, i1, j0, j1, width, height, bottom_left, mode, key_bits, draw_key,
                  depth_scale, buf):
    """The fragments of one non-degenerate triangle whose bounding box holds the pixel
    centres i0..i1, j0..j1 (GL rows; inside the image) into ``buf`` (see ``set_up_and_draw``);
    returns how many. A box narrower than NARROW pixels is tested centre by centre with the three
    edge functions (exact int64); a wider one is drawn by spans (the covered interval of each
    row from the edge inequalities): the same pixels either way."""
    # depth plane through the unsnapped vertices, in their given order (rasterize.depth_planes)
    x1, x2 = fx1 - fx0, fx2 - fx0
    y1, y2 = fy1 - fy0, fy2 - fy0
    dz1, dz2 = z1 - z0, z2 - z0
    a = x1 * y2 - x2 * y1
    if a == 0:
        a = 1.0
    zx = (dz1 * y2 - dz2 * y1) / a
    zy = (dz2 * x1 - dz1 * x2) / a
    zO = z0 - zx * fx0 - zy * fy0
    zx256 = zx * 256.0
    # counter-clockwise: vertices 1 and 2 swapped for a clockwise triangle
    if area2 < 0:
        X1, X2, Y1, Y2 = X2, X1, Y2, Y1
    # per edge k (vertex k -> k + 1): direction dx, dy and tie threshold t (0 owned, else 1)
    dx0, dy0, t0 = X1 - X0, Y1 - Y0, 0 if owned(X1 - X0, Y1 - Y0, bottom_left) else 1
    dx1, dy1, t1 = X2 - X1, Y2 - Y1, 0 if owned(X2 - X1, Y2 - Y1, bottom_left) else 1
    dx2, dy2, t2 = X0 - X2, Y0 - Y2, 0 if owned(X0 - X2, Y0 - Y2, bottom_left) else 1
    n = 0
    if i1 - i0 < NARROW:
        # E_k = dx_k (Yp - Y_k) - dy_k (Xp - X_k) - t_k at the box's first centre (Xp, Yp);
        # inside where all three are >= 0 (rasterize.edge_function, the tie rule as thresholds);
        # stepped exactly: + 256 dx_k per row, - 256 dy_k per column
        Yp, Xp = j0 << SUBPIXEL_BITS, i0 << SUBPIXEL_BITS
        r0 = dx0 * (Yp - Y0) - dy0 * (Xp - X0) - t0
        r1 = dx1 * (Yp - Y1) - dy1 * (Xp - X1) - t1
        r2 = dx2 * (Yp - Y2) - dy2 * (Xp - X2) - t2
        p0 = (height - 1 - j0) * width               # top-down row of GL row j0
        for j in range(j0, j1 + 1):
            e0, e1, e2 = r0, r1, r2
            r0 += dx0 << SUBPIXEL_BITS
            r1 += dx1 << SUBPIXEL_BITS
            r2 += dx2 << SUBPIXEL_BITS
            z_row = zO + zy * float(j << SUBPIXEL_BITS)
            for i in range(i0, i1 + 1):
                inside = (e0 | e1 | e2) >= 0      # all three >= 0: no sign bit set
                n += 1 if inside else 0
                plot(buf, p0 + i, inside, i, mode, z_row, zx256, depth_scale, key_bits,
                     draw_key)
                e0 -= dy0 << SUBPIXEL_BITS
                e1 -= dy1 << SUBPIXEL_BITS
                e2 -= dy2 << SUBPIXEL_BITS
            p0 -= width
        return n
    # spans: on row Yp, edge k reads a_k i >= c_k - dx_k Yp with a_k = -256 dy_k, solved in
    # float64 as the NumPy path does (exact integers, one rounding in the quotient, which never
    # rounds onto an integer: spans.rasterize_spans)
    ea0, ec0, ed0 = float(-256 * dy0), float(t0 + dx0 * Y0 - dy0 * X0), float(dx0)
    ea1, ec1, ed1 = float(-256 * dy1), float(t1 + dx1 * Y1 - dy1 * X1), float(dx1)
    ea2, ec2, ed2 = float(-256 * dy2), float(t2 + dx2 * Y2 - dy2 * X2), float(dx2)
    for j in range(j0, j1 + 1):
        Yp = float(j << SUBPIXEL_BITS)
        flo, fhi = float(i0), float(i1)
        ok = True
        for ea, ec, ed in ((ea0, ec0, ed0), (ea1, ec1, ed1), (ea2, ec2, ed2)):
            s = ec - ed * Yp
            if ea > 0:
                flo = max(flo, np.ceil(s / ea))
            elif ea < 0:
                fhi = min(fhi, np.floor(s / ea))
            elif s > 0:                              # a horizontal edge fails the whole row
                ok = False
        if not ok or fhi < flo:
            continue
        lo, hi = int(flo), int(fhi)
        n += hi - lo + 1
        p0 = (height - 1 - j) * width                # top-down row of GL row j
        z_row = zO + zy * Yp
        for i in range(lo, hi + 1):
            plot(buf, p0 + i, True, i, mode, z_row, zx256, depth_scale, key_bits, draw_key)
    return n


@kernel
def plot(buf, p, inside, i, mode, z_row, zx256, depth_scale, key_bits, draw_key):
    """Pixel ``p`` (column ``i``) of the box: where ``inside``, the fragment's packed key into
    the z-buffer, its draw key into the last-drawn buffer, or a count. Written without a branch
    on ``inside`` (the box's centres are in and out in no predictable order): buf[p] is
    rewritten with its own value where nothing changes."""
    old = buf[p]
    if mode == Z_TEST:
        zf = zx256 * float(i) + z_row               # (as spans._emit_spans, then np.clip)
        if zf < 0.0:
            zf = 0.0
        elif zf > 1.0:
            zf = 1.0
        key = (np.int64(zf * depth_scale) << key_bits) | draw_key
        buf[p] = key if (inside and key < old) else old
    elif mode == LAST_DRAWN:
        buf[p] = draw_key if (inside and draw_key > old) else old
    else:
        buf[p] = old + (1 if inside else 0)


@kernel
def decode(buf, key_bits, flip, z_test, winner, visible):
    """``zbuffer.winner_keys``: the draw key of the visible fragment per pixel into ``winner``
    (-1 background) and ``visible``; returns the number of covered pixels."""
    mask = (np.int64(1) << key_bits) - 1
    n = 0
    for p in range(len(buf)):
        b = buf[p]
        if not z_test:
            w = b
        elif b == EMPTY:
            w = -1
        else:
            w = (b & mask) ^ flip
        winner[p] = w
        visible[p] = w >= 0
        n += w >= 0
    return n


def _triangle_sets(vert, clip_out, proj, size):
    """What ``set_up_and_draw`` reads, for the unclipped faces, then for the clipped faces'
    sub-triangles (if any): [(tv, cols, keys, X, Y, fx, fy, z)], and the sub-triangles."""
    fx, fy, z = window_cm(proj)
    simple = np.asarray(clip_out.simple, dtype=np.int64)
    sets = [(vert.faces_cm, simple, simple * MAX_SUB, proj.X, proj.Y, fx, fy, z)]
    subs = sub_triangles(clip_out, size)
    if len(subs):
        T = len(subs)
        flat = [np.ascontiguousarray(np.asarray(a).T).reshape(-1) for a in
                (subs.X, subs.Y, subs.fx, subs.fy, subs.z)]
        tv = np.arange(3 * T, dtype=vert.faces_cm.dtype).reshape(3, T)
        sets.append((tv, np.arange(T, dtype=np.int64), np.asarray(subs.key, np.int64), *flat))
    return sets, subs


def _draw(sets, size, tie_rule, cull, mode, key_bits, flip, scale, buf, flags, threads=1):
    """``set_up_and_draw`` over the triangle sets: (kept triangles, fragments). With
    ``threads`` > 1, that many threads draw bands of rows side by side (every one sets up every
    triangle and writes the same flags; each writes only its rows of ``buf``): ``render(...,
    threads=)``, default one (``explorer.bench.backends`` measures one against two)."""
    width, height = size
    edges = np.linspace(0, height, threads + 1).astype(int)
    kept = frags = 0
    for tv, cols, keys, X, Y, fx, fy, z in sets:
        def band(b, tv=tv, cols=cols, keys=keys, X=X, Y=Y, fx=fx, fy=fy, z=z):
            return set_up_and_draw(tv, cols, keys, X, Y, fx, fy, z, width, height,
                                   tie_rule == "bottom-left", cull, mode, key_bits, flip, scale,
                                   buf, flags["back"], flags["degenerate"], flags["culled"],
                                   flags["outside"], edges[b], edges[b + 1] - 1)
        done = list(pool(threads).map(band, range(threads))) if threads > 1 else [band(0)]
        kept += done[0][0]
        frags += sum(f for _, f in done)
    return kept, frags


_POOL = {}


def pool(threads: int):
    """A thread pool of ``threads`` workers (made once; the kernels release the GIL)."""
    if threads not in _POOL:
        from concurrent.futures import ThreadPoolExecutor

        _POOL[threads] = ThreadPoolExecutor(threads, thread_name_prefix="pipeline-kernel")
    return _POOL[threads]


def rasterize_and_resolve(vert, clip_out, proj, size, tie_rule, z_test, cull,
                          later_wins_ties=False, threads=1) -> DepthOut:
    """Stages 4 and 5: the same ``DepthOut`` as ``pipeline.fast.raster.rasterize_and_resolve``
    (see the module docstring), the coverage counted when first read (``count_coverage``).
    ``threads``: see ``_draw`` (``render``'s, default 1)."""
    t0 = time.perf_counter()
    width, height = size
    nf = len(vert.faces)
    flags, key_bits = face_flags(clip_out, nf)
    flip = (1 << key_bits) - 1 if (later_wins_ties and z_test) else 0
    scale = float((1 << (63 - key_bits)) - 1)
    sets, subs = _triangle_sets(vert, clip_out, proj, size)
    buf = np.full(width * height, EMPTY if z_test else -1, dtype=np.int64)
    kept, frags = _draw(sets, size, tie_rule, cull, Z_TEST if z_test else LAST_DRAWN,
                        key_bits, flip, scale, buf, flags, threads)
    t1 = time.perf_counter()
    winner = np.empty(width * height, dtype=np.int64)
    visible = np.empty(width * height, dtype=bool)
    decode(buf, key_bits, flip, z_test, winner, visible)
    ms = {"rasterize": (t1 - t0) * 1e3, "depth": (time.perf_counter() - t1) * 1e3}
    counts = {"triangles_in": nf, "rasterized": kept, "fragments": frags, "chunks": len(sets),
              "readable_path": False, "hidden_z_rejected": 0}
    # (the flags and the sub-triangles are what the coverage's recount reads: kept as drawn)
    lazy = partial(count_coverage, sets, size, tie_rule, cull, nf)
    return DepthOut(winner, None, flags, subs, frame_counts(counts, flags, len(subs), visible),
                    ms, lazy, visible=visible)


def count_coverage(sets, size, tie_rule, cull, nf) -> np.ndarray:
    """(H*W,) int64 fragments per pixel of the frame, every kept triangle rasterized again
    (``fast.raster.count_coverage``)."""
    width, height = size
    out = np.zeros(width * height, dtype=np.int64)
    scratch = {k: np.zeros(nf, dtype=bool) for k in ("culled", "degenerate", "outside", "back")}
    _draw(sets, size, tie_rule, cull, COUNT, 1, 0, 1.0, out, scratch)
    return out
