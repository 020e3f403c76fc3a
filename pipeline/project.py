"""Stage 3 — projection: perspective divide, viewport transform, snapping, triangle set-up.

Window coordinates follow OpenGL: x to the right, y UP from the bottom-left corner of the image,
pixel (i, j) has its centre at (i + 0.5, j + 0.5), depth z_w = (z_ndc + 1) / 2 in [0, 1].
(The Frame's images are top-down; the rasterizer converts rows when it writes pixels.)

Snapping: window x, y are rounded to 1/256 pixel and stored as int64 in "sub-pixel units"
relative to pixel centres: X = round((x_w - 0.5) * 256), so pixel i's centre is X = 256 i.
This is what real GPUs do (Mesa llvmpipe uses exactly these 8 bits); it makes every edge function
an exact integer, so the tie rule - not floating-point luck - decides pixels on an edge.

Triangle set-up computes twice the signed area in snapped units: > 0 counter-clockwise on screen
(front-facing, OpenGL's default), < 0 clockwise (back-facing), 0 degenerate (after snapping).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .clip import MAX_SUB

SUBPIXEL_BITS = 8
SUBPIXEL = 1 << SUBPIXEL_BITS  # 256 sub-pixel units per pixel


@dataclass
class Projected:
    """Per-vertex outputs of the projection stage (V vertices; rows for vertices with w <= 0,
    which only clipped faces use, hold 0).

    - ``window`` (V, 3) float64 window coordinates (x, y in pixels, y up; z depth in [0, 1]),
      a transposed view of (3, V) storage: each coordinate is contiguous, as the rasterizer
      and the interpolation read it (``window.T``).
    - ``X``, ``Y`` (V,) int64 snapped window x, y in 1/256 pixel, relative to pixel centres.
    - ``inv_w``  (V,) float64 1 / w_clip (for perspective-correct interpolation; 1 for an
      orthographic camera).
    Derived on demand (not stored, to keep the working set small): the depth is
    ``window[:, 2]``, the unsnapped x, y come from ``unsnapped``, NDC from ``Frame.vertices``.
    """

    window: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    inv_w: np.ndarray


def unsnapped(window_xy: np.ndarray) -> np.ndarray:
    """Window x or y (pixels) -> unsnapped sub-pixel units relative to pixel centres."""
    return (window_xy - 0.5) * SUBPIXEL


def project_points(clip: np.ndarray, size: tuple[int, int]):
    """Divide and viewport-transform clip coordinates (..., 4) -> (window, X, Y, inv_w, fx, fy).
    Points with w <= 0 give 0 everywhere (they must have been clipped away).

    One coordinate at a time (contiguous when ``clip`` is component-major, as the vertex
    stage's is): NDC n_c = clip_c / w, then window x = (n_x + 1) W/2, y = (n_y + 1) H/2,
    z = (n_z + 1)/2. NDC itself is not kept (``Frame.vertices`` derives it). ``window`` is a
    view of coordinate-major storage (its last axis first)."""
    width, height = size
    w = clip[..., 3]
    ok = w > 0
    if ok.all():            # (the common case: no vertex behind the eye)
        inv_w = np.divide(1.0, w)
    else:
        inv_w = np.divide(1.0, w, out=np.zeros_like(w), where=ok)
    window = np.moveaxis(np.empty((3,) + clip.shape[:-1]), 0, -1)
    for c, half in enumerate((width / 2, height / 2, 0.5)):
        v = clip[..., c] * inv_w
        v += 1
        if c < 2:
            v *= half
        else:
            v /= 2
        window[..., c] = v
        if c == 0:
            fx = unsnapped(v)
        elif c == 1:
            fy = unsnapped(v)
    # A vertex with a tiny w (only clipped faces have such) projects out of int64 range: its
    # snapped value is meaningless and never read, so the overflowing cast may stay silent.
    with np.errstate(invalid="ignore"):
        X = np.rint(fx).astype(np.int64)
        Y = np.rint(fy).astype(np.int64)
    return window, X, Y, inv_w, fx, fy


def run_project(clip: np.ndarray, size: tuple[int, int]) -> Projected:
    """Project all vertices once; simple faces gather from these arrays."""
    window, X, Y, inv_w, _, _ = project_points(clip, size)
    return Projected(window=window, X=X, Y=Y, inv_w=inv_w)


@dataclass
class RasterTriangles:
    """Triangles ready for the rasterizer, T of them, in draw order.

    - ``X``, ``Y`` (T, 3) int64 snapped window coordinates (see module docstring).
    - ``z`` (T, 3) float64 window depth; ``inv_w`` (T, 3) float64 1 / w_clip, or None where
      nobody needs it (the faces drawn by the fast path: interpolation reads the per-vertex
      array).
    (T, 3) arrays may be C-ordered or component-major (see ``component_major``).
    - ``fx``, ``fy`` (T, 3) float64 the UNSNAPPED window x, y in the same sub-pixel units.
      Coverage uses the snapped X, Y (exact ties); depth and barycentrics are interpolated over
      the unsnapped positions, as llvmpipe does, so snapping never shifts an attribute.
    - ``key`` (T,) int64 draw-order key = parent_face * MAX_SUB + sub_index; larger = drawn later.
    - ``area2`` (T,) int64 twice the signed screen area in snapped units (> 0 front-facing).
    - ``bary`` (T, 3, 3) float64 or None: for sub-triangles of clipped faces, row k = barycentric
      coordinates of vertex k in the parent face (None: the triangle IS its face).
    """

    X: np.ndarray
    Y: np.ndarray
    z: np.ndarray
    inv_w: np.ndarray
    key: np.ndarray
    area2: np.ndarray
    fx: np.ndarray
    fy: np.ndarray
    bary: np.ndarray | None = None

    def __len__(self):
        return len(self.key if self.key is not None else self.area2)

    def take(self, idx) -> "RasterTriangles":
        """The triangles ``idx`` (a slice or an index array), keeping each array's layout."""
        return RasterTriangles(*(None if a is None else take_rows(a, idx) for a in (
            self.X, self.Y, self.z, self.inv_w, self.key, self.area2, self.fx, self.fy,
            self.bary)))


def take_rows(a: np.ndarray, idx) -> np.ndarray:
    """a[idx] along the first axis, keeping a component-major layout: a (T, 3) array that is the
    transposed view of (3, T) storage (``component_major``) stays one, so its columns stay
    contiguous. ``np.take`` is ~4x faster than fancy indexing for gathers."""
    if isinstance(idx, slice):
        return a[idx]
    if a.ndim == 2 and not a.flags.c_contiguous and a.T.flags.c_contiguous:
        out = np.empty((a.shape[1], len(idx)), dtype=a.dtype)
        for row, dst in zip(a.T, out):      # mode="clip": lets take write straight into out
            np.take(row, idx, out=dst, mode="clip")
        return out.T
    return np.take(a, idx, axis=0)


def component_major(per_vertex: np.ndarray, faces_cm: np.ndarray) -> np.ndarray:
    """Per-vertex values (V,) gathered for faces (3, T) (any layout, e.g. the transposed view
    of (T, 3) vertex ids) -> (T, 3) view of (3, T) storage: column
    k (vertex k of every triangle) is one contiguous array, which makes every per-triangle
    operation on columns a contiguous, vectorised loop (2-4x faster than strided columns).
    One gather per row: rows of a (3, F) array's column slice are contiguous while the slice
    is not, and a non-contiguous index would be copied first."""
    out = np.empty(np.shape(faces_cm), dtype=per_vertex.dtype)
    for k in range(len(out)):       # mode="clip" lets take write straight into ``out``
        np.take(per_vertex, faces_cm[k], out=out[k], mode="clip")
    return out.T


def min3(A: np.ndarray) -> np.ndarray:
    """Row-wise min of a (T, 3) array (three elementwise minima: a short-axis reduction is ~5x
    slower in NumPy)."""
    return np.minimum(np.minimum(A[:, 0], A[:, 1]), A[:, 2])


def max3(A: np.ndarray) -> np.ndarray:
    """Row-wise max of a (T, 3) array."""
    return np.maximum(np.maximum(A[:, 0], A[:, 1]), A[:, 2])


def signed_area2(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Twice the signed area of triangles (T, 3) in snapped units, exact int64 (for int32
    input, the differences are exact in int32 and the products are taken in int64)."""
    x1, x2 = X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]
    y1, y2 = Y[:, 1] - Y[:, 0], Y[:, 2] - Y[:, 0]
    if x1.dtype != np.int64:
        x1, x2, y1, y2 = (v.astype(np.int64) for v in (x1, x2, y1, y2))
    x1 *= y2
    x2 *= y1
    x1 -= x2
    return x1


def bounding_boxes(tris: RasterTriangles, size: tuple[int, int] | None = None):
    """(i0, i1, j0, j1) (T,) ints (int64, or int32 for int32 coordinates): first and last pixel
    column and row (GL rows, y up) whose centre lies in each triangle's bounding box; clipped
    to the image when ``size`` (width, height) is given (then i0 > i1 or j0 > j1 means no
    centre inside the image)."""
    i0 = -((-min3(tris.X)) >> SUBPIXEL_BITS)      # >> floors, like // 256
    i1 = max3(tris.X) >> SUBPIXEL_BITS
    j0 = -((-min3(tris.Y)) >> SUBPIXEL_BITS)
    j1 = max3(tris.Y) >> SUBPIXEL_BITS
    if size is not None:
        width, height = size
        np.maximum(i0, 0, out=i0)
        np.minimum(i1, width - 1, out=i1)
        np.maximum(j0, 0, out=j0)
        np.minimum(j1, height - 1, out=j1)
    return i0, i1, j0, j1


def setup_triangles(tris: RasterTriangles, size: tuple[int, int], cull_backfaces: bool,
                    boxes: bool = False):
    """Classify triangles: returns (keep, degenerate, culled, outside) boolean masks (T,) and
    ``box`` (T,) int (the coordinates' type), the number of pixel centres in each clipped
    bounding box — and, with ``boxes``, the clipped boxes themselves, (i0, i1, j0, j1) from
    ``bounding_boxes``.

    ``outside``: the bounding box holds no pixel centre of the viewport, so the triangle can cover
    nothing (off-screen, or small enough to fall between pixel centres)."""
    degenerate = tris.area2 == 0
    culled = (tris.area2 < 0) if cull_backfaces else np.zeros(len(tris), dtype=bool)
    # Smallest / largest pixel column and row whose centre can lie inside the bounding box.
    i0, i1, j0, j1 = bounding_boxes(tris, size)
    outside = (i0 > i1) | (j0 > j1)
    keep = ~(degenerate | culled | outside)
    # Pixel centres in the bounding box: an upper bound on the fragments (for chunking).
    box = (np.maximum(i1 - i0 + 1, 0) * np.maximum(j1 - j0 + 1, 0))
    if boxes:
        return keep, degenerate, culled, outside, box, (i0, i1, j0, j1)
    return keep, degenerate, culled, outside, box


# -- gathering the triangles the rasterizer draws ----------------------------------------------
def simple_triangles(vert, proj, window, ids) -> RasterTriangles:
    """RasterTriangles of unclipped faces ``ids`` (a slice or an index array), gathered
    component-major from the per-vertex projection (``window``: (fx, fy, z) per vertex,
    (V,) each, from ``window_cm``)."""
    f = face_vertices(vert, ids)
    X, Y = component_major(proj.X, f), component_major(proj.Y, f)
    fx, fy, z = (component_major(a, f) for a in window)
    key = (ids * MAX_SUB if not isinstance(ids, slice)
           else np.arange(ids.start, ids.stop, dtype=np.int64) * MAX_SUB)
    return RasterTriangles(X, Y, z, None, key, signed_area2(X, Y), fx, fy)


def window_cm(proj):
    """Per-vertex unsnapped x, y (sub-pixel units) and depth, each (V,) contiguous (reading
    the window coordinates' own rows: ``Projected.window`` is a view of (3, V) storage)."""
    wx, wy, z = proj.window.T
    return unsnapped(wx), unsnapped(wy), np.ascontiguousarray(z)


def sub_triangles(clip_out, size) -> RasterTriangles:
    """RasterTriangles of the clipped faces' sub-triangles (``ClipOut``), projected here: their
    vertices are the clipper's new ones, with their barycentrics in the parent face."""
    window, X, Y, inv_w, fx, fy = project_points(clip_out.sub_clip, size)
    key = clip_out.sub_parent * MAX_SUB + clip_out.sub_index
    return RasterTriangles(X, Y, window[..., 2], inv_w, key, signed_area2(X, Y), fx, fy,
                           bary=clip_out.sub_bary)


def face_vertices(vert, ids) -> np.ndarray:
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
