"""Gooch cool-to-warm shading (Gooch et al. 1998), for technical illustration.

    t = (1 + n·l) / 2                      0 facing away from the light, 1 facing it
    k_cool = BLUE + ALPHA k_d C,   k_warm = YELLOW + BETA k_d C
    L = t k_warm + (1 - t) k_cool  +  k_s I C_s max(0, n·h)^n

Shape reads from hue, not brightness: surfaces turned away from the light go cool blue instead
of black, so no part of the object disappears into shadow. The key light is the first light
(with no light on, every site gets the mid tone t = 1/2).
"""
import numpy as np

BLUE = np.array([0.0, 0.0, 0.55])      # the cool tone's own colour
YELLOW = np.array([0.45, 0.45, 0.0])   # the warm tone's own colour
ALPHA, BETA = 0.25, 0.5                # how much of the object's colour each tone takes


def fragment(s):
    m = s.material
    C = np.asarray(m.color, dtype=float)
    Cs = np.asarray(m.specular_color, dtype=float)
    k_cool = BLUE + ALPHA * m.kd * C
    k_warm = YELLOW + BETA * m.kd * C
    if not s.lights:
        return np.zeros_like(s.P) + 0.5 * (k_cool + k_warm)
    key = s.lights[0]
    nl = np.sum(s.n * key.l, axis=1)                       # (K,) in [-1, 1]
    t = ((1 + nl) / 2)[:, None]                            # (K, 1) in [0, 1]
    rgb = t * k_warm + (1 - t) * k_cool
    nh = np.clip(np.sum(s.n * key.h, axis=1), 0, 1)
    spec = np.where(nl > 0, nh ** m.n, 0.0)
    return rgb + m.ks * spec[:, None] * Cs * key.I
