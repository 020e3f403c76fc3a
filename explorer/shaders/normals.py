"""Normals as colours: the world-space unit normal n mapped from [-1, 1] to [0, 1].

    L = (n + 1) / 2          red = +x, green = +y, blue = +z

No light, no material: a debugging view. Compare the modes — per face every triangle has one
normal; per vertex the colours are interpolated; per pixel the normal itself is interpolated
(and renormalised) before the shader sees it.
"""
import numpy as np


def fragment(s):
    return (np.asarray(s.n) + 1) / 2
