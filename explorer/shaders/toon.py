"""Toon (cel) shading: the diffuse cosine quantised to a few flat bands, a hard-edged highlight.

    band_i = floor(BANDS * max(0, n·l_i)) / (BANDS - 1), at most 1
    L = k_a I_a C  +  sum_i [ k_d I_i C band_i  +  k_s I_i C_s [max(0, n·h_i)^n > 0.5] ]

Try it per pixel (Phong), then per vertex (Gouraud): the hard band edges become ramps, because
Gouraud shading runs the shader at the vertices and interpolates its colours across each
triangle. Per face (flat), every triangle takes one band.
"""
import numpy as np

BANDS = 4           # number of diffuse levels (lit part: 0, 1/3, 2/3, 1 with 4 bands)
HIGHLIGHT = 0.5     # the highlight is on where max(0, n·h)^n exceeds this


def fragment(s):
    m = s.material
    C = np.asarray(m.color, dtype=float)
    Cs = np.asarray(m.specular_color, dtype=float)
    rgb = np.zeros_like(s.P) + m.ka * np.asarray(s.ambient) * C
    for light in s.lights:
        nl = np.maximum(np.sum(s.n * light.l, axis=1), 0)          # (K,) n·l in [0, 1]
        band = np.minimum(np.floor(BANDS * nl) / (BANDS - 1), 1.0)  # (K,) a few levels
        nh = np.clip(np.sum(s.n * light.h, axis=1), 0, 1)
        spot = (nl > 0) & (nh ** m.n > HIGHLIGHT)                   # (K,) on or off
        rgb += m.kd * band[:, None] * C * light.I
        rgb += m.ks * spot[:, None] * Cs * light.I
    return rgb
