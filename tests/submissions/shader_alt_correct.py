"""A correct alternative solution of the ``shader`` homework, in another style: einsum, where,
a band table, np.clip, the rim computed first."""
import numpy as np

LEVELS = np.array([0.0, 0.5, 1.0, 1.0])


def fragment(s):
    m = s.material
    nv = np.clip(np.einsum("ij,ij->i", s.n, s.v), 0, 1)
    rim = m.ks * np.outer((1 - nv) * (1 - nv), m.specular_color)
    total = rim + m.ka * np.multiply(s.ambient, m.color)
    for L in s.lights:
        nl = np.einsum("ij,ij->i", s.n, L.l)
        idx = np.where(nl > 0, np.floor(3 * nl), 0).astype(int)
        total = total + m.kd * LEVELS[np.clip(idx, 0, 3)][:, None] * np.asarray(m.color) * L.I
    return total
