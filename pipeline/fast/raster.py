"""Rasterize + depth, fast: batches of triangles drawn straight into a packed z-buffer.

Stands for ``depth.run_depth(rasterize.run_rasterize(...))`` with the default edge function, tie
rule and depth test (tests check every buffer is the same): the span rasterizer (``spans``) and
the packed-key z-buffer (``zbuffer``), interleaved piece by piece so that fragments never all
exist at once, and the back faces drawn last through hierarchical z.
"""
from __future__ import annotations

import time
from functools import partial

import numpy as np

from ..clip import MAX_SUB
from ..depth import DepthOut, frame_counts
from ..project import (RasterTriangles, component_major, face_vertices, min3, setup_triangles,
                       signed_area2, simple_triangles, sub_triangles, window_cm)
from ..rasterize import CHUNK_FRAGMENTS, CHUNK_TRIANGLES, chunks, depth_planes, pieces
from .spans import rasterize_parts
from .zbuffer import DepthBuffer

#: Faces per batch of the set-up pass (snapped vertices, area, box: ~120 bytes a face).
SETUP_TRIANGLES = 1 << 16
#: Draw back faces last and reject those hidden behind what their screen tiles already hold.
#: Exact: the frame is the same with it off (tests check that).
HIERARCHICAL_Z = True
#: ... when the back faces that it can reject (bounding box at most HZ_MAX_BOX pixels a side:
#: larger ones span more than 2 x 2 of the coarsest tiles) have bounding boxes holding at least
#: this many pixel centres in all: below, the tiles and the second pass cost more than the
#: rasterization they can save.
HZ_MIN_BACK_AREA = 32768
HZ_MAX_BOX = 128


def rasterize_and_resolve(vert, clip_out, proj, size, tie_rule, z_test, cull,
                          later_wins_ties=False, hierarchical_z=None) -> DepthOut:
    """Stages 4 and 5 with the default edge function, tie rule and depth test: the same
    ``DepthOut`` as ``depth.run_depth(rasterize.run_rasterize(...))`` (the coverage counted when
    first read), in passes over batches of triangles, so fragments never all exist at once:

    1. set-up (``_set_up``): every unclipped face's snapped vertices -> signed area and
       bounding box; the flags (back, degenerate, culled, no pixel centre); the faces to draw.
    2. draw: those faces — only the front-facing ones when hierarchical z is on — and the
       clipped faces' sub-triangles, in pieces within the fragment budget: rasterize
       (``spans``), pack the depth keys, merge them into the depth buffer (``zbuffer``).
    3. hierarchical z (z test only, ``_survivors``): the back faces, each first tested against
       the coarse depth of its screen tiles (4, 16 or 64 px); only those that may still win a
       pixel are rasterized. The result is the same as drawing everything in one pass: the
       depth test is order-independent and only triangles that cannot win are rejected.
    The coverage (fragments per pixel) is counted, every kept face and sub-triangle rasterized
    again, only when someone first reads it (``count_coverage``): drawing saves an ``add.at``
    per fragment for a buffer only the overdraw view reads.
    ``hierarchical_z``: None = ``HIERARCHICAL_Z``; False draws every face in step 2.
    """
    width, height = size
    nf = len(vert.faces)
    flags, key_bits = face_flags(clip_out, nf)
    subs = sub_triangles(clip_out, size)
    buf = DepthBuffer(width * height, key_bits, z_test, later_wins_ties, count=False)
    counts = {"triangles_in": nf, "rasterized": 0, "fragments": 0, "chunks": 0}
    ms = {"rasterize": 0.0, "depth": 0.0}
    window = window_cm(proj)
    defer_back = z_test and (HIERARCHICAL_Z if hierarchical_z is None else hierarchical_z)
    t_start = time.perf_counter()

    def draw(piece, keep=None):
        """Rasterize one piece and pack its depth keys."""
        tris = (piece if isinstance(piece, RasterTriangles)
                else simple_triangles(vert, proj, window, piece))
        frags = rasterize_parts(tris, size, tie_rule, keep)
        return ([(f.pix, buf.pack(f.z, tris.key.take(f.tri))) for f in frags],
                len(tris) if keep is None else int(np.count_nonzero(keep)))

    def merge(packed, n_tris):
        t1 = time.perf_counter()
        for pix, key in packed:
            buf.add_packed(pix, key)
            counts["fragments"] += len(pix)
        counts["rasterized"] += n_tris
        counts["chunks"] += 1
        ms["depth"] += (time.perf_counter() - t1) * 1e3

    # -- 1. set-up, 2. draw -------------------------------------------------------------------
    draw_ids, draw_box, back_ids, back_bb = _set_up(vert, proj, clip_out.simple, flags, size,
                                                    cull, defer_back)
    for packed, n_tris in map(draw, pieces(draw_ids, draw_box)
                              + _sub_pieces(subs, flags, size, cull)):
        merge(packed, n_tris)
    # -- 3. hierarchical z: the deferred back faces that may still win a pixel ------------------
    hidden = 0
    if len(back_ids):
        t1 = time.perf_counter()
        tiles = buf.tile_max(width, height)
        ms["depth"] += (time.perf_counter() - t1) * 1e3
        keep, hidden = _survivors(buf, tiles, vert, window, back_ids, back_bb, height)
        for packed, n_tris in map(draw, pieces(back_ids.take(keep),
                                                _box_size([v.take(keep) for v in back_bb]))):
            merge(packed, n_tris)
    ms["rasterize"] = (time.perf_counter() - t_start) * 1e3 - ms["depth"]
    t0 = time.perf_counter()
    winner = buf.winners()
    ms["depth"] += (time.perf_counter() - t0) * 1e3     # (the winners are depth's result)
    visible = winner >= 0
    counts["readable_path"] = False
    counts["hidden_z_rejected"] = hidden
    return DepthOut(winner, None, flags, subs, frame_counts(counts, flags, len(subs), visible),
                    ms, partial(count_coverage, vert, clip_out, proj, size, tie_rule, cull, flags),
                    visible=visible)


