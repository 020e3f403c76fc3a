"""The fast z-buffer: packed keys resolved by ``ufunc.at``, and hierarchical z.

Stands for ``pipeline.depth.resolve_in_order`` with the default depth tests (``depth_test_less``,
or ``depth_test_lequal`` with ``later_wins_ties``): the same winner at every pixel.

One packed int64 key per fragment — depth quantised to the high bits, draw key in the low bits —
and ``np.minimum.at`` resolves depth test and winner in one pass (``np.maximum.at`` on the draw
key alone for the minimal pipeline). ``ufunc.at`` has defined semantics for repeated indices,
unlike fancy assignment. The depth is quantised only to order fragments (>= 40 bits, ~1e-12); the
Frame's depth is recomputed in float64 for the winner. Because the smallest key wins whatever the
order fragments arrive in, triangles may be drawn in any order — which is what lets
``pipeline.fast.raster`` draw back faces last and skip those that cannot win (hierarchical z):
``tile_max`` keeps the largest key of every 4-, 16- and 64-pixel tile, and ``hidden`` rejects a
triangle whose smallest possible key is above all keys of the tiles under its bounding box.
"""
from __future__ import annotations

import numpy as np

EMPTY = np.iinfo(np.int64).max  # "nothing drawn yet" in the z-buffer key buffer


TILE_BITS = 2


TILE = 1 << TILE_BITS            # pixels per side of a hierarchical-z tile (and tiles per


                                 # side of a tile of the next level): a power of 2
LEVELS = 3                       # tiles of 4, 16 and 64 pixels


