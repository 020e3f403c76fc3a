"""A correct but slow solution of the ``shader`` homework: a Python loop over the sites."""
import math

import numpy as np


def fragment(s):
    m = s.material
    out = np.zeros((len(s.P), 3))
    for k in range(len(s.P)):
        c = m.ka * np.asarray(s.ambient) * np.asarray(m.color)
        for light in s.lights:
            nl = max(0.0, float(np.dot(s.n[k], light.l[k])))
            band = min(math.floor(3 * nl) / 2, 1.0)
            I = np.asarray(light.I)
            c = c + m.kd * band * np.asarray(m.color) * (I[k] if I.ndim == 2 else I)
        nv = max(0.0, float(np.dot(s.n[k], s.v[k])))
        out[k] = c + m.ks * (1 - nv) ** 2 * np.asarray(m.specular_color)
    return out