def face_flags(clip_out, nf: int):
    """(the per-face flags of ``depth.DepthOut``, (F,) bool each: "culled", "degenerate",
    "outside", "back" all False for set-up to set, "clipped" and "offscreen" from the clip
    stage; the bits of a face's draw key, face * MAX_SUB + sub-triangle)."""
    flags = {k: np.zeros(nf, dtype=bool) for k in ("culled", "degenerate", "outside", "back")}
    flags["clipped"] = clip_out.clipped
    flags["offscreen"] = clip_out.offscreen.copy()
    return flags, max(1, int(nf * MAX_SUB - 1).bit_length())


def _cat(parts):
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


def _box_size(bb):
    """Pixel centres in bounding boxes (i0, i1, j0, j1), int64."""
    i0, i1, j0, j1 = (np.asarray(v, np.int64) for v in bb)
    return np.maximum(i1 - i0 + 1, 0) * np.maximum(j1 - j0 + 1, 0)


def _set_up(vert, proj, simple, flags, size, cull, defer_back):
    """Step 1 for the unclipped faces ``simple``, in batches: sets their flags; returns (ids to
    draw now, their box sizes, ids of the back faces deferred to hierarchical z, their
    bounding boxes (i0, i1, j0, j1) int16)."""
    nf = len(vert.faces)

    def mark(name, ids, mask):
        """Set flag ``name`` of the faces ``ids`` (a slice or an index array) where ``mask``."""
        if isinstance(ids, slice):
            flags[name][ids] |= mask
        else:
            flags[name][ids[mask]] = True

    def setup(ids):
        f = face_vertices(vert, ids)
        X, Y = component_major(X32, f), component_major(Y32, f)
        area2 = signed_area2(X, Y)
        keep, degenerate, culled, outside, box, bb = setup_triangles(
            RasterTriangles(X, Y, None, None, None, area2, None, None), size, cull, boxes=True)
        back = area2 < 0
        for name, mask in (("back", back), ("degenerate", degenerate), ("culled", culled),
                           ("outside", outside & ~culled & ~degenerate)):
            mark(name, ids, mask)
        if isinstance(ids, slice):
            ids = np.arange(ids.start, ids.stop, dtype=np.int64)
        if not defer_back:
            return ids[keep], box[keep], ids[:0], tuple(v[:0] for v in bb)
        now, later = keep & ~back, np.flatnonzero(keep & back)
        # The deferred faces' boxes are kept until the hierarchical-z pass: int16 is enough
        # (kept boxes lie inside the image, whose sides are at most MAX_IMAGE_SIDE).
        return (ids[now], box[now], ids.take(later),
                tuple(v.take(later).astype(np.int16) for v in bb))

    # Set-up reads int32 copies of the snapped vertices: exact for unclipped faces, whose
    # vertices lie inside the guard band (|X| < 2^23; the values of vertices only clipped faces
    # use may wrap, and are never read), and int32 bounding boxes cost half as much.
    X32, Y32 = proj.X.astype(np.int32), proj.Y.astype(np.int32)
    every = len(simple) == nf          # nothing clipped or off-screen: ids are slices
    batches = [slice(a, min(a + SETUP_TRIANGLES, len(simple))) if every
               else simple[a:a + SETUP_TRIANGLES] for a in range(0, len(simple), SETUP_TRIANGLES)]
    parts = list(zip(*map(setup, batches))) or [[], [], [], []]
    draw_ids, draw_box, back_ids = (_cat(list(p)) for p in parts[:3])
    back_bb = [_cat([b[k] for b in parts[3]]) for k in range(4)]     # i0, i1, j0, j1
    i0, i1, j0, j1 = back_bb
    small = (i1 - i0 < HZ_MAX_BOX) & (j1 - j0 < HZ_MAX_BOX)    # (int16: no overflow here)
    if 0 < len(back_ids) and int(_box_size(back_bb)[small].sum()) < HZ_MIN_BACK_AREA:
        # too little to reject to repay the tiles: draw them now
        draw_ids = np.concatenate([draw_ids, back_ids])
        draw_box = np.concatenate([draw_box, _box_size(back_bb)])
        back_ids = back_ids[:0]
    return draw_ids, draw_box, back_ids, back_bb


