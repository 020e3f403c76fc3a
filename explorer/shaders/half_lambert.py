"""Half-Lambert (Valve, Half-Life 2): the cosine remapped so the dark side keeps its shape.

    w_i = ((n·l_i + 1) / 2)^2                   1 facing the light, 1/4 at 90°, 0 facing away
    L = k_a I_a C  +  sum_i k_d I_i C w_i

Lambert's max(0, n·l) is 0 on the whole back half, so everything there looks the same flat
ambient; the half-Lambert weight keeps falling smoothly all the way round. Not physically based.
"""
import numpy as np


def fragment(s):
    m = s.material
    C = np.asarray(m.color, dtype=float)
    rgb = np.zeros_like(s.P) + m.ka * np.asarray(s.ambient) * C
    for light in s.lights:
        nl = np.sum(s.n * light.l, axis=1)
        w = ((nl + 1) / 2) ** 2                              # (K,) in [0, 1]
        rgb += m.kd * w[:, None] * C * light.I
    return rgb
