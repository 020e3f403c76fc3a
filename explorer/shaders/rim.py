"""Rim light: Lambert shading plus a glow where the surface turns away from the eye.

    rim = (1 - max(0, n·v))^POWER                1 on the silhouette, 0 facing the eye
    L = k_a I_a C  +  sum_i k_d I_i C max(0, n·l_i)  +  STRENGTH rim RIM_COLOR

The rim term uses only n and v, no light: it outlines the object against the background (a
"back light" of film lighting). It is the one preset whose result depends on v alone.
"""
import numpy as np

RIM_COLOR = np.array([0.6, 0.8, 1.0])
STRENGTH = 0.8
POWER = 3.0          # larger: a thinner rim


def fragment(s):
    m = s.material
    C = np.asarray(m.color, dtype=float)
    rgb = np.zeros_like(s.P) + m.ka * np.asarray(s.ambient) * C
    for light in s.lights:
        nl = np.sum(s.n * light.l, axis=1)
        rgb += m.kd * np.maximum(nl, 0)[:, None] * C * light.I
    nv = np.clip(np.sum(s.n * s.v, axis=1), 0, 1)          # (K,) n·v
    rim = (1 - nv) ** POWER
    return rgb + STRENGTH * rim[:, None] * RIM_COLOR
