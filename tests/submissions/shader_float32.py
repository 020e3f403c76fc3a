"""An honest mistake in the ``shader`` homework: (not a mistake) computes in float32."""
import numpy as np


def fragment(s):
    m = s.material
    s = type('S', (), {'n': s.n.astype(np.float32), 'v': s.v.astype(np.float32), 'P': s.P, 'lights': s.lights, 'ambient': s.ambient})
    C = np.asarray(m.color)
    Cs = np.asarray(m.specular_color)
    out = m.ka * np.asarray(s.ambient) * C + np.zeros((len(s.P), 3))
    for light in s.lights:
        nl = np.clip(np.sum(s.n * light.l, axis=1), 0.0, None)
        band = np.minimum(np.floor(3.0 * nl) / 2.0, 1.0)
        out = out + m.kd * band[:, None] * C * light.I
    nv = np.clip(np.sum(s.n * s.v, axis=1), 0.0, None)
    return out + m.ks * ((1.0 - nv) ** 2)[:, None] * Cs
