"""Homework: rasterization — edge functions, the tie rule, perspective-correct barycentrics and
the depth test.

Write the four functions below. The grader plugs them into the pipeline explorer's engine in
place of its own stages (``render(..., overrides={...})``; with a raster stage replaced the
engine uses its readable bounding-box rasterizer, which calls YOUR functions for every candidate
pixel) and compares, per test scene, the coverage (fragments per pixel), the visible face, the
depth buffer, the barycentrics and the final image with the engine's own result.

Conventions:
- Window coordinates are snapped INTEGERS (1/256 pixel units, y UP); pixel (i, j)'s centre is
  at (256 i, 256 j). Triangles reach you in counter-clockwise order, so a point is inside when
  all three edge functions are > 0, or == 0 on an edge the triangle owns (the tie rule).
- Every argument is a NumPy array (any broadcastable shape; int64 for coordinates). Work
  element-wise and vectorised; return arrays of the broadcast shape.
- Your file runs in a sandbox: NumPy and the standard library only (the engine cannot be
  imported), no files outside its working directory, no processes or threads.

Self-check against the visible tests (the hidden ones are graded after the due date):

    explorer grade raster.py --assignment raster --visible-only --out results.json
"""
import numpy as np


def edge_function(ax, ay, bx, by, px, py):
    """Twice the signed area of the triangle (a, b, p): positive when p lies to the LEFT of the
    directed edge a -> b (y up). Exact for integer inputs (use only +, -, *)."""
    raise NotImplementedError("edge_function")


def owns_edge(dx, dy):
    """The top-left tie rule: does a counter-clockwise triangle own its edge of direction
    (dx, dy) = b - a (y up)? Bool array.

    A pixel centre exactly on an edge shared by two triangles must be covered by exactly one of
    them. Classify edges by direction: a LEFT edge goes down (dy < 0); a TOP edge is horizontal
    and goes left (dy == 0 and dx < 0). The triangle owns its left and top edges."""
    raise NotImplementedError("owns_edge")


def perspective_barycentrics(lam, inv_w):
    """Perspective-correct barycentrics from screen-space ones, shape (N, 3).

    ``lam`` (N, 3) float: barycentrics computed in screen space (affine in window x, y);
    ``inv_w`` (N, 3) float: 1 / w_clip of the triangle's three vertices. lam_k / w_k is what
    is affine in screen space; renormalise so each row sums to 1. If a row's sum is 0, return
    (1/3, 1/3, 1/3) for it."""
    raise NotImplementedError("perspective_barycentrics")


def depth_test(z_new, z_old):
    """The z-buffer test (GL_LESS): does a fragment of window depth ``z_new`` replace the one
    stored, ``z_old``? Depths are in [0, 1], 0 at the near plane, and the buffer starts at 1.0.
    Both (N,) float; return (N,) bool."""
    raise NotImplementedError("depth_test")
