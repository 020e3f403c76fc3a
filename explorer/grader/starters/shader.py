"""Homework: a fragment shader — toon bands plus a rim light.

Write ``fragment(s)``. The grader renders its test scenes with YOUR shader at the shading sites
of each mode — per face (flat), per vertex (Gouraud), per pixel (Phong) — and compares the
result with the same scenes rendered with the specification below.

The specification (all dot products of unit vectors; the same formula in every mode):

    band_i = min(floor(3 max(0, n·l_i)) / 2, 1)          levels 0, 1/2 and 1
    rim    = (1 - max(0, n·v))^2                         0 facing the eye, 1 at the silhouette
    L      = k_a I_a C  +  sum_i k_d I_i C band_i  +  k_s rim C_s

C = material colour, C_s = its specular colour (used here as the rim colour), products of
colours component-wise (RGB). There is no highlight: k_s scales the rim instead.

The output stage clamps every colour to [0, 1] afterwards, so you may clamp too (it changes
nothing you are graded on). Each term is graded on its own: the grader reads your ambient,
each light's band and your rim from YOUR function, on inputs where the other terms vanish by
this formula (every light off, n·v = 1, ...), so keep to the formula's structure — add the
three terms, each light's band computed from its own n·l.

What you are given — ``s`` holds the sites of ONE mesh, as whole arrays (K sites), READ-ONLY
(as everywhere the engine runs a shader: `s.n /= ...` raises; compute new arrays instead):
    s.kind                "face" (flat), "vertex" (gouraud) or "pixel" (phong)
    s.P, s.n, s.v         (K, 3) world positions, unit normals, unit vectors towards the eye
    s.lights[i].l         (K, 3) unit vector towards light i (only lights that are on)
    s.lights[i].h, .r     (K, 3) half vector and reflected light vector (not needed here)
    s.lights[i].I         (K, 3) or (3,) the light's colour x intensity (x attenuation)
    s.material            ka, kd, ks, n, color (3,), specular_color (3,)
    s.ambient             (3,) the ambient light I_a
Return (K, 3) linear RGB floats, finite (no NaN). Use NumPy on whole arrays: no Python loop over
the sites (the grader stops a call after a few seconds). Your file may import only NumPy and the
standard library: it runs in a sandbox without the project.

Hand in this file as ``shader.py``. Self-check against the visible tests (the hidden ones are
graded after the due date):

    explorer grade shader.py --assignment shader --visible-only --out results.json

then read results.md (every term, expected and yours, at the worst pixel) and look at the
pictures in artifacts/ (yours, expected, difference).
To see your shader: ``explorer render sphere --mode gouraud --shader shader.py``, or paste it
into lesson 14 of the app (``explorer serve --lesson 14-programmable-shading``).
"""
import numpy as np


def fragment(s):
    """The colour of every site, shape (K, 3) (see the module docstring for the formula)."""
    raise NotImplementedError("fragment")
