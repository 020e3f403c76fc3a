"""The fast rasterizer: exact spans per row, for ``pipeline.rasterize.rasterize_bbox``.

Same pixels and the same depth for every fragment as the readable rasterizer (the edge functions
and tie rule of ``pipeline/rasterize.py``), without testing every pixel centre of a bounding box:
for every row a triangle spans, the three edge inequalities are solved for the covered x-interval
exactly, then the run of pixels is emitted. No Python loop over triangles or pixels. Two
arrangements of the same arithmetic, chosen per triangle by its height:

- ``rasterize_rows`` (triangles spanning at most ROWS_MAX pixel rows: nearly all of a fine mesh;
  in pieces of at least ROWS_MIN_TRIANGLES triangles): vertices rotated top-first so every row
  takes three bounds known per class, triangles sorted by class and number of rows, so "the
  triangles that have a k-th row" is a prefix of the sorted arrays. The loop runs over k (at most
  ROWS_MAX iterations per class), every step on contiguous slices.
- ``rasterize_spans`` (taller triangles, and small pieces): all (triangle, row) pairs at once,
  per-triangle values gathered to the pairs.

Fragments come grouped by strategy and row, not in draw order: the depth stage does not depend on
fragment order.
"""
from __future__ import annotations

import numpy as np

from ..project import SUBPIXEL, SUBPIXEL_BITS, RasterTriangles, bounding_boxes, take_rows
from ..rasterize import Fragments, counter_clockwise, depth_planes, owns_edge

#: Triangles spanning at most this many pixel rows go to ``rasterize_rows`` (one loop step per
#: row: ROWS_MAX bounds the Python-level iterations); taller ones to ``rasterize_spans``.
ROWS_MAX = 24
#: ... and only in pieces of at least this many triangles: below it, the fixed cost of the row
#: loop's NumPy calls is more than what it saves.
ROWS_MIN_TRIANGLES = 6000


def rasterize(tris: RasterTriangles, size: tuple[int, int], rule: str = "top-left") -> Fragments:
    """Exact rasterization of non-degenerate triangles: those spanning at most ROWS_MAX rows by
    ``rasterize_rows``, taller ones by ``rasterize_spans`` (see the module docstring).
    Fragments come grouped by strategy and row, not in draw order: the depth stage does not
    depend on fragment order."""
    parts = rasterize_parts(tris, size, rule)
    if len(parts) == 1:
        return parts[0]
    return Fragments(*(np.concatenate([getattr(p, k) for p in parts]) for k in ("pix", "tri", "z")))


def rasterize_parts(tris: RasterTriangles, size: tuple[int, int], rule: str = "top-left",
                    keep: np.ndarray | None = None):
    """``rasterize`` as a list of Fragments (one per strategy), to skip the concatenation.
    ``keep`` (T,) bool: rasterize only these triangles (saves copying the others out)."""
    _, height = size
    _, _, j0, j1 = bounding_boxes(tris)
    rows = np.minimum(j1, height - 1) - np.maximum(j0, 0) + 1    # rows inside the image
    short = rows <= ROWS_MAX
    if len(short) < ROWS_MIN_TRIANGLES:    # few triangles: the row loop's calls cost more than
        short[:] = False                   # the spans' gathers
    tall = ~short
    if keep is not None:
        short &= keep
        tall &= keep
    parts = []
    if short.any():
        parts.append(rasterize_rows(tris, size, rule, None if short.all()
                                    else np.flatnonzero(short)))
    if tall.any():
        big = np.flatnonzero(tall)
        f = rasterize_spans(tris.take(big), size, rule)
        parts.append(Fragments(f.pix, big.take(f.tri), f.z))
    return parts or [Fragments(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))]


def _depth_at_origin(tris: RasterTriangles):
    """The depth plane of each triangle as z(X, Y) = zO + zx X + zy Y in sub-pixel units (X, Y
    measured from pixel (0, 0)): returns (zO, zx, zy), (T,) float64. Both strategies evaluate it
    per row (zO + zy Y) then per pixel (+ 256 zx i), so a fragment's depth is bit-identical
    whichever made it."""
    z0, zx, zy = depth_planes(tris)
    return z0 - zx * tris.fx[:, 0] - zy * tris.fy[:, 0], zx, zy


