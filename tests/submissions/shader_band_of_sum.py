"""An honest mistake in the ``shader`` homework: one band of the summed lighting — the lights'
I max(0, n·l) are added first, then quantised once."""
import numpy as np


def fragment(s):
    m = s.material
    C, Cs = np.asarray(m.color), np.asarray(m.specular_color)
    light_sum = np.zeros((len(s.P), 3))
    for light in s.lights:
        nl = np.maximum(np.sum(s.n * light.l, axis=1), 0)
        light_sum += nl[:, None] * light.I
    band = np.minimum(np.floor(3 * light_sum) / 2, 1)
    nv = np.maximum(np.sum(s.n * s.v, axis=1), 0)
    return m.ka * s.ambient * C + m.kd * band * C + m.ks * ((1 - nv) ** 2)[:, None] * Cs
