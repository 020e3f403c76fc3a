"""``render``: runs the stages in order, caches what did not change, and builds the Frame.

Read the stages in order: vertex.py, clip.py, project.py, rasterize.py, depth.py, shade.py,
output.py. This file wires them together, and holds the interpolate stage:

    vertex -> clip -> project -> rasterize + depth (in passes over batches, the back faces last
    through hierarchical z: ``_rasterize_and_resolve``) -> interpolate -> lighting -> shade
    -> output

The stage cache. Every stage's output is stored with a key made of exactly the inputs it depends
on (meshes and their versions, camera, size, options, lights, materials...). When the key is
unchanged the stored output is reused and the stage record says ``skipped='cached: ...'``. So a
k_s slider re-runs ``shade`` and ``output`` only; moving a light re-runs ``lighting`` too (the
G-buffer — visible face, position and normal per pixel — is kept: deferred shading). The cache
lives on the Scene object (the last two keys per stage), so separate scenes (e.g. separate app
sessions) never share.
"""
from __future__ import annotations

import time
import weakref
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from . import output, parallel, shade, stages
from .clip import MAX_SUB, run_clip
from .depth import DepthBuffer, depth_test_lequal, resolve_in_order
from .frame import Frame, StageRecord
from .project import (SUBPIXEL, RasterTriangles, component_major, min3,
                      project_points, run_project, setup_triangles, signed_area2, unsnapped)
from .rasterize import (TIE_RULES, depth_planes, owns_edge,
                        rasterize_bbox, rasterize_parts, screen_barycentrics)
from .scene import MAX_IMAGE_SIDE, Camera, Scene
from .vertex import normalize, run_vertex

MODES = ("minimal", "zbuffer", "flat", "gouraud", "phong")
CONVENTIONS = ("textbook", "vtk")
#: Triangles per rasterization chunk, and the fragment budget of one chunk (bounds peak memory).
CHUNK_TRIANGLES = 1 << 15
CHUNK_FRAGMENTS = 1 << 19
#: Faces per batch of the set-up pass (snapped vertices, area, box: ~120 bytes a face).
SETUP_TRIANGLES = 1 << 16
#: Draw back faces last and reject those hidden behind what their screen tiles already hold (see
#: ``_rasterize_and_resolve``). Exact: the frame is the same with it off (tests check that).
HIERARCHICAL_Z = True
#: ... when the back faces that it can reject (bounding box at most HZ_MAX_BOX pixels a side:
#: larger ones span more than 2 x 2 of the coarsest tiles) have bounding boxes holding at least
#: this many pixel centres in all: below, the tiles and the second pass (~0.5 ms) cost more
#: than the rasterization they can save. (Measured 2026-12-14, median of 30 frames: a 12-face
#: cube at 128x128, 18k: 2.0 ms without, 2.5 with; a 384-face sphere at 512x512: 30.5-34.4 ms
#: without, 28.3 with; a 12-face cube at 512x512, boxes too big to reject: 16.1 vs 16.3 ms.)
HZ_MIN_BACK_AREA = 32768
HZ_MAX_BOX = 128
#: Pixels per block in the per-pixel stages (interpolate, lighting): ~L2-sized temporaries.
BLOCK = 1 << 15
#: MAX_SUB = 2**SUB_SHIFT: a draw key's face is key >> SUB_SHIFT (a shift, not an int64 division).
SUB_SHIFT = MAX_SUB.bit_length() - 1
assert MAX_SUB == 1 << SUB_SHIFT


# ---------------------------------------------------------------------------------------------
class StageCache:
    """Stage outputs with the keys they were computed from: the last ``keep`` keys per stage
    (2: switching back and forth — minimal vs zbuffer, textbook vs vtk conventions, two
    cameras — finds both cached)."""

    def __init__(self, keep: int = 2):
        self.keep = keep
        self.entries: dict = {}           # stage name -> list of (key, value), newest last

    def has(self, name, key) -> bool:
        """Whether stage ``name`` holds an output for ``key`` (``run`` would reuse it)."""
        return any(k == key for k, _ in self.entries.get(name, ()))

    def run(self, name, key, compute, records, counts=None):
        slot = self.entries.setdefault(name, [])
        for i, (k, value) in enumerate(slot):
            if k == key:
                slot.append(slot.pop(i))  # most recently used last
                records.append(StageRecord(name, 0.0, counts(value) if counts else {},
                                           "cached: its inputs did not change since the last "
                                           "render"))
                return value
        t0 = time.perf_counter()
        value = compute()
        ms = (time.perf_counter() - t0) * 1e3
        records.append(StageRecord(name, ms, counts(value) if counts else {}, None))
        slot.append((key, value))
        del slot[:-self.keep]
        return value


def _scene_cache(scene: Scene) -> StageCache:
    cache = scene.__dict__.get("_stage_cache")
    if cache is None:
        cache = StageCache()
        scene.__dict__["_stage_cache"] = cache
    return cache


def _readonly(*arrays):
    for a in arrays:
        a.flags.writeable = False


# ---------------------------------------------------------------------------------------------
@dataclass
class RasterOut:
    """What rasterize + depth leave behind (all that later stages and ``explain`` need).

    - ``winner`` (H*W,) int64 draw key of the visible fragment, -1 background (top-down order).
    - ``coverage`` (H*W,) int64 fragments per pixel before the depth test: counted when first
      read on the fast path (``lazy_coverage``; only the overdraw view needs it), while drawing
      on the readable one (``drawn_coverage``).
    - ``flags`` dict of (F,) bool per face: culled, clipped, degenerate, offscreen, outside (no
      pixel centre), back (clockwise on screen).
    - ``subs`` RasterTriangles of the clipped faces' sub-triangles (keys sorted).
    - ``counts`` dict of numbers for the stage records; ``ms`` per stage.
    """

    winner: np.ndarray
    drawn_coverage: np.ndarray | None
    flags: dict
    subs: RasterTriangles
    counts: dict
    ms: dict = field(default_factory=dict)
    #: () -> (H*W,) int64 the coverage, counted from scratch (``drawn_coverage`` None).
    lazy_coverage: object = None
    #: (token, share, dtype, time sent, weights, pool block, Fused or None) when a worker
    #: process is already interpolating the last visible pixels of this frame
    #: (``pipeline.parallel``), else None.
    prefetch: tuple | None = None
    #: (H*W,) bool ``winner >= 0``: the pixels something was drawn at (computed once: the
    #: covered count, the visible pixels and their rows all read it).
    visible: np.ndarray | None = None

    @property
    def coverage(self) -> np.ndarray:
        """(H*W,) int64 fragments per pixel before the depth test, the triangles hierarchical
        z rejected included."""
        if self.drawn_coverage is None:
            self.drawn_coverage, self.lazy_coverage = self.lazy_coverage(), None
        return self.drawn_coverage