def _emit_spans(lo, length, j, z_row, z_step, tri, width, height) -> Fragments:
    """The pixels of (triangle, row) spans — both strategies end here. Per span (S,): first
    column ``lo`` (float, an integer value), ``length`` int64 (0 = empty), GL row ``j``,
    depth ``z_row`` at column 0 of that row, depth step ``z_step`` per column, triangle index
    ``tri``. One repeat gives each fragment its span; no loop."""
    n = int(length.sum())
    start = np.cumsum(length) - length
    pr = np.repeat(np.arange(len(length)), length)                # span of each fragment
    i = np.arange(n, dtype=np.int64) - (start - lo.astype(np.int64)).take(pr)
    pix = ((height - 1 - j) * width).take(pr) + i                 # top-down row of GL row j
    z = z_step.take(pr) * i
    z += z_row.take(pr)
    np.clip(z, 0.0, 1.0, out=z)       # (NumPy 2.4: ~6x faster than a maximum and a minimum)
    return Fragments(pix=pix, tri=tri.take(pr), z=z)


#: (clockwise?, top vertex t) -> for k = 0, 1, 2 the input vertex that becomes vertex k:
#: counter-clockwise order, then rotated so that vertex 0 is the top one (see rasterize_rows).
_CCW = ((0, 1, 2), (0, 2, 1))


_ROTATE = np.array([[_CCW[cw][(t + k) % 3] for k in range(3)] for cw in (0, 1) for t in range(3)])


def _flat(A: np.ndarray):
    """(A as a flat array, step between vertices, step between triangles) of a (T, 3) array in
    either layout (component-major or C-ordered), for gathering vertex k of triangle t at
    k * step_k + t * step_t."""
    if A.T.flags.c_contiguous:
        return A.T.reshape(-1), A.shape[0], 1
    return np.ascontiguousarray(A).reshape(-1), 1, 3