def _sub_pieces(subs, flags, size, cull) -> list:
    """Step 1 for the clipped faces' sub-triangles (their flags set on the parent faces), and
    the pieces of the kept ones."""
    if not len(subs):
        return []
    keep, degenerate, culled, outside, box = setup_triangles(subs, size, cull)
    parent = subs.key // MAX_SUB
    for name, mask in (("back", subs.area2 < 0), ("degenerate", degenerate),
                       ("culled", culled), ("outside", outside & ~culled & ~degenerate)):
        flags[name][parent[mask]] = True
    kept = np.flatnonzero(keep)
    return [subs.take(kept[a:b]) for a, b in
            chunks(len(kept), box[kept] // 2, CHUNK_TRIANGLES, CHUNK_FRAGMENTS)]


def _survivors(buf, tiles, vert, window, back_ids, back_bb, height):
    """Step 3: which deferred back faces may still win a pixel (indices into ``back_ids``),
    and how many hierarchical z rejected."""
    survivors, hidden_n = [], 0
    for a in range(0, len(back_ids), CHUNK_TRIANGLES):
        # The boxes come from set-up; only the depth is gathered here.
        ids, bb = back_ids[a:a + CHUNK_TRIANGLES], [v[a:a + CHUNK_TRIANGLES] for v in back_bb]
        f = face_vertices(vert, ids)
        fx, fy, z = (component_major(v, f) for v in window)
        _, zx, zy = depth_planes(RasterTriangles(X=None, Y=None, z=z, inv_w=None, key=None,
                                                 area2=None, fx=fx, fy=fy))
        # A covered pixel centre lies within half a sub-pixel unit (per axis) of the unsnapped
        # triangle, where depth >= the smallest vertex depth: bound the extrapolation by one
        # unit per axis.
        zmin = min3(z) - (np.abs(zx) + np.abs(zy)) - 1e-12
        hidden = buf.hidden(tiles, zmin, *bb, height)
        hidden_n += int(np.count_nonzero(hidden))
        survivors.append(np.flatnonzero(~hidden) + a)
    return _cat(survivors), hidden_n


def count_coverage(vert, clip_out, proj, size, tie_rule, cull, flags) -> np.ndarray:
    """(H*W,) int64 the fragments per pixel of a frame before the depth test: every unclipped
    face that set-up kept (not culled, degenerate or without a pixel centre: ``flags``) and
    every kept sub-triangle of the clipped ones, rasterized again and counted — what drawing
    them made, the faces hierarchical z rejected included."""
    width, height = size
    simple = clip_out.simple
    dropped = flags["culled"] | flags["degenerate"] | flags["outside"]
    kept = simple[~dropped.take(simple)]
    window = window_cm(proj)
    out = np.zeros(width * height, dtype=np.int64)
    todo = [simple_triangles(vert, proj, window, kept[a:a + CHUNK_TRIANGLES])
            for a in range(0, len(kept), CHUNK_TRIANGLES)]
    subs = sub_triangles(clip_out, size)
    if len(subs):
        keep = setup_triangles(subs, size, cull)[0]
        todo.append(subs.take(np.flatnonzero(keep)))
    for tris in todo:
        for f in rasterize_parts(tris, size, tie_rule):
            np.add.at(out, f.pix, 1)
    return out
