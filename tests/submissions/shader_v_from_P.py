"""An honest mistake in the ``shader`` homework: v computed as normalize(-P), as if the eye were
at the origin (eye space), instead of using s.v."""
import numpy as np


def fragment(s):
    m = s.material
    C, Cs = np.asarray(m.color), np.asarray(m.specular_color)
    out = np.tile(m.ka * s.ambient * C, (len(s.P), 1))
    for light in s.lights:
        nl = np.maximum(np.einsum("ij,ij->i", s.n, light.l), 0)
        out += m.kd * np.minimum(np.floor(3 * nl) / 2, 1)[:, None] * C * light.I
    v = -s.P / np.linalg.norm(s.P, axis=1, keepdims=True)
    nv = np.maximum(np.einsum("ij,ij->i", s.n, v), 0)
    return out + m.ks * ((1 - nv) ** 2)[:, None] * Cs