def rasterize_rows(tris: RasterTriangles, size, rule="top-left", ids=None) -> Fragments:
    """Exact span rasterization of the triangles ``ids`` (all when None), row step by row step.

    The arithmetic is that of ``rasterize_spans`` (read its docstring first): on pixel row j
    (Yp = 256 j) edge k reads a_k i >= s_k = c_k - dx_k Yp, a lower bound on the column i where
    a_k > 0 (a left edge), an upper bound where a_k < 0 (a right edge). Arranged for speed:
    - Each triangle's vertices are put in counter-clockwise order and rotated so that vertex 0
      is the top one (largest Y; of two, the one whose successor is lower). Then edge 0 (0 -> 1)
      always goes down: a left edge; edge 2 (2 -> 0) goes up, or is the horizontal top; the
      middle edge 1 (1 -> 2) is a second left edge (class A) or a second right edge (class B),
      or the horizontal bottom. So each row takes exactly three bounds, known per class —
      no masks, no per-triangle choice.
    - A horizontal edge (a_k = 0) only matters on its own pixel row: s_k is biased by 1/2 so it
      is never 0 there, and s_k / a_k is then -inf (no bound) where the tie rule gives the row
      to this triangle and +inf (empty row) where not. The zero's sign makes this right for
      both slots: +0.0 for the middle edge (a lower bound in class A), -0.0 for edge 2 (an
      upper bound in class B).
    - Triangles are sorted by class, then by their number of rows, most first: step k handles
      the k-th row of every triangle of a class that has one — a prefix [:n_k] of its slice —
      so per-triangle values are read as contiguous slices, and s_k is updated in place
      (s_k -= 256 dx_k per row: exact, all integers below 2^53).
    """
    width, height = size
    Xf, step_k, step_t = _flat(tris.X)
    Yf, _, _ = _flat(tris.Y)
    src = np.arange(len(tris)) if ids is None else np.asarray(ids)
    n = len(src)
    if n == 0:
        return Fragments(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    y = [Yf.take(k * step_k + src * step_t) for k in range(3)]
    j0 = -((-np.minimum(np.minimum(y[0], y[1]), y[2])) >> SUBPIXEL_BITS)   # first row (ceil)
    j1 = np.maximum(np.maximum(y[0], y[1]), y[2]) >> SUBPIXEL_BITS          # last row (floor)
    np.maximum(j0, 0, out=j0)
    np.minimum(j1, height - 1, out=j1)
    rows = np.maximum(j1 - j0 + 1, 0)
    # Counter-clockwise order, then the top vertex t (see the docstring).
    cw = (tris.area2 if ids is None else tris.area2.take(src)) < 0
    c1, c2 = np.where(cw, y[2], y[1]), np.where(cw, y[1], y[2])
    top = ((c1 >= y[0]) & (c1 > c2)).astype(np.int64)
    top += 2 * ((c2 >= c1) & (c2 > y[0]))
    top += 3 * cw
    perm = _ROTATE.take(top, axis=0)                       # (n, 3) input vertex of vertex k
    flat = [perm[:, k] * step_k + src * step_t for k in range(3)]
    Yr = [Yf.take(f) for f in flat]
    right_mid = Yr[2] > Yr[1]                              # class B: edge 1 goes up
    # Class, then most rows first (uint8 keys: NumPy sorts small integer types by radix).
    most = int(rows.max())
    kt = np.uint8 if most < 127 else np.int64
    key = (most - rows).astype(kt)
    key += right_mid.astype(kt) * kt(most + 1)
    order = np.argsort(key, kind="stable")
    n_a = n - int(np.count_nonzero(right_mid))
    rows, j0 = rows.take(order), j0.take(order)
    Xr = [Xf.take(f.take(order)) for f in flat]
    Yr = [v.take(order) for v in Yr]
    Yp0 = (j0 * SUBPIXEL).astype(np.float64)
    A, S, D = [], [], []                                   # per edge: a_k, s_k on row j0, 256 dx_k
    for k in range(3):
        b = (k + 1) % 3
        dx, dy = Xr[b] - Xr[k], Yr[b] - Yr[k]
        c = (dx * Yr[k] - dy * Xr[k] + 1 - owns_edge(dx, dy, rule)).astype(np.float64)
        if k:                            # only edges 1 and 2 can be horizontal
            c -= 0.5 * (dy == 0)
        a = (-SUBPIXEL * dy).astype(np.float64) if k < 2 else -(SUBPIXEL * dy).astype(np.float64)
        d = dx.astype(np.float64)
        c -= d * Yp0
        A.append(a)
        S.append(c)
        D.append(d * SUBPIXEL)
    depth_in = tris if ids is None else RasterTriangles(       # only what depth planes read
        X=None, Y=None, z=take_rows(tris.z, src), inv_w=None, key=None, area2=None,
        fx=take_rows(tris.fx, src), fy=take_rows(tris.fy, src))
    zO, zx, zy = _depth_at_origin(depth_in)
    zO, zy, zx256 = zO.take(order), zy.take(order), (zx * SUBPIXEL).take(order)
    tri_of = src.take(order)

    out = []
    per_tri = (rows, j0, zO, zy, zx256, tri_of)
    with np.errstate(divide="ignore"):               # horizontal edges: +-inf, by design
        for lower, upper, start, stop in (((0, 1), (2,), 0, n_a), ((0,), (1, 2), n_a, n)):
            if stop > start:
                _class_rows(lower, upper, slice(start, stop), A, S, D, per_tri, size, out)
    if not out:
        return Fragments(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    return Fragments(*(np.concatenate([getattr(f, k) for f in out]) for k in ("pix", "tri", "z")))


def _class_rows(lower, upper, cls, A, S, D, per_tri, size, out) -> None:
    """The row steps of ``rasterize_rows`` for one class of triangles (the slice ``cls`` of
    the sorted arrays): ``lower`` / ``upper`` the edges bounding each row's span from below /
    above; A, S, D per edge; per_tri = (rows, j0, zO, zy, 256 zx, triangle id). Appends the
    Fragments of each step to ``out``."""
    width, height = size
    rows, j0, zO, zy, zx256, tri_of = per_tri
    a_, s_, d_ = [v[cls] for v in A], [v[cls] for v in S], [v[cls] for v in D]
    r, jc = rows[cls], j0[cls]
    zc, zyc, zxc, tc = zO[cls], zy[cls], zx256[cls], tri_of[cls]
    # n_at[k] = how many triangles of the class have a k-th row (rows sorted descending)
    n_at = np.searchsorted(-r, -np.arange(int(r[0])), side="left")
    for step, m in enumerate(n_at):
        m = int(m)
        lo = np.divide(s_[lower[0]][:m], a_[lower[0]][:m])
        np.ceil(lo, out=lo)
        hi = np.divide(s_[upper[-1]][:m], a_[upper[-1]][:m])
        np.floor(hi, out=hi)
        q = np.divide(s_[1][:m], a_[1][:m])  # the middle edge: lower (A) or upper (B)
        if len(lower) == 2:
            np.maximum(lo, np.ceil(q, out=q), out=lo)
        else:
            np.minimum(hi, np.floor(q, out=q), out=hi)
        for k in range(3):                   # on to the next row
            s_[k][:m] -= d_[k][:m]
        # The image's columns bound the span (+inf of an empty row: finite). np.clip with both
        # bounds (an infinite one where only one is meant): NumPy's fast loop.
        np.clip(lo, 0, width, out=lo)
        np.clip(hi, -np.inf, width - 1, out=hi)
        hi -= lo
        hi += 1
        length = np.clip(hi, 0, np.inf, out=hi).astype(np.int64)
        if length.any():
            j = jc[:m] + step
            Yp = (j * SUBPIXEL).astype(np.float64)
            out.append(_emit_spans(lo, length, j, zc[:m] + zyc[:m] * Yp, zxc[:m],
                                   tc[:m], width, height))


def rasterize_spans(tris: RasterTriangles, size: tuple[int, int], rule: str = "top-left") -> Fragments:
    """Exact span rasterization of non-degenerate triangles (see module docstring).

    For each (triangle, row) pair the three inequalities E_k >= threshold_k are solved for the
    covered columns: with X = 256 i on row Yp, edge k reads  a_k i >= c_k - dx_k Yp  where
    a_k = -256 dy_k. The pairs are laid out triangle by triangle, so per-triangle values are
    expanded with ``repeat`` (cheap) rather than gathered.

    The division is done in float64 and is still exact: every operand is an integer below 2^53,
    and a quotient n - e (e >= 1/|a|, |a| < 2^32 thanks to the guard band, |n| < 2^14) is never
    rounded onto the integer n, so floor/ceil give the integer answers.
    """
    width, height = size
    X, Y = counter_clockwise(tris)
    # Edge-major layout (3, T): every per-edge row below is one contiguous array.
    X, Y = X.T, Y.T
    dx, dy = np.roll(X, -1, axis=0) - X, np.roll(Y, -1, axis=0) - Y     # edge k: vertex k -> k+1
    threshold = np.where(owns_edge(dx, dy, rule), 0, 1)
    a = (-SUBPIXEL * dy).astype(np.float64)                             # (3, T)
    c = (threshold + dx * Y - dy * X).astype(np.float64)
    # Rows whose centre (Y = 256 j) lies within the triangle's y-extent, clipped to the image.
    j0 = np.maximum(-((-np.minimum(np.minimum(Y[0], Y[1]), Y[2])) >> SUBPIXEL_BITS), 0)
    j1 = np.minimum(np.maximum(np.maximum(Y[0], Y[1]), Y[2]) >> SUBPIXEL_BITS, height - 1)
    rows = np.maximum(j1 - j0 + 1, 0)
    # One repeat builds the pair -> triangle index; everything per pair is then a take (np.take
    # is several times faster than np.repeat or fancy indexing here).
    t = np.repeat(np.arange(len(tris)), rows)                           # triangle of each pair
    j = np.arange(len(t)) - (np.cumsum(rows) - rows - j0).take(t)
    Yp = (j * SUBPIXEL).astype(np.float64)

    ar = np.take(a, t, axis=1)                                          # (3, P)
    s = np.take(c, t, axis=1) - np.take(dx.astype(np.float64), t, axis=1) * Yp
    with np.errstate(divide="ignore", invalid="ignore"):
        q = s / ar
    lo_k = np.where(ar > 0, np.ceil(q), -np.inf)
    hi_k = np.where(ar < 0, np.floor(q), np.inf)
    lo = np.maximum(np.maximum(np.maximum(lo_k[0], lo_k[1]), lo_k[2]), 0)
    hi = np.minimum(np.minimum(np.minimum(hi_k[0], hi_k[1]), hi_k[2]), width - 1)
    blocked = (ar == 0) & (s > 0)                                       # a horizontal edge fails
    empty = blocked[0] | blocked[1] | blocked[2] | (hi < lo)
    length = np.where(empty, 0, hi - lo + 1).astype(np.int64)
    # Depth: the plane at each row's start (per pair), then its x-slope per pixel — the same
    # expression as ``rasterize_rows``, so both strategies give bit-identical depths.
    zO, zx, zy = _depth_at_origin(tris)
    return _emit_spans(lo, length, j, zO.take(t) + zy.take(t) * Yp,
                       (zx * SUBPIXEL).take(t), t, width, height)