def _simple_triangles(vert, proj, window_cm, ids) -> RasterTriangles:
    """RasterTriangles of unclipped faces ``ids`` (a slice or an index array), gathered
    component-major from the per-vertex projection (``window_cm``: (fx, fy, z) per vertex,
    (V,) each, from ``_window_cm``)."""
    f = _face_vertices(vert, ids)
    X, Y = component_major(proj.X, f), component_major(proj.Y, f)
    fx, fy, z = (component_major(a, f) for a in window_cm)
    key = (ids * MAX_SUB if not isinstance(ids, slice)
           else np.arange(ids.start, ids.stop, dtype=np.int64) * MAX_SUB)
    return RasterTriangles(X, Y, z, None, key, signed_area2(X, Y), fx, fy)


def _window_cm(proj):
    """Per-vertex unsnapped x, y (sub-pixel units) and depth, each (V,) contiguous (reading
    the window coordinates' own rows: ``Projected.window`` is a view of (3, V) storage)."""
    wx, wy, z = proj.window.T
    return unsnapped(wx), unsnapped(wy), np.ascontiguousarray(z)


def _sub_triangles(clip_out, size) -> RasterTriangles:
    window, X, Y, inv_w, fx, fy = project_points(clip_out.sub_clip, size)
    key = clip_out.sub_parent * MAX_SUB + clip_out.sub_index
    return RasterTriangles(X, Y, window[..., 2], inv_w, key, signed_area2(X, Y), fx, fy,
                           bary=clip_out.sub_bary)


def _chunks(n, weights, max_n, max_weight):
    """Split range(n) into consecutive pieces of <= max_n items and about <= max_weight."""
    start = 0
    cum = np.cumsum(weights)
    while start < n:
        base = cum[start - 1] if start else 0
        end = int(np.searchsorted(cum, base + max_weight, side="right"))
        end = min(max(end, start + 1), start + max_n, n)
        yield start, end
        start = end


def _face_vertices(vert, ids) -> np.ndarray:
    """(3, n) int64 vertex ids of faces ``ids`` (a slice or an index array), each row
    contiguous: the index of several ``component_major`` gathers (a strided index would be
    copied by every one of them), gathered from ``vert.faces_cm``."""
    fc = vert.faces_cm
    if isinstance(ids, slice):
        return fc[:, ids] if fc.dtype == np.int64 else fc[:, ids].astype(np.int64)
    out = np.empty((3, len(ids)), dtype=np.int64)   # int64: the fast index type of gathers
    for k in range(3):
        out[k] = fc[k].take(ids)
    return out


