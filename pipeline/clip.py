"""Stage 2 — clipping in homogeneous clip space (Sutherland–Hodgman).

Why clip before the perspective divide: a vertex behind the eye has w < 0, and dividing by it
mirrors the vertex through the eye — the triangle would "wrap around" and cover the wrong side of
the screen. Clipping against the near plane (z >= -w) first guarantees w > 0 for every vertex
that reaches the divide.

Planes, as ``d(p) = plane · p >= 0`` inside:
- near  z + w >= 0, far  w - z >= 0 (depth stays in [0, 1]);
- four guard-band planes |x|, |y| <= G w with G = GUARD. They never change which pixels are
  covered (the viewport is |x|, |y| <= w), but they bound window coordinates so the rasterizer's
  integer edge functions stay exact (see rasterize.py).

Triangles entirely outside one of the six VIEW-FRUSTUM planes (|x|, |y|, z <= w) cover no pixel
and are rejected here, before any work ("off-screen"). Triangles entirely inside the clip planes
pass unchanged; only the rest are clipped, in one vectorised pass per plane.

A clipped triangle becomes a convex polygon (at most 3 + 6 vertices), fanned into triangles
(0, j, j+1). Each new vertex carries its barycentric coordinates in the ORIGINAL triangle, so
attributes are always interpolated from the original vertices.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Guard band: clip |x|, |y| to GUARD * w, i.e. window coordinates within ±(GUARD + 1)/2 viewports.
GUARD = 4.0
#: At most this many triangles come out of one clipped triangle (a 9-gon fans into 7).
MAX_SUB = 8

# Rows: plane coefficients (a, b, c, d) with inside ⇔ a x + b y + c z + d w >= 0.
CLIP_PLANES = np.array([
    [0, 0, 1, 1],        # near
    [0, 0, -1, 1],       # far
    [1, 0, 0, GUARD],    # guard left
    [-1, 0, 0, GUARD],   # guard right
    [0, 1, 0, GUARD],    # guard bottom
    [0, -1, 0, GUARD],   # guard top
], dtype=np.float64)
FRUSTUM_PLANES = np.array([
    [1, 0, 0, 1], [-1, 0, 0, 1], [0, 1, 0, 1], [0, -1, 0, 1], [0, 0, 1, 1], [0, 0, -1, 1],
], dtype=np.float64)


@dataclass
class ClipOut:
    """Result of the clip stage.

    - ``simple`` (S,) int64 ids of faces drawn unchanged (all vertices inside every clip plane).
    - ``offscreen`` (F,) bool: face rejected, entirely outside the view frustum.
    - ``clipped`` (F,) bool: face crossed a clip plane and was replaced by sub-triangles.
    - Sub-triangles of clipped faces, C of them, in draw order (by parent face, then ``sub``):
      ``sub_clip`` (C, 3, 4) float64 clip coordinates; ``sub_bary`` (C, 3, 3) float64, row k = the
      barycentric coordinates of sub-vertex k in the parent triangle; ``sub_parent`` (C,) int64;
      ``sub_index`` (C,) int64 in [0, MAX_SUB).
    """

    simple: np.ndarray
    offscreen: np.ndarray
    clipped: np.ndarray
    sub_clip: np.ndarray
    sub_bary: np.ndarray
    sub_parent: np.ndarray
    sub_index: np.ndarray


def _clip_polygons(pos, bary, count, plane):
    """Clip convex polygons against one plane. pos (C, K, 4), bary (C, K, 3), count (C,)."""
    c, k = pos.shape[:2]
    d = np.einsum("ckj,j->ck", pos, plane)            # (C, K) signed distance, >= 0 inside
    # (einsum, not @: no BLAS threads, see vertex.transform)
    out_pos = np.zeros((c, k + 1, 4))
    out_bary = np.zeros((c, k + 1, 3))
    out_n = np.zeros(c, dtype=np.int64)
    rows = np.arange(c)
    for i in range(k):                                # loop over vertex slots, not polygons
        live = i < count
        j = np.where(i + 1 < count, i + 1, 0)         # next vertex, wrapping to 0
        d0, d1 = d[:, i], d[rows, j]
        keep = live & (d0 >= 0)
        out_pos[rows[keep], out_n[keep]] = pos[keep, i]
        out_bary[rows[keep], out_n[keep]] = bary[keep, i]
        out_n += keep
        cross = live & ((d0 >= 0) != (d1 >= 0))
        if cross.any():
            t = (d0[cross] / (d0[cross] - d1[cross]))[:, None]
            r = rows[cross]
            out_pos[r, out_n[cross]] = pos[r, i] + t * (pos[r, j[cross]] - pos[r, i])
            out_bary[r, out_n[cross]] = bary[r, i] + t * (bary[r, j[cross]] - bary[r, i])
            out_n[cross] += 1
    return out_pos, out_bary, out_n


def outcodes(clip: np.ndarray):
    """(frustum_code, clip_code), each (V,) uint8: bit p set when the vertex is outside row p of
    FRUSTUM_PLANES / CLIP_PLANES (plane · (x, y, z, w) < 0).

    The planes are x = ±w, y = ±w, z = ±w and x, y = ±GUARD w, so "outside" is a comparison,
    e.g. x + w < 0 is x < -w. (Exactly the same test: a rounded sum never changes sign, and
    GUARD w is exact, GUARD being a power of 2; tests check it against the plane form.) One
    comparison per plane over contiguous (V,) arrays."""
    x, y, z, w = (np.ascontiguousarray(clip[:, c]) for c in range(4))
    # The common case first: every vertex inside the frustum (|x|, |y|, |z| <= w: the same
    # tests — a float difference is never rounded across 0), hence inside the guard band.
    # Three passes per coordinate instead of twelve comparisons and their shifts.
    if len(clip) and all(np.max(np.abs(c) - w) <= 0 for c in (x, y, z)):
        none = np.zeros(len(clip), dtype=np.uint8)
        return none, none.copy()
    nw, gw = -w, GUARD * w
    ngw = -gw
    codes = []
    for tests in ((x < nw, x > w, y < nw, y > w, z < nw, z > w),          # FRUSTUM_PLANES
                  (z < nw, z > w, x < ngw, x > gw, y < ngw, y > gw)):     # CLIP_PLANES
        code = np.zeros(len(clip), dtype=np.uint8)
        for p, outside in enumerate(tests):
            code |= outside.view(np.uint8) << np.uint8(p)
        codes.append(code)
    return codes[0], codes[1]


def run_clip(clip: np.ndarray, faces: np.ndarray) -> ClipOut:
    """Reject off-screen faces, pass simple faces through, clip the rest.

    ``clip`` (V, 4) float64 clip coordinates; ``faces`` (F, 3) int64.
    """
    nf = len(faces)
    # Outcodes: bit p set when a vertex is outside plane p. A face is entirely outside a plane
    # when the AND of its vertices' codes has that bit; it needs clipping when the OR of its
    # clip-plane codes is non-zero. One byte per vertex, three gathers per face.
    frustum_code, clip_code = outcodes(clip)
    if not (frustum_code.any() or clip_code.any()):     # every vertex inside: nothing to do
        empty = np.zeros(0, dtype=np.int64)
        return ClipOut(np.arange(nf, dtype=np.int64), np.zeros(nf, dtype=bool),
                       np.zeros(nf, dtype=bool), np.zeros((0, 3, 4)), np.zeros((0, 3, 3)),
                       empty, empty)
    f0, f1, f2 = (np.ascontiguousarray(faces[:, k]) for k in range(3))
    offscreen = (frustum_code.take(f0) & frustum_code.take(f1) & frustum_code.take(f2)) != 0
    all_in = (clip_code.take(f0) | clip_code.take(f1) | clip_code.take(f2)) == 0
    simple = np.flatnonzero(all_in & ~offscreen)
    todo = np.flatnonzero(~all_in & ~offscreen)
    clipped = np.zeros(nf, dtype=bool)
    clipped[todo] = True

    if len(todo) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return ClipOut(simple, offscreen, clipped, np.zeros((0, 3, 4)), np.zeros((0, 3, 3)),
                       empty, empty)

    pos = clip[faces[todo]]                                          # (C, 3, 4)
    bary = np.broadcast_to(np.eye(3), (len(todo), 3, 3)).copy()
    count = np.full(len(todo), 3, dtype=np.int64)
    for plane in CLIP_PLANES:
        pos, bary, count = _clip_polygons(pos, bary, count, plane)

    # Fan each polygon (0, j, j+1); polygons left with < 3 vertices vanish.
    sub_clip, sub_bary, sub_parent, sub_index = [], [], [], []
    for j in range(1, pos.shape[1] - 1):
        has = count > j + 1
        if not has.any():
            break
        idx = np.flatnonzero(has)
        sub_clip.append(pos[idx][:, [0, j, j + 1]])
        sub_bary.append(bary[idx][:, [0, j, j + 1]])
        sub_parent.append(todo[idx])
        sub_index.append(np.full(len(idx), j - 1, dtype=np.int64))
    if not sub_clip:
        empty = np.zeros(0, dtype=np.int64)
        return ClipOut(simple, offscreen, clipped, np.zeros((0, 3, 4)), np.zeros((0, 3, 3)),
                       empty, empty)
    sub_clip, sub_bary = np.concatenate(sub_clip), np.concatenate(sub_bary)
    sub_parent, sub_index = np.concatenate(sub_parent), np.concatenate(sub_index)
    order = np.lexsort((sub_index, sub_parent))                     # draw order
    return ClipOut(simple, offscreen, clipped, sub_clip[order], sub_bary[order],
                   sub_parent[order], sub_index[order])
