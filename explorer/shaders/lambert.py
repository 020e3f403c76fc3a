"""Lambert only: ambient plus diffuse, no highlight — a matte surface.

    L = k_a I_a C  +  sum_i k_d I_i C max(0, n·l_i)

The built-in model with k_s = 0. Brightness follows the cosine of the angle between the normal
and the light and nothing else: the image does not change when the eye moves.
"""
import numpy as np


def fragment(s):
    m = s.material
    C = np.asarray(m.color, dtype=float)
    rgb = np.zeros_like(s.P) + m.ka * np.asarray(s.ambient) * C
    for light in s.lights:
        nl = np.sum(s.n * light.l, axis=1)            # (K,) n·l
        rgb += m.kd * np.maximum(nl, 0)[:, None] * C * light.I
    return rgb
