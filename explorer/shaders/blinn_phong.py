"""Blinn-Phong: the lecture's combined model, written as a fragment shader.

    L = k_a I_a C  +  sum_i [ k_d I_i C max(0, n·l_i)  +  k_s I_i C_s max(0, n·h_i)^n ]

This is exactly what the engine computes when no shader is given (``specular="blinn"``), so the
image equals the built-in one in every lit mode: change a line and the difference shows where.

``s`` holds the shading sites of one mesh, as whole arrays (K sites: faces in flat mode,
vertices in Gouraud mode, visible pixels in Phong mode):
    s.P, s.n, s.v        (K, 3) world positions, unit normals, unit vectors towards the eye
    s.lights[i].l, .h    (K, 3) unit vector towards light i, half vector normalize(l + v)
    s.lights[i].I        (K, 3) or (3,) the light's colour x intensity (x attenuation)
    s.material           ka, kd, ks, n, color (3,), specular_color (3,)
    s.ambient            (3,) I_a
Return (K, 3) linear RGB (the output stage clamps to [0, 1] and rounds to 8 bits).
"""
import numpy as np


def fragment(s):
    m = s.material
    C = np.asarray(m.color, dtype=float)              # diffuse colour C
    Cs = np.asarray(m.specular_color, dtype=float)    # specular colour C_s
    rgb = np.zeros_like(s.P) + m.ka * np.asarray(s.ambient) * C   # ambient k_a I_a C
    for light in s.lights:
        nl = np.sum(s.n * light.l, axis=1)            # (K,) cosine of the angle to the light
        nh = np.sum(s.n * light.h, axis=1)            # (K,) n·h
        diffuse = m.kd * np.maximum(nl, 0)[:, None] * C * light.I
        # No highlight from a light behind the surface (n·l <= 0), as in OpenGL.
        spec = np.where(nl > 0, np.clip(nh, 0, 1) ** m.n, 0.0)
        rgb += diffuse + m.ks * spec[:, None] * Cs * light.I
    return rgb
