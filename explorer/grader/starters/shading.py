"""Homework: local shading — ambient, Lambert diffuse, Phong and Blinn-Phong specular.

Write the five functions below. The grader plugs them into the pipeline explorer's engine in
place of its own shading stages (``render(..., overrides={...})``) and compares, per test scene,
each term buffer (ambient, diffuse of each light, specular of each light) and then the final
image with the engine's own result.

    L = k_a I_a C + sum_i [ k_d I_i C max(0, n·l_i)  +  k_s I_i C_s spec_i ]
    Blinn-Phong:  spec_i = max(0, n·h_i)^shininess,  h = normalize(l + v)
    Phong:        spec_i = max(0, v·r_i)^shininess,  r = 2 (n·l) n - l

Conventions (the lecture's):
- All direction vectors are unit vectors pointing AWAY from the surface point: l towards the
  light, v towards the eye. n is the unit surface normal.
- N points at a time: vectors are float arrays of shape (N, 3); colours and intensities are
  RGB arrays of shape (3,) or (N, 3) (a point light's intensity can vary per point); products
  of colours are component-wise. Return float arrays of the shape stated — no NaN, no inf.
- A light behind the surface (n·l <= 0) gives no highlight: gate the specular term by n·l > 0.
- Use NumPy, vectorised (no Python loop over points). Your file runs in a sandbox: NumPy and
  the standard library only (the engine cannot be imported), no files outside its working
  directory, no processes or threads. A light arrives as a record of its fields
  (``direction`` or ``position``, ``color``, ``intensity``, ...; ``light.type`` names it).

Self-check against the visible tests (the hidden ones are graded after the due date):

    explorer grade shading.py --assignment shading --visible-only --out results.json

then read results.json (or results.md) and look at the pictures in artifacts/.
"""
import numpy as np


def light_vector(P, light):
    """l: unit vectors from each point towards the light, shape (N, 3).

    ``P`` (N, 3) float: world-space points. ``light`` is one of the engine's lights:
    - ``light.direction`` exists (a DirectionalLight): the (3,) direction the light TRAVELS,
      from the light into the scene — so l is the opposite direction, the same for every point
      (normalise it);
    - otherwise a PointLight with ``light.position`` (3,): l = normalize(position - P) per point.
    A point exactly at the light has no direction: return 0 there (never NaN).
    """
    raise NotImplementedError("light_vector")


def ambient(ka, color, Ia):
    """The ambient term k_a I_a C, shape (3,).

    ``ka`` float >= 0; ``color`` (3,) material colour C; ``Ia`` (3,) ambient light intensity."""
    raise NotImplementedError("ambient")


def diffuse(n, l, kd, color, I):
    """Lambert's cosine law: k_d I C max(0, n·l), shape (N, 3).

    ``n``, ``l`` (N, 3) unit vectors; ``kd`` float; ``color`` (3,) C; ``I`` (3,) or (N, 3) the
    light's RGB intensity at each point."""
    raise NotImplementedError("diffuse")


def specular_blinn(n, l, v, ks, color, I, shininess):
    """Blinn-Phong: k_s I C_s max(0, n·h)^shininess with h = normalize(l + v), and 0 where
    n·l <= 0. Shape (N, 3).

    ``n``, ``l``, ``v`` (N, 3) unit vectors; ``ks`` float; ``color`` (3,) the specular colour
    C_s; ``I`` (3,) or (N, 3); ``shininess`` float >= 0 (0^0 counts as 1). If l = -v, h is
    undefined: use h = 0 there (no NaN)."""
    raise NotImplementedError("specular_blinn")


def specular_phong(n, l, v, ks, color, I, shininess):
    """Phong: k_s I C_s max(0, v·r)^shininess with r = 2 (n·l) n - l, and 0 where n·l <= 0.
    Shape (N, 3). Arguments as for ``specular_blinn``."""
    raise NotImplementedError("specular_phong")
