"""Light factors, compiled: max(0, n·l) and the specular base per light, one pass over sites.

Stands for ``pipeline.fast.lighting.light_factors`` (the same dicts, bit for bit): per site the
same operations in the same order and precision — l and v normalised as ``_normalize_cm``
(|x|^2 = (x0^2 + x1^2) + x2^2, 1 / max(sqrt, tiny), times each component), n·l, n·v, l·v
summed left to right, the base (n·l + n·v) / sqrt(max(2 + 2 l·v, floor)) (Blinn) or
2 (n·l)(n·v) - l·v (Phong) clipped to [0 or 1e-5, 1], NaN kept where NumPy keeps it. The
logarithm of the base is NumPy's ``np.log`` (numba's differs in the last bit for some float32
values): the kernel writes the base, 0 where NumPy's mask gives -inf (the light behind the
surface, or a base below ``shade.TINY``), and ``np.log`` turns it into the log. A point light's
attenuation is the NumPy path's own (``fast.lighting.attenuation``).
"""
from __future__ import annotations

import numpy as np

from ...scene import PointLight
from ...shade import TINY
from ..lighting import attenuation
from .jit import kernel

BLINN, PHONG, VTK = 0, 1, 2


@kernel
def site_factors(P, n, L, point, eye, v_fixed, local, model, floor, lo, tiny, small, nl,
                 base):
    """For sites k: ``nl[k]`` = max(0, n·l), ``base[k]`` = the clipped specular base (0 where
    n·l <= 0 or base <= ``small``). ``P``, ``n`` (3, N); ``L`` (3,) the point light's position,
    or l itself (a directional light: ``point`` False); ``eye`` (3,) (``local``) or ``v_fixed``
    (3,) the view vector; ``model`` BLINN, PHONG or VTK; scalars of the shading dtype: ``floor``
    of 2 + 2 l·v, ``lo`` the base's lower clip, ``tiny`` of a vector's length, ``small`` TINY."""
    one, two, zero = tiny / tiny, (tiny + tiny) / tiny, tiny - tiny
    for k in range(P.shape[1]):
        l0, l1, l2 = L[0], L[1], L[2]
        if point:
            l0, l1, l2 = unit(L[0] - P[0, k], L[1] - P[1, k], L[2] - P[2, k], tiny, one)
        v0, v1, v2 = v_fixed[0], v_fixed[1], v_fixed[2]
        if local:
            v0, v1, v2 = unit(eye[0] - P[0, k], eye[1] - P[1, k], eye[2] - P[2, k], tiny, one)
        nl_raw = (n[0, k] * l0 + n[1, k] * l1) + n[2, k] * l2
        nv = (n[0, k] * v0 + n[1, k] * v1) + n[2, k] * v2
        lv = (l0 * v0 + l1 * v1) + l2 * v2
        if model == BLINN:
            s = two + two * lv
            if s < floor:                 # (np.maximum: NaN stays NaN)
                s = floor
            b = (nl_raw + nv) / np.sqrt(s)
        else:
            b = two * nl_raw * nv - lv
        if b < lo:                        # np.clip(b, lo, 1): NaN stays NaN
            b = lo
        if b > one:
            b = one
        base[k] = zero if (nl_raw <= zero or b <= small) else b
        nl[k] = zero if nl_raw < zero else nl_raw


@kernel
def unit(x, y, z, tiny, one):
    """(x, y, z) / max(|(x, y, z)|, tiny), as ``fast.lighting._normalize_cm``."""
    length = np.sqrt((x * x + y * y) + z * z)
    if length < tiny:
        length = tiny
    inv = one / length
    return x * inv, y * inv, z * inv


def light_factors(P, n, eye, forward, lights, specular="blinn", dtype=np.float64,
                  block=1 << 15):
    """``pipeline.fast.lighting.light_factors``, compiled (see the module docstring;
    ``block`` is accepted and unused: one pass)."""
    dtype = np.dtype(dtype).type
    P, n = np.asarray(P, dtype=dtype), np.asarray(n, dtype=dtype)
    Pc, nc = (a.T if a.T.flags.c_contiguous else np.ascontiguousarray(a.T) for a in (P, n))
    N = len(P)
    eye = np.asarray(eye, dtype=dtype)
    floor = dtype(np.finfo(np.float32).tiny if dtype == np.float32 else 1e-300)
    model = {"blinn": BLINN, "phong": PHONG, "vtk": VTK}[specular]
    v_fixed = (np.zeros(3, dtype) if forward is None
               else np.ascontiguousarray(-np.asarray(forward, dtype=dtype)))
    out = []
    for light in lights:
        if light.intensity == 0 or not any(light.color):
            out.append(None)
            continue
        point = isinstance(light, PointLight)
        L = np.asarray(light.position if point else light.direction, dtype=dtype)
        if not point:
            L = -L / np.linalg.norm(L)           # l = -direction, the same at every point
        nl, base = np.empty(N, dtype), np.empty(N, dtype)
        site_factors(Pc, nc, np.ascontiguousarray(L), point, eye, v_fixed, forward is None,
                     model, floor, dtype(1e-5 if specular == "vtk" else 0),
                     dtype(np.finfo(dtype).tiny), dtype(TINY), nl, base)
        with np.errstate(divide="ignore"):
            log_base = np.log(base, out=base)    # log(0) = -inf: exp(n * -inf) = 0 for n > 0
        out.append({"nl": nl, "log_base": log_base, "rgb": light.rgb.astype(dtype),
                    "att": attenuation(P, light, dtype)})
    return out