class DepthBuffer:
    """Accumulates fragments chunk by chunk into per-pixel winners for an image of P pixels.

    ``count``: keep ``coverage``, the fragments per pixel (False: None, and no work — the
    renderer counts them only when someone reads them).

    ``key_bits``: bits of the draw key (parent_face * MAX_SUB + sub) — the rest of the 63 bits hold
    the quantised depth.
    """

    def __init__(self, n_pixels: int, key_bits: int, z_test: bool, later_wins_ties=False,
                 count: bool = True):
        self.z_test = z_test
        self.key_bits = key_bits
        # For GL_LEQUAL the low bits hold (max key - draw key): on equal depth, later is smaller.
        self.flip = (1 << key_bits) - 1 if later_wins_ties else 0
        self.depth_scale = float((1 << (63 - key_bits)) - 1)
        self.best = np.full(n_pixels, EMPTY if z_test else -1, dtype=np.int64)
        self.coverage = np.zeros(n_pixels, dtype=np.int64) if count else None

    def pack(self, z: np.ndarray, draw_key: np.ndarray) -> np.ndarray:
        """``z`` (N,) float64 window depth in [0, 1] and ``draw_key`` (N,) int64 of fragments ->
        the (N,) int64 key that ``add_packed`` resolves: quantised depth in the high bits and
        the (flipped) draw key in the low bits — or the draw key alone without a z test. Pure
        arithmetic on the fragments of one piece."""
        if not self.z_test:
            return draw_key
        zq = (z * self.depth_scale).astype(np.int64)
        zq <<= self.key_bits
        zq |= (draw_key ^ self.flip) if self.flip else draw_key
        return zq

    def add_packed(self, pix: np.ndarray, key: np.ndarray) -> None:
        """Merge fragments — ``pix`` (N,) int64 top-down pixel index, ``key`` (N,) from ``pack``
        — into the buffer: keep the smallest key per pixel (z test) or the largest draw key
        (minimal: last drawn), and count them. Order-independent: pieces may come in any
        order."""
        # ufunc.at with matching dtypes: several times faster than a bincount over the whole
        # image per piece.
        if self.coverage is not None:
            np.add.at(self.coverage, pix, 1)
        if self.z_test:
            np.minimum.at(self.best, pix, key)
        else:
            np.maximum.at(self.best, pix, key)

    def tile_max(self, width: int, height: int) -> list:
        """The coarse levels of a hierarchical z-buffer: for tiles of TILE, TILE^2, ... pixels
        (LEVELS of them), an (rows, columns) int64 array of the largest key in each tile of the
        (top-down) image — EMPTY if any pixel of the tile is still empty. Every pixel of a tile
        holds a key <= its tile's value."""
        levels = []
        img = self.best.reshape(height, width)
        for _ in range(LEVELS):
            h, w = img.shape
            if h % TILE or w % TILE:            # pad with EMPTY to whole tiles
                pad = np.full((-(-h // TILE) * TILE, -(-w // TILE) * TILE), EMPTY, np.int64)
                pad[:h, :w] = img
                img = pad
            # Pairwise maxima of strided views (every TILE-th row, then column): ~3x faster
            # than a max over the axes of a (th, TILE, tw, TILE) reshape.
            rows = img[0::TILE]
            for k in range(1, TILE):
                rows = np.maximum(rows, img[k::TILE])
            img = rows[:, 0::TILE]
            for k in range(1, TILE):
                img = np.maximum(img, rows[:, k::TILE])
            levels.append(img)
        return levels

    def hidden(self, levels: list, zmin: np.ndarray, i0, i1, j0, j1, height: int):
        """(T,) bool: triangles that cannot win any pixel, decided before rasterizing them.

        ``levels`` from ``tile_max``; ``zmin`` (T,) a lower bound of the window depth of every
        fragment a triangle can make; ``i0..j1`` its pixel bounding box (GL rows, clipped to the
        image). A triangle is tested on the finest level where its box lies within 2 x 2 tiles:
        if its quantised zmin is above every key stored in those tiles, each of its fragments
        would fail the depth test (its key, depth bits first, is larger than the pixel's).
        Exact — a rejected triangle changes no pixel — because only strictly larger keys are
        rejected. (Only for the z test; never for the minimal pipeline.)"""
        out = np.zeros(len(zmin), dtype=bool)
        if not self.z_test:
            return out
        zq = np.floor(np.clip(zmin, 0.0, 1.0) * self.depth_scale).astype(np.int64) - 1
        np.maximum(zq, 0, out=zq)
        front_key = zq << self.key_bits       # no fragment of the triangle has a smaller key
        i0, i1 = np.asarray(i0, np.int64), np.asarray(i1, np.int64)   # (int64 gathers are
        r0 = (height - 1) - np.asarray(j1, np.int64)                  # faster; boxes may
        r1 = (height - 1) - np.asarray(j0, np.int64)                  # come as int32)
        todo = np.arange(len(zmin))            # triangles not yet placed on a level
        shift = TILE_BITS
        for tiles in levels:
            # Tile rows and columns of the box corners (tile side 2^shift: shifts, not int64
            # divisions); a box fits this level when it lies within 2 x 2 tiles.
            tr0, tr1, tc0, tc1 = r0 >> shift, r1 >> shift, i0 >> shift, i1 >> shift
            fits = (tr1 - tr0 <= 1) & (tc1 - tc0 <= 1)
            tw = tiles.shape[1]
            flat = tiles.reshape(-1)
            top, bottom = tr0 * tw, tr1 * tw
            m = np.maximum(np.maximum(flat.take(top + tc0, mode="clip"),
                                      flat.take(top + tc1, mode="clip")),
                           np.maximum(flat.take(bottom + tc0, mode="clip"),
                                      flat.take(bottom + tc1, mode="clip")))
            out[todo[fits & (m != EMPTY) & (front_key > m)]] = True
            rest = np.flatnonzero(~fits)      # the larger boxes go on to the coarser level
            if len(rest) == 0:
                break
            todo, r0, r1, i0, i1, front_key = (v.take(rest) for v in
                                               (todo, r0, r1, i0, i1, front_key))
            shift += TILE_BITS
        return out

    def winners(self) -> np.ndarray:
        """(P,) int64 draw key of the visible fragment per pixel, -1 where nothing was drawn."""
        return winner_keys(self.best, self.key_bits, self.z_test, self.flip)


def winner_keys(best: np.ndarray, key_bits: int, z_test: bool, flip: int) -> np.ndarray:
    """``DepthBuffer.winners`` of a buffer's ``best`` array: one new array, decoded in place."""
    if not z_test:
        return best.copy()
    empty = best == EMPTY
    keys = np.bitwise_and(best, np.int64((1 << key_bits) - 1))
    if flip:
        keys ^= flip
    np.putmask(keys, empty, -1)
    return keys