def _rasterize_and_resolve(vert, clip_out, proj, size, tie_rule, z_test, cull, fns, readable,
                           later_wins_ties=False, share=None, buffers=None, join=None,
                           resolve=True):
    """Stages 4 and 5, in passes over batches of triangles, so fragments never all exist at
    once:

    1. set-up: every unclipped face's snapped vertices -> signed area and bounding box; the
       flags (back, degenerate, culled, no pixel centre); the faces left to draw.
    2. draw: those faces — only the front-facing ones when hierarchical z is on — and the
       clipped faces' sub-triangles, in pieces within the fragment budget: rasterize, pack
       the depth keys, merge them into the depth buffer.
    3. hierarchical z (z test only): the back faces, each first tested against the coarse
       depth of its screen tiles (4, 16 or 64 px); only those that may still win a pixel are
       rasterized. The result is the same as drawing everything in one pass: the depth test
       is order-independent (see depth.py) and only triangles that cannot win are rejected.
    The coverage (fragments per pixel, the overdraw) is not counted while drawing: it is
    counted, every kept face and sub-triangle rasterized again, when someone first reads it
    (``count_coverage``) — drawing saves the ``add.at`` per fragment (~0.7 ms per 512x512
    frame with two processes) for a buffer only the overdraw view reads.

    How ``pipeline.parallel`` splits a frame between two processes (the defaults draw it all):
    ``share`` (a, b) draws only the unclipped faces ``clip_out.simple[a:b]`` (the clipped
    faces' sub-triangles only when a == 0); ``buffers`` (best,) holds the depth buffer's array
    to accumulate into (shared memory); ``join(buf, flags, counts)``, called after drawing and
    before the winners are read, merges the other share into it and returns how many faces
    its hierarchical z rejected; ``resolve=False`` stops there and returns (flags, counts,
    rejected faces, ms) instead of a RasterOut.
    """
    width, height = size
    nf = len(vert.faces)
    flags = {k: np.zeros(nf, dtype=bool) for k in ("culled", "degenerate", "outside", "back")}
    flags["clipped"] = clip_out.clipped
    flags["offscreen"] = clip_out.offscreen.copy()
    key_bits = max(1, int(nf * MAX_SUB - 1).bit_length())
    simple = clip_out.simple
    a_share, b_share = share if share is not None else (0, len(simple))
    subs = _sub_triangles(clip_out, size)
    draw_subs = a_share == 0 and len(subs)
    buf = DepthBuffer(width * height, key_bits, z_test, later_wins_ties, buffers, count=False)
    all_frags = []  # only for the readable resolve (small homework scenes)
    hidden_parts = []  # how many faces hierarchical z rejected, per chunk
    counts = {"triangles_in": nf, "rasterized": 0, "fragments": 0, "chunks": 0}
    ms = {"rasterize": 0.0, "depth": 0.0}
    window_cm = _window_cm(proj)
    defer_back = z_test and HIERARCHICAL_Z and not readable
    t_start = time.perf_counter()

    def mark(name, ids, mask):
        """Set flag ``name`` of the faces ``ids`` (a slice or an index array) where ``mask``."""
        if isinstance(ids, slice):
            flags[name][ids] |= mask
        else:
            flags[name][ids[mask]] = True

    # -- 1. set-up --------------------------------------------------------------------------
    def setup(ids):
        """Flags the faces ``ids`` (a slice or an index array); returns (ids to draw now, their
        box sizes, ids of deferred back faces, their bounding boxes (i0, i1, j0, j1))."""
        f = _face_vertices(vert, ids)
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
    setup_batches = [slice(a, min(a + SETUP_TRIANGLES, b_share)) if every
                     else simple[a:min(a + SETUP_TRIANGLES, b_share)]
                     for a in range(a_share, b_share, SETUP_TRIANGLES)]
    draw_ids, draw_box, back_ids, back_bb = [], [], [], []
    for now, box, later, later_bb in map(setup, setup_batches):
        draw_ids.append(now)
        draw_box.append(box)
        back_ids.append(later)
        back_bb.append(later_bb)
    cat = (lambda parts: np.concatenate(parts) if parts else np.zeros(0, np.int64))
    draw_ids, draw_box, back_ids = cat(draw_ids), cat(draw_box), cat(back_ids)
    back_bb = [cat([b[k] for b in back_bb]) for k in range(4)]     # i0, i1, j0, j1

    def box_size(bb):
        i0, i1, j0, j1 = (np.asarray(v, np.int64) for v in bb)
        return np.maximum(i1 - i0 + 1, 0) * np.maximum(j1 - j0 + 1, 0)

    i0, i1, j0, j1 = back_bb
    small = (i1 - i0 < HZ_MAX_BOX) & (j1 - j0 < HZ_MAX_BOX)    # (int16: no overflow here)
    if 0 < len(back_ids) and int(box_size(back_bb)[small].sum()) < HZ_MIN_BACK_AREA:
        # too little to reject to repay the tiles: draw them now
        draw_ids = np.concatenate([draw_ids, back_ids])
        draw_box = np.concatenate([draw_box, box_size(back_bb)])
        back_ids = back_ids[:0]

    sub_pieces = []
    if draw_subs:
        keep, degenerate, culled, outside, box = setup_triangles(subs, size, cull)
        parent = subs.key // MAX_SUB
        for name, mask in (("back", subs.area2 < 0), ("degenerate", degenerate),
                           ("culled", culled), ("outside", outside & ~culled & ~degenerate)):
            mark(name, parent, mask)
        kept = np.flatnonzero(keep)
        sub_pieces = [subs.take(kept[a:b]) for a, b in
                      _chunks(len(kept), box[kept] // 2, CHUNK_TRIANGLES, CHUNK_FRAGMENTS)]

    # Pieces: equal-sized runs of faces within the triangle and fragment budgets.
    def pieces(ids, box):
        step = max(1, -(-len(ids) // max(1, -(-len(ids) // CHUNK_TRIANGLES))))
        return [ids[a:b] for a, b in _chunks(len(ids), box // 2, step, CHUNK_FRAGMENTS)]

    def gather(piece):
        return (piece if isinstance(piece, RasterTriangles)
                else _simple_triangles(vert, proj, window_cm, piece))

    def draw(piece, keep=None):
        """Rasterize one piece and pack its depth keys."""
        tris = gather(piece)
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

    # -- 2. draw ------------------------------------------------------------------------------
    todo = pieces(draw_ids, draw_box) + sub_pieces
    if readable:
        for piece in todo:
            tris = gather(piece)
            t0 = time.perf_counter()
            frags = rasterize_bbox(tris, size, tie_rule, fns["edge_function"],
                                   fns["owns_edge"])
            ms["rasterize"] += (time.perf_counter() - t0) * 1e3
            all_frags.append((frags.pix, frags.z, tris.key[frags.tri]))
            counts["rasterized"] += len(tris)
            counts["fragments"] += len(frags.pix)
            counts["chunks"] += 1
    else:
        for packed, n_tris in map(draw, todo):
            merge(packed, n_tris)

    # -- 3. hierarchical z: the deferred back faces ---------------------------------------------
    if len(back_ids):
        t1 = time.perf_counter()
        tiles = buf.tile_max(width, height)
        ms["depth"] += (time.perf_counter() - t1) * 1e3
        survivors = []
        for a in range(0, len(back_ids), CHUNK_TRIANGLES):
            # The boxes come from set-up; only the depth is gathered here.
            ids, bb = back_ids[a:a + CHUNK_TRIANGLES], [v[a:a + CHUNK_TRIANGLES] for v in back_bb]
            f = _face_vertices(vert, ids)
            fx, fy, z = (component_major(v, f) for v in window_cm)
            _, zx, zy = depth_planes(RasterTriangles(X=None, Y=None, z=z, inv_w=None, key=None,
                                                     area2=None, fx=fx, fy=fy))
            # A covered pixel centre lies within half a sub-pixel unit (per axis) of the
            # unsnapped triangle, where depth >= the smallest vertex depth: bound the
            # extrapolation by one unit per axis.
            zmin = min3(z) - (np.abs(zx) + np.abs(zy)) - 1e-12
            hidden = buf.hidden(tiles, zmin, *bb, height)
            hidden_parts.append(int(np.count_nonzero(hidden)))
            survivors.append(np.flatnonzero(~hidden) + a)
        # The back faces that may still win a pixel: drawn like the front faces.
        keep = cat(survivors)
        for packed, n_tris in map(draw, pieces(back_ids.take(keep),
                                                box_size([v.take(keep) for v in back_bb]))):
            merge(packed, n_tris)
    if join is not None:
        hidden_parts.append(join(buf, flags, counts))
    if not resolve:
        ms["rasterize"] = (time.perf_counter() - t_start) * 1e3 - ms["depth"]
        return flags, counts, sum(hidden_parts), ms
    if not readable:
        ms["rasterize"] = (time.perf_counter() - t_start) * 1e3 - ms["depth"]

    if readable:
        t0 = time.perf_counter()
        pix, z, key = (np.concatenate(parts) for parts in zip(*all_frags)) if all_frags else (
            np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64))
        if z_test:
            winner, coverage, _ = resolve_in_order(pix, z, key, width * height,
                                                   fns["depth_test"])
        else:  # no z test: last drawn wins
            winner = np.full(width * height, -1, dtype=np.int64)
            np.maximum.at(winner, pix, key)
            coverage = np.bincount(pix, minlength=width * height).astype(np.int64)
        ms["depth"] += (time.perf_counter() - t0) * 1e3
    else:
        t0 = time.perf_counter()
        winner, coverage = buf.winners(), None
        ms["depth"] += (time.perf_counter() - t0) * 1e3     # (the winners are depth's result)
    counts["offscreen"] = int(np.count_nonzero(flags["offscreen"]))
    counts["clipped"] = int(np.count_nonzero(flags["clipped"]))
    counts["sub_triangles"] = len(subs)
    counts["culled"] = int(np.count_nonzero(flags["culled"]))
    counts["degenerate"] = int(np.count_nonzero(flags["degenerate"]))
    counts["no_pixel_centre"] = int(np.count_nonzero(flags["outside"]))
    visible = winner >= 0
    counts["covered_pixels"] = int(np.count_nonzero(visible))
    counts["readable_path"] = readable
    counts["hidden_z_rejected"] = sum(hidden_parts)
    return RasterOut(winner, coverage, flags, subs, counts, ms,
                     None if coverage is not None else
                     partial(count_coverage, vert, clip_out, proj, size, tie_rule, cull, flags),
                     visible=visible)


def count_coverage(vert, clip_out, proj, size, tie_rule, cull, flags) -> np.ndarray:
    """(H*W,) int64 the fragments per pixel of a frame before the depth test: every unclipped
    face that set-up kept (not culled, degenerate or without a pixel centre: ``flags``) and
    every kept sub-triangle of the clipped ones, rasterized again and counted — what drawing
    them made, the faces hierarchical z rejected included."""
    width, height = size
    simple = clip_out.simple
    dropped = flags["culled"] | flags["degenerate"] | flags["outside"]
    kept = simple[~dropped.take(simple)]
    window_cm = _window_cm(proj)
    out = np.zeros(width * height, dtype=np.int64)
    pieces = [_simple_triangles(vert, proj, window_cm, kept[a:a + CHUNK_TRIANGLES])
              for a in range(0, len(kept), CHUNK_TRIANGLES)]
    subs = _sub_triangles(clip_out, size)
    if len(subs):
        keep = setup_triangles(subs, size, cull)[0]
        pieces.append(subs.take(np.flatnonzero(keep)))
    for tris in pieces:
        for f in rasterize_parts(tris, size, tie_rule):
            np.add.at(out, f.pix, 1)
    return out


# ---------------------------------------------------------------------------------------------
class GBuffer:
    """The visible fragment of every covered pixel (P of them), the input of deferred shading.

    - ``pix`` (P,) int64 top-down pixel index; ``face`` (P,) int64 scene face id;
      ``front`` (P,) bool front-facing on screen;
    - ``position``, ``normal`` (P, 3) world space (normal interpolated, unit, 0 if the
      interpolated normal vanishes), in the shading precision (float64 or float32). The fast
      path stores them component-major, (3, P), and these are transposed views of that storage
      (``position.T`` is the contiguous (3, P) array).
    - ``bary`` (P, 3) float64 perspective-correct barycentrics in the ORIGINAL face and
      ``depth`` (P,) float64 window depth: shading needs neither, so the fast path computes them
      only when first read (the Frame's bary / depth buffers, ``explain``).
    - ``weights`` (P, 3) the same barycentrics in the shading precision, as the fast path
      computed them on the way to position and normal (a transposed view of (3, P)), for
      Gouraud's interpolation of vertex colours — kept when the mode needs them, else computed
      again when first read; None on the readable path (use ``bary``).
    """

    #: (token, m, Fused or None) when a worker process interpolated the pixels from m on and
    #: still holds them (``pipeline.parallel``), so that it can light them too; else None.
    split = None

    def __init__(self, pix, face, front, position, normal, bary=None, depth=None, lazy=None,
                 weights=None, lazy_weights=None):
        self.pix, self.face, self.front = pix, face, front
        self.position, self.normal = position, normal
        self._bary, self._depth, self._lazy = bary, depth, lazy
        self._weights, self._lazy_weights = weights, lazy_weights
        _readonly(*(a for a in (pix, face, front, position, normal, weights) if a is not None))

    @property
    def weights(self) -> np.ndarray | None:
        if self._weights is None and self._lazy_weights is not None:
            self._weights, self._lazy_weights = self._lazy_weights(), None
            _readonly(self._weights)
        return self._weights

    def _fill(self):
        if self._bary is None:
            self._bary, self._depth = self._lazy()
            _readonly(self._bary, self._depth)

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
    """a[idx] along the first axis. ``np.take`` is ~4x faster than fancy indexing for row
    gathers of 2-D and 3-D arrays (measured here: 0.6 vs 2.8 ms for 190k rows of (V, 3))."""
    return np.take(a, idx, axis=0)


def blocks(n: int, size: int = BLOCK):
    """Slices covering range(n) in blocks of ``size``: per-pixel stages work block by block so
    their temporaries stay in cache (a Python loop over blocks, never over pixels)."""
    return [slice(a, min(a + size, n)) for a in range(0, n, size)]


def _interpolate_sites(b: np.ndarray, values: np.ndarray, f: np.ndarray) -> np.ndarray:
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


def _interpolate(raster: RasterOut, vert, proj, size, fns, dtype=np.float64,
                 split=None, weights=True) -> GBuffer:
    """Stage "interpolate": the G-buffer of the visible fragments (see GBuffer).

    Two paths, same result (tests check it): ``_interpolate_fast`` (component-major, in the
    shading precision), and the readable ``_interpolate_per_pixel`` — used when
    ``perspective_barycentrics`` is substituted, so that the student's function decides every
    pixel, and by the fast path for what shading does not need (barycentrics, depth)."""
    pix = np.flatnonzero(raster.winner >= 0 if raster.visible is None else raster.visible)
    custom = fns["perspective_barycentrics"] is not stages.DEFAULTS["perspective_barycentrics"]
    if custom:
        return _interpolate_per_pixel(raster, vert, proj, size, fns, pix)
    return _interpolate_fast(raster, vert, proj, size, fns, pix, dtype, split, weights)


def _interpolate_per_pixel(raster: RasterOut, vert, proj, size, fns, pix) -> GBuffer:
    """Readable: for each visible pixel, the screen barycentrics lam from the triangle's edge
    functions, then b = perspective_barycentrics(lam, 1/w), then attributes = sum b_k a_k.
    Block by block, so memory stays bounded whatever the triangle count."""
    width, height = size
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
        b = np.asarray(fns["perspective_barycentrics"](lam, inv_w), dtype=np.float64)
        if b.shape != lam.shape:
            raise stages.StageError("perspective_barycentrics",
                                    f"returned shape {b.shape}, expected {lam.shape}")
        if mat is not None:
            b = np.einsum("nk,nkj->nj", b, mat)
        bary[sl] = b
        position[sl] = interpolate3(b, vert.world, f)
        normal[sl] = normalize(interpolate3(b, vert.normal, f))
    front = ~raster.flags["back"][face]
    return GBuffer(pix, face, front, position, normal, bary, depth)


def interpolation_inputs(vert, proj, dtype) -> dict:
    """What the fast interpolation reads per vertex, component-major, in ``dtype``, each (V,):
    window x, y of the vertex minus 0.5 (so that subtracting a pixel's column and GL row gives
    its offset from the pixel centre, in pixels), 1/w, world position P0..P2 and normal N0..N2
    (the last six kept while they are a static mesh's: the same read-only arrays)."""
    return {"wx": (proj.window[:, 0] - 0.5).astype(dtype),
            "wy": (proj.window[:, 1] - 0.5).astype(dtype),
            "inv_w": proj.inv_w.astype(dtype), **_surface_inputs(vert.world, vert.normal, dtype)}


#: (weak references to world and normal, {dtype: their component-major copies}) of the last
#: frame's mesh (one tuple, replaced whole: threads see one or the other; dropped with the
#: mesh's arrays).
_LAST_SURFACE = (None, None, {})


def _surface_inputs(world, normal, dtype) -> dict:
    """P0..P2, N0..N2 of ``interpolation_inputs``: reused while ``world`` and ``normal`` are
    the same read-only arrays (a static mesh's, frame after frame), in either precision."""
    global _LAST_SURFACE
    static = not (world.flags.writeable or normal.flags.writeable)
    last = _LAST_SURFACE
    same = (static and last[0] is not None and last[0]() is world
            and last[1]() is normal)
    out = last[2].get(np.dtype(dtype)) if same else None
    if out is None:
        out = {**{f"P{c}": np.ascontiguousarray(world[:, c], dtype=dtype) for c in range(3)},
               **{f"N{c}": np.ascontiguousarray(normal[:, c], dtype=dtype) for c in range(3)}}
        if static:
            _readonly(*out.values())
            refs = last[:2] if same else (weakref.ref(world, _forget_surface),
                                          weakref.ref(normal, _forget_surface))
            _LAST_SURFACE = refs + ({**(last[2] if same else {}), np.dtype(dtype): out},)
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
        fk = list(_face_vertices(vert, face[sl]))   # vertex k of each pixel's face, (B,)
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
    (``visible`` (H*W,) bool: ``RasterOut.visible``): from the number of visible pixels per
    row (an int64 division per pixel costs more). int32: these are (P,) arrays at the frame's
    peak."""
    width, height = size
    per_row = np.count_nonzero(visible.reshape(height, width), axis=1)
    return np.repeat(np.arange(height, dtype=np.int32), per_row)


def _interpolate_fast(raster: RasterOut, vert, proj, size, fns, pix, dtype, split=None,
                      weights=True) -> GBuffer:
    """Fast per-pixel interpolation of position and normal, component-major, in ``dtype``.

    The same mathematics as ``_interpolate_per_pixel``, arranged for speed
    (``interpolate_pixels``):
    - every array is one component of one quantity, (B,), never (B, 3): NumPy's inner loops
      then run over the block instead of over three components;
    - vertex positions are taken relative to the pixel centre, so the edge functions are small
      numbers (no cancellation in float32): with d_k = vertex_k - pixel,
      lam_0 ~ d_1 x d_2, lam_1 ~ d_2 x d_0, lam_2 ~ d_0 x d_1 (2-D cross products; the common
      factor, the triangle's area, cancels in b = q / sum q, q_k = lam_k / w_k — sign included);
    - barycentrics and depth are not needed for shading: they are computed (float64, by the
      readable path) only if someone reads them.
    Pixels of clipped faces (sub-triangles) go through the readable path.

    ``weights``: keep the barycentrics computed on the way (Gouraud's interpolation uses them);
    else they are computed again only if read (``GBuffer.weights``): storing them costs
    ~0.5 ms per 512x512 frame with two processes, for nothing in the other modes.

    ``split`` (``pipeline.parallel``), used only when no pixel is of a clipped face:
    ``split.start(attrs, pix, face, top_row, weights)`` hands the pixels from some m on to
    another process and returns m; this process interpolates the first m; then
    ``split.finish(position, normal, weights)`` fills the columns from m on (weights None:
    not wanted).
    """
    face = raster.winner.take(pix) >> SUB_SHIFT     # draw key -> face (MAX_SUB is 2^SUB_SHIFT)
    position, normal, w = _fast_arrays(raster, vert, proj, size, fns, pix, face, dtype, True,
                                       weights, split)

    def bary_depth():
        g = _interpolate_per_pixel(raster, vert, proj, size, fns, pix)
        return g.bary, g.depth

    def lazy_weights():     # (the same numbers as computed with position and normal)
        return _fast_arrays(raster, vert, proj, size, fns, pix, face, dtype, False, True)[2].T

    g = GBuffer(pix, face, ~raster.flags["back"].take(face), position.T, normal.T,
                lazy=bary_depth, weights=None if w is None else w.T,
                lazy_weights=None if w is not None else lazy_weights)
    g.split = None if split is None else split.held
    return g


def _fast_arrays(raster, vert, proj, size, fns, pix, face, dtype, surface, weights, split=None):
    """(position, normal, weights) (3, P) in ``dtype`` of ``_interpolate_fast``, the first
    two only when ``surface``, the last only when ``weights`` (else None)."""
    n = len(pix)

    def new_arrays():
        return (np.empty((3, n), dtype) if surface else None,
                np.empty((3, n), dtype) if surface else None,
                np.empty((3, n), dtype) if weights else None)

    # (Gathered only when some face is clipped: 0.2 ms per 512x512 frame otherwise.)
    clipped_px = raster.flags["clipped"].take(face) if raster.flags["clipped"].any() else None
    top_row = pixel_rows(raster.winner >= 0 if raster.visible is None else raster.visible,
                         size)
    attrs = interpolation_inputs(vert, proj, dtype)
    if clipped_px is None or not clipped_px.any():
        m = n if split is None else split.start(attrs, pix, face, top_row, weights)
        # (the worker's shared arrays, when it writes its columns straight into them)
        wanted = (split is not None and split.outputs(n, dtype, weights)) or new_arrays()
        try:
            interpolate_pixels(vert, attrs, pix[:m], face[:m], top_row[:m], size,
                               *(None if a is None else a[:, :m] for a in wanted))
        finally:
            if split is not None:
                split.finish(*wanted)
    else:
        wanted = new_arrays()
        simple = np.flatnonzero(~clipped_px)
        out = [None if a is None else np.empty((3, len(simple)), dtype) for a in wanted]
        interpolate_pixels(vert, attrs, pix.take(simple), face.take(simple),
                           top_row.take(simple), size, *out)
        for a, o in zip(wanted, out):
            if a is not None:
                a[:, simple] = o
        # the clipped faces' pixels: readable path, then copied in
        other = np.flatnonzero(clipped_px)
        g = _interpolate_per_pixel(raster, vert, proj, size, fns, pix[other])
        for a, v in zip(wanted, (g.position, g.normal, g.bary)):
            if a is not None:
                a[:, other] = v.T
    return wanted


# ---------------------------------------------------------------------------------------------
def _distinct(ids: np.ndarray, n: int):
    """``np.unique(ids, return_inverse=True)`` for small non-negative integers (< n), without
    sorting: mark the values present, number them by a cumulative sum. O(n + len(ids)) — at
    512x512 the sort made Gouraud's site set cost ~40 ms. Returns (sorted distinct values,
    index of each element's value among them, shaped like ``ids``)."""
    present = np.zeros(n, dtype=bool)
    present[ids.reshape(-1)] = True
    slot = np.cumsum(present) - 1
    return np.flatnonzero(present), slot.take(ids)


def _camera_forward(camera: Camera):
    d = np.subtract(camera.target, camera.eye)
    return d / np.linalg.norm(d)


def _view_forward(camera: Camera, local_viewer: bool):
    """``shade.light_factors``' ``forward``: v = -view direction everywhere for an
    orthographic camera (it has no eye point) — except with a local viewer (VTK's shader
    keeps v = normalize(camera position - P)); else None (v towards the eye)."""
    if camera.projection == "orthographic" and not local_viewer:
        return _camera_forward(camera)
    return None


@dataclass
class SiteGroup:
    """Where one mesh's visible pixels are lit ("sites"), and how sites map back to pixels.

    - ``sel`` (S,) int64 indices into the G-buffer of this mesh's visible pixels, or slice(None)
      when this mesh is the only one on screen (then the site arrays are views, not copies).
    - ``kind``: "pixel" (phong; vtk flat), "face" (flat: one site per visible face and side),
      "vertex" (gouraud: one site per vertex of a visible face).
    - ``P``, ``n`` (K, 3) world-space site positions and unit normals; ``v`` (K, 3) unit view
      vectors, computed on demand from ``eye`` / ``forward`` (not stored: one fewer (K, 3)).
    - ``index``: None (pixel), (S,) site of each pixel (face), or (S, 3) sites of its face's
      vertices (vertex); ``bary`` (S, 3) the pixel's barycentrics (vertex kind).
    - ``flip`` (S,) bool: back-facing pixels lit with -n (two-sided lighting, vertex kind).
    - ``front``, ``back``: ``shade.light_factors`` for n and -n (None when stage overrides are
      used; then ``combine`` evaluates the substituted functions instead).
    """

    sel: np.ndarray
    kind: str
    P: np.ndarray
    n: np.ndarray
    eye: tuple
    forward: np.ndarray | None
    index: np.ndarray | None = None
    bary: np.ndarray | None = None
    flip: np.ndarray | None = None
    front: list | None = None
    back: list | None = None
    #: (``parallel.ShadeSpec``, the shading stage's terms with "composed", combine's notes):
    #: computed with the light factors by both processes (one mesh, phong), for ``_combine``
    #: to take while the material is that one; else None.
    shaded: tuple | None = None

    def view(self, P=None) -> np.ndarray:
        """v for the sites (or for positions ``P``, a block of them)."""
        return shade.view_vector(self.P if P is None else P, self.eye, self.forward)

    @property
    def v(self) -> np.ndarray:
        return self.view()


def _lighting(mode, g: GBuffer, vert, lights, camera, spec_model, two_sided, dtype,
              flat_per_pixel, custom, local_viewer, split=False, shading=None):
    """Stage 6a: choose the shading sites for the mode and compute the per-light geometric
    factors there (everything that does not depend on the material). ``split``: when the
    sites are all the visible pixels and a worker process holds some of them
    (``GBuffer.split``), it computes the factors there (``parallel.light_factors``) — and,
    given ``shading`` = (material, I_a) of a one-mesh scene, both processes compute the
    shading stage's terms and colours at their pixels too (``SiteGroup.shaded``)."""
    if mode in ("minimal", "zbuffer"):
        return []
    forward = _view_forward(camera, local_viewer)
    groups = []
    n_meshes = len(vert.face_offsets) - 1
    mesh_of_pixel = vert.mesh_of(g.face) if n_meshes > 1 else None
    ids = ([0] if len(g.pix) else []) if n_meshes == 1 else np.flatnonzero(
        np.bincount(mesh_of_pixel, minlength=n_meshes))     # the meshes on screen (no sort)
    for m_id in ids:
        # One mesh on screen (the common case): a slice, so the site arrays are views.
        sel = slice(None) if len(ids) == 1 else np.flatnonzero(mesh_of_pixel == m_id)
        count = len(g.pix) if len(ids) == 1 else len(sel)
        flip = (~g.front[sel]) if two_sided else np.zeros(count, dtype=bool)
        if mode == "phong" or (mode == "flat" and flat_per_pixel):
            P = g.position[sel]
            if mode == "phong":
                n = g.normal[sel]
            else:   # VTK's flat: the face normal at every pixel, computed once per visible face
                faces, inv = _distinct(g.face[sel], len(vert.faces))
                fn = np.ascontiguousarray(vert.face_normals(faces).T, dtype=g.normal.dtype)
                n = np.stack([fn[c].take(inv) for c in range(3)]).T
            if flip.any():   # flip component-major: (3, N) rows times the sign
                n = (np.ascontiguousarray(n.T) * np.where(flip, -1.0, 1.0).astype(n.dtype)).T
            grp = SiteGroup(sel, "pixel", P, n, camera.eye, forward)
        elif mode == "flat":
            # One colour per face: light each visible face (and side) once, at its centroid.
            uniq, inv = _distinct(g.face[sel] * 2 + flip, 2 * len(vert.faces))
            faces, back = uniq // 2, (uniq % 2).astype(bool)
            P = vert.world[vert.faces[faces]].mean(axis=1)
            n = vert.face_normals(faces) * np.where(back, -1.0, 1.0)[:, None]
            grp = SiteGroup(sel, "face", P, n, camera.eye, forward, index=inv)
        else:  # gouraud: light the vertices of the visible faces only
            fv = _face_vertices(vert, g.face[sel])          # (3, S) vertex ids
            uv, inv = _distinct(fv, len(vert.world))
            P = vert.world[uv]
            w = g.bary if g.weights is None else g.weights
            grp = SiteGroup(sel, "vertex", P, vert.normal[uv], camera.eye, forward,
                            index=inv.T, bary=np.asarray(w[sel], dtype=dtype), flip=flip)
        # (The worker holds the G-buffer's positions and normals: phong's sites and normals,
        # not VTK flat's face normals.)
        if not custom and split and g.split is not None and mode == "phong" and \
                isinstance(sel, slice):
            grp.front, grp.shaded = parallel.light_factors(
                g.split, grp.P, grp.n, flip, camera.eye, forward, lights, spec_model, dtype,
                None if shading is None else parallel.ShadeSpec(*shading, np.dtype(dtype).str))
        elif not custom:
            grp.front = shade.light_factors(grp.P, grp.n, camera.eye, forward, lights,
                                            spec_model, dtype)
            if grp.kind == "vertex" and flip.any():
                grp.back = shade.light_factors(grp.P, -grp.n, camera.eye, forward, lights,
                                               spec_model, dtype)
        groups.append(grp)
    return groups


def _combine(mode, groups, g: GBuffer, vert, lights, materials, Ia, fns, specular_fn, dtype,
             unlit):
    """Stage 6b: apply each mesh's material at its sites and bring the terms to the pixels.
    Returns (terms, notes): terms "ambient" (P, 3), "diffuse"/"specular" lists per light of
    (P, 3) or None (not computed = exactly 0), and "unlit" (P, 3) for the unlit modes."""
    notes: list[str] = []
    npix = len(g.pix)
    terms = {"ambient": None, "diffuse": [None] * len(lights), "specular": [None] * len(lights)}
    if mode in ("minimal", "zbuffer"):
        notes.append(f"{mode}: unlit, no lighting computed (colour = "
                     f"{'one colour per face' if unlit == 'face' else 'material colour'})")
        base = (output.face_palette(g.face) if unlit == "face" else
                np.array([m.color for m in materials])[vert.mesh_of(g.face)])
        terms["unlit"] = base.astype(dtype)
        terms["ambient"] = np.zeros((npix, 3), dtype=dtype)
        return terms, notes
    if not lights:
        notes.append("no lights: only the ambient term")
    pre = groups[0].shaded if len(groups) == 1 and len(materials) == 1 else None
    if pre is not None and pre[0] == parallel.ShadeSpec(materials[0], tuple(Ia),
                                                        np.dtype(dtype).str):
        # Both processes computed them with the light factors, for this material: joined.
        return dict(pre[1]), list(dict.fromkeys(
            notes + pre[2] + ["terms and colours computed with the light factors, each "
                              "process at its pixels (2 processes)"]))
    # (allocated only here: 0.2 ms per 512x512 frame that the joined terms do not need)
    terms["ambient"] = np.zeros((npix, 3), dtype=dtype)
    for grp in groups:
        mat = materials[int(vert.mesh_of(g.face[grp.sel][0]))]

        def at_sites(factors, normal):
            if factors is None:  # substituted stages: evaluate them as written
                return shade.shade_points(grp.P, normal, grp.v, lights, mat, Ia, fns, dtype,
                                          specular_fn, notes)
            return shade.combine(factors, mat, Ia, len(grp.P), dtype, notes)

        front = at_sites(grp.front, grp.n)
        back = None
        if grp.kind == "vertex" and grp.flip.any():
            back = at_sites(grp.back, -grp.n)

        def to_pixels(t_front, t_back):
            if grp.kind == "pixel":
                return t_front
            if grp.kind == "face":
                if isinstance(t_front, shade.ScaledColor):
                    return shade.ScaledColor(t_front.scale.take(grp.index), t_front.rgb)
                return t_front[grp.index]
            if isinstance(t_front, shade.ScaledColor):   # interpolate the scalar field only
                s = _interpolate_sites(grp.bary, t_front.scale, grp.index)
                if t_back is not None:
                    f = grp.flip
                    s[f] = _interpolate_sites(grp.bary[f], t_back.scale, grp.index[f])
                return shade.ScaledColor(s, t_front.rgb)
            val = interpolate3(grp.bary, t_front, grp.index)
            if t_back is not None:
                f = grp.flip
                val[f] = interpolate3(grp.bary[f], t_back, grp.index[f])
            return val

        amb = np.asarray(front["ambient"])
        whole = isinstance(grp.sel, slice)       # this group is every visible pixel
        if amb.strides[0] == 0 and (back is None or np.asarray(back["ambient"]).strides[0] == 0
                                    and np.array_equal(back["ambient"][0], amb[0])):
            # one constant: interpolating it changes nothing; for every pixel, a read-only
            # broadcast view (filling a (P, 3) array cost ~0.9 ms at 512x512)
            if whole:
                terms["ambient"] = np.broadcast_to(amb[0].astype(dtype), (npix, 3))
            else:
                terms["ambient"][grp.sel] = amb[0]
        else:
            terms["ambient"][grp.sel] = to_pixels(amb, None if back is None else back["ambient"])
        for key in ("diffuse", "specular"):
            for i, t in enumerate(front[key]):
                if t is None:
                    continue
                val = to_pixels(t, None if back is None else back[key][i])
                if whole:
                    terms[key][i] = val
                    continue
                if terms[key][i] is None:
                    terms[key][i] = np.zeros((npix, 3), dtype=dtype)
                terms[key][i][grp.sel] = val
        if grp.kind != "pixel":
            notes.append(f"{mode}: lit {len(grp.P)} {grp.kind}s for {len(grp.bary if grp.kind == 'vertex' else grp.index)} pixels")
    return terms, list(dict.fromkeys(notes))


# ---------------------------------------------------------------------------------------------
def _check_size(size):
    try:
        width, height = (int(s) for s in size)
    except Exception:
        raise ValueError(f"size must be (width, height), got {size!r}") from None
    if tuple(size) != (width, height) or width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive integers, got {size!r}")
    if width > MAX_IMAGE_SIDE or height > MAX_IMAGE_SIDE:
        raise ValueError(f"image size {width}x{height} exceeds the limit of {MAX_IMAGE_SIDE} "
                         f"pixels per side")
    return width, height


def render(scene: Scene, camera: Camera, mode: str = "phong", size=(256, 256), *,
           specular: str | None = None, conventions: str = "textbook", tie_rule: str | None = None,
           cull_backfaces: bool = False, two_sided: bool | None = None,
           precision: str = "float64", unlit: str = "material", overrides: dict | None = None,
           cache: bool = True, processes: int = 1) -> Frame:
    """Render ``scene`` through ``camera``; returns a Frame holding every buffer.

    - ``mode``: ``minimal`` (no z test, last drawn wins, unlit) | ``zbuffer`` (nearest wins,
      unlit) | ``flat`` (one colour per face) | ``gouraud`` (lit per vertex, interpolated) |
      ``phong`` (normal and position interpolated, lit per pixel).
    - ``size``: (width, height) in pixels, each in 1..MAX_IMAGE_SIDE.
    - ``specular``: ``blinn`` (n·h, the lecture's combined model; textbook default) | ``phong``
      (v·r; the default with ``conventions="vtk"``, the only model VTK's shader has).
    - ``conventions``: ``textbook`` (default) | ``vtk``: what VTK/PyVista does, for like-for-like
      comparison with ``explorer.reference`` — Phong specular with VTK's max(1e-5, v·r) floor,
      two-sided lighting, flat = face normal lit per pixel, bottom-left tie rule, GL_LEQUAL
      depth test (later wins equal depth), a local viewer even for orthographic cameras.
    - ``tie_rule``: ``top-left`` (Direct3D; textbook default) | ``bottom-left`` (OpenGL/Mesa; vtk
      default): which triangle owns a pixel centre exactly on a shared edge.
    - ``cull_backfaces``: drop clockwise (on screen) triangles before rasterization.
    - ``two_sided``: light back faces with the flipped normal (default: False textbook, True vtk).
    - ``precision``: ``float64`` | ``float32`` shading arithmetic (rasterization is always exact
      integer arithmetic; depth and barycentrics float64).
    - ``unlit``: colour of the unlit modes: ``material`` or ``face`` (a distinct colour per face,
      which makes the draw order visible in the minimal pipeline).
    - ``overrides``: {stage name: function} substitutes pipeline stages (see ``pipeline.stages``).
    - ``cache``: reuse the outputs of stages whose inputs did not change since the last render of
      this scene (default True); False computes everything afresh and stores nothing.
    - ``processes``: 1 (default) renders in this process; 2 splits rasterize + depth (by faces)
      and interpolate (by pixels) with a worker process (``pipeline.parallel``: the same
      buffers), for scenes of at least ``parallel.MIN_FACES`` faces without substituted raster
      or interpolation stages — otherwise in this process.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if specular is None:
        specular = "phong" if conventions == "vtk" else "blinn"
    if specular not in shade.SPECULAR_MODELS:
        raise ValueError(f"specular must be one of {tuple(shade.SPECULAR_MODELS)}, "
                         f"got {specular!r}")
    if conventions not in CONVENTIONS:
        raise ValueError(f"conventions must be one of {CONVENTIONS}, got {conventions!r}")
    vtk = conventions == "vtk"
    tie_rule = tie_rule or ("bottom-left" if vtk else "top-left")
    if tie_rule not in TIE_RULES:
        raise ValueError(f"tie_rule must be one of {TIE_RULES}, got {tie_rule!r}")
    if precision not in ("float64", "float32"):
        raise ValueError(f"precision must be 'float64' or 'float32', got {precision!r}")
    if processes not in (1, 2) or isinstance(processes, bool):
        raise ValueError(f"processes must be 1 or 2, got {processes!r}")
    if unlit not in ("material", "face"):
        raise ValueError(f"unlit must be 'material' or 'face', got {unlit!r}")
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a Scene, got {type(scene).__name__}")
    if not isinstance(camera, Camera):
        raise ValueError(f"camera must be a Camera, got {type(camera).__name__}")
    size = _check_size(size)
    scene.validate()
    two_sided = vtk if two_sided is None else bool(two_sided)
    dtype = np.float32 if precision == "float32" else np.float64
    fns = stages.resolve(overrides)
    user_raster = sorted(k for k in stages.RASTER_STAGES if k in (overrides or {}))
    if fns["owns_edge"] is None:
        fns["owns_edge"] = partial(owns_edge, rule=tie_rule)
    if vtk and "specular_phong" not in (overrides or {}):
        fns["specular_phong"] = shade.specular_vtk  # VTK's max(1e-5, v·r) floor
    if vtk and "depth_test" not in (overrides or {}):
        fns["depth_test"] = depth_test_lequal      # VTK: GL_LEQUAL, later wins equal depth
    specular_fn = shade.SPECULAR_MODELS[specular]

    store = _scene_cache(scene) if cache else StageCache()
    width, height = size
    meshes = list(scene.meshes)
    geo_key = (tuple((m, m.version) for m in meshes), camera, size)

    aspect = width / height
    z_test = mode != "minimal"
    raster_key = geo_key + (tie_rule, z_test, cull_backfaces, vtk,
                            tuple((k, fns[k]) for k in user_raster))
    # Two processes, one mesh without a model transform: the worker is sent its faces now, and
    # projects the vertices itself while this process does (``parallel.start_draw``).
    early = None
    if (processes == 2 and len(meshes) == 1 and not user_raster
            and len(meshes[0].faces) >= parallel.MIN_FACES
            and np.array_equal(meshes[0].transform, np.eye(4))
            and not store.has("rasterize", raster_key)):
        early = parallel.start_draw(meshes[0], camera.projection_matrix(aspect) @
                                    camera.view_matrix(), size, tie_rule, z_test,
                                    cull_backfaces, vtk)
    try:
        records: list[StageRecord] = []
        vert = store.run("vertex", geo_key, lambda: run_vertex(
            meshes, camera.view_matrix(), camera.projection_matrix(aspect)), records,
            lambda v: {"vertices": len(v.world), "faces": len(v.faces)})
        clip_out = store.run("clip", geo_key, lambda: run_clip(vert.clip, vert.faces), records,
                             lambda c: {"kept": len(c.simple),
                                        "clipped": int(np.count_nonzero(c.clipped)),
                                        "offscreen": int(np.count_nonzero(c.offscreen)),
                                        "sub_triangles": len(c.sub_parent)})
        proj = store.run("project", geo_key, lambda: run_project(vert.clip, size), records,
                         lambda p: {"vertices": len(p.X)})

        lights = tuple(scene.lights)
        materials = tuple(m.material for m in meshes)
        custom = any(k in (overrides or {}) for k in stages.SHADING_STAGES)
        spec_model = "vtk" if (vtk and specular == "phong") else specular
        flat_per_pixel = vtk
        light_key = (raster_key, mode, spec_model, two_sided, precision, flat_per_pixel, lights,
                     tuple(fns[k] for k in stages.SHADING_STAGES))
        # (one mesh, phong, two processes: each shades its pixels with the light factors)
        shading = (materials[0], tuple(scene.ambient)) if len(meshes) == 1 else None
        n_before = len(records)
        custom_bary = fns["perspective_barycentrics"] is not stages.DEFAULTS[
            "perspective_barycentrics"]
        split = processes == 2 and len(vert.faces) >= parallel.MIN_FACES
        # ... and the worker lights and shades its pixels in its interpolation's request
        plan = None
        if split and mode == "phong" and not custom and not custom_bary and \
                shading is not None and not store.has("lighting", light_key):
            forward = _view_forward(camera, vtk)
            plan = parallel.LightPlan(
                tuple(camera.eye), None if forward is None else tuple(float(f) for f in forward),
                lights, spec_model, np.dtype(dtype).str,
                parallel.ShadeSpec(*shading, np.dtype(dtype).str), two_sided)
        raster = store.run("rasterize", raster_key, lambda: parallel.rasterize(
            vert, clip_out, proj, size, tie_rule, z_test, cull_backfaces, vtk,
            prefetch=None if custom_bary else dtype, weights=mode == "gouraud", early=early,
            light=plan)
            if split and not user_raster else _rasterize_and_resolve(
            vert, clip_out, proj, size, tie_rule, z_test, cull_backfaces, fns, bool(user_raster),
            later_wins_ties=vtk),
            records, lambda r: {k: r.counts[k] for k in ("rasterized", "fragments", "culled",
                                                          "degenerate", "no_pixel_centre",
                                                          "hidden_z_rejected", "chunks",
                                                          "readable_path")})
        rec = records[n_before]
        depth_counts = {"covered_pixels": raster.counts["covered_pixels"],
                        "test": "nearest wins" if z_test else "none: last drawn wins"}
        if rec.skipped is None:  # rasterize and depth ran interleaved: split the time
            rec.ms = raster.ms["rasterize"]
            hidden = raster.counts["hidden_z_rejected"]
            if hidden:
                rec.notes = [f"hierarchical z: {hidden} back faces not rasterized, each behind "
                             f"the depth already in its screen tiles (coverage counts their "
                             f"fragments when read)"]
            if raster.counts.get("processes") == 2:
                rec.notes.append(f"faces split between 2 processes: the worker drew "
                                 f"{raster.counts['worker_faces']} of the unclipped faces "
                                 f"({raster.counts['worker_ms']:.1f} ms there); waiting for it "
                                 f"and merging took {raster.counts['join_ms']:.1f} ms here"
                                 if "worker_ms" in raster.counts else
                                 "faces split between 2 processes: the worker failed, its share "
                                 "was drawn here")
            records.append(StageRecord("depth", raster.ms["depth"], depth_counts, None))
        else:
            records.append(StageRecord("depth", 0.0, depth_counts, rec.skipped))

        g = store.run("interpolate", raster_key + (precision,),
                      lambda: _interpolate(raster, vert, proj, size, fns, dtype,
                                           parallel.Split(vert, size, raster) if split else None,
                                           weights=mode == "gouraud"),
                      records,
                      lambda g: {"visible_pixels": len(g.pix)})
        if split and records[-1].skipped is None and not custom_bary and g.split is not None:
            records[-1].notes = ["visible pixels split between 2 processes"]


        groups = store.run("lighting", light_key, lambda: _lighting(
            mode, g, vert, lights, camera, spec_model, two_sided, dtype, flat_per_pixel, custom,
            vtk, split, shading),
            records, lambda gr: {"sites": sum(len(x.P) for x in gr), "lights": len(lights)})
        parallel.settle()       # (the worker's lighting, if this stage did not take it)
        if mode in ("minimal", "zbuffer"):
            records[-1].skipped = f"{mode} mode is unlit"
        elif custom:
            records[-1].notes = ["substituted shading stages: all terms evaluated in 'shade'"]
        state = (lights, materials, tuple(scene.ambient))
        shade_key = (light_key, materials, tuple(scene.ambient), unlit)
        terms, notes = store.run("shade", shade_key, lambda: _combine(
            mode, groups, g, vert, lights, materials, tuple(scene.ambient), fns, specular_fn,
            dtype, unlit), records, lambda tn: {"pixels": len(g.pix), "lights": len(lights)})
        records[-1].notes = list(notes)

        t0 = time.perf_counter()
        frame = Frame._build(size, scene, camera, mode, g, raster, vert, proj, clip_out, terms,
                             state, dict(mode=mode, specular=specular, conventions=conventions,
                                         tie_rule=tie_rule, cull_backfaces=cull_backfaces,
                                         two_sided=two_sided, precision=precision, unlit=unlit,
                                         flat_per_pixel=flat_per_pixel, local_viewer=vtk),
                             fns, specular_fn, records)
        records.append(StageRecord("output", (time.perf_counter() - t0) * 1e3,
                                   {"pixels": width * height}, None))
        return frame
    finally:
        parallel.release(early)     # (not taken by the rasterize stage: let it go)
        parallel.settle()           # (an error on the way: the worker's answer taken)
