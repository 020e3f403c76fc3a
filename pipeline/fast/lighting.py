"""Lighting and shading, fast: per-light factors computed once, the material applied after.

Stands for ``pipeline.shade.shade_points`` with the default term functions (tests check the
terms agree to rounding): split in two so that a material change re-runs only the cheap half.
- ``light_factors`` (the lighting stage): everything that depends on geometry and lights, not
  on the material — per light, max(0, n·l), the log of the specular base (n·h or v·r, gated)
  and the attenuation;
- ``combine`` (the shading stage): the material's coefficients applied to those factors, each
  term a ``shade.ScaledColor`` (a scalar field times a colour).
"""
from __future__ import annotations

import numpy as np

from ..scene import PointLight
from ..shade import TINY, ScaledColor, ambient, light_intensity


def light_factors(P, n, eye, forward, lights, specular="blinn", dtype=np.float64,
                  block=1 << 15):
    """Per light: dict(nl=(N,) max(0, n·l), log_base=(N,) the log of the specular base (n·h or
    v·r clamped to [0, 1], 0 where n·l <= 0; -inf where the base is 0), rgb=(3,) colour *
    intensity, att=(N,) or None the point light's attenuation factor); None for a light of
    intensity 0.

    ``P``, ``n`` (N, 3) positions and unit normals (transposed views of (3, N) storage are the
    fast case); v = normalize(eye - P), or -forward when ``forward`` is given (orthographic).
    ``specular``: "blinn" (n·h), "phong" (v·r) or "vtk" (max(1e-5, v·r)).

    The same quantities as the stage functions above, computed without forming vectors that only
    feed a dot product, one component at a time, in blocks of ``block`` points (cache-sized):
    - n·h = (n·l + n·v) / |l + v| with |l + v| = sqrt(2 + 2 l·v) for unit l and v;
    - v·r = 2 (n·l)(n·v) - l·v, since r = 2 (n·l) n - l.
    """
    P, n = np.asarray(P, dtype=dtype), np.asarray(n, dtype=dtype)
    N = len(P)
    eye = np.asarray(eye, dtype=dtype)
    # The floor of |l + v|^2 = 2 + 2 l·v, 0 where l = -v exactly (then n·l + n·v = 0 too, and
    # 0 / sqrt(floor) = 0): 1e-300, which is 0 in float32 (0 / 0 = NaN): there the smallest
    # normal float32.
    floor = np.dtype(dtype).type(np.finfo(np.float32).tiny if dtype == np.float32 else 1e-300)
    out = []
    for light in lights:
        if light.intensity == 0 or not any(light.color):
            out.append(None)
            continue
        nl, log_base = np.empty(N, dtype), np.empty(N, dtype)
        point = isinstance(light, PointLight)
        L = np.asarray(light.position if point else light.direction, dtype=dtype)
        if not point:
            L = -L / np.linalg.norm(L)           # l = -direction, the same at every point
        for a in range(0, N, block):
            sl = slice(a, min(a + block, N))
            Pc, nc = P[sl].T, n[sl].T            # (3, B): contiguous for component-major input
            if point:
                l = [L[c] - Pc[c] for c in range(3)]
                _normalize_cm(l)
            else:
                l = L
            if forward is None:
                v = [eye[c] - Pc[c] for c in range(3)]
                _normalize_cm(v)
            else:
                v = -np.asarray(forward, dtype=dtype)
            nl_raw = nc[0] * l[0] + nc[1] * l[1] + nc[2] * l[2]
            nv = nc[0] * v[0] + nc[1] * v[1] + nc[2] * v[2]
            lv = l[0] * v[0] + l[1] * v[1] + l[2] * v[2]
            if specular == "blinn":
                # l = 0 (a light at the point) is gated off below; a visible point is never at
                # the eye, so v is never 0.
                b = (nl_raw + nv) / np.sqrt(np.maximum(2 + 2 * lv, floor))
            else:
                b = 2 * nl_raw * nv - lv
            # Clamp to [0, 1] — VTK's floor max(1e-5, v·r) included: [1e-5, 1]. (np.clip with
            # both bounds takes NumPy's fast loop.)
            np.clip(b, 1e-5 if specular == "vtk" else 0, 1, out=b)
            with np.errstate(divide="ignore"):
                np.log(b, out=log_base[sl])      # log(0) = -inf: exp(n * -inf) = 0 for n > 0
            # Base 0 where the light is behind the surface (n·l <= 0), and no denormal bases
            # (32x slower in exp): log = -inf, one masked write for both.
            log_base[sl][(nl_raw <= 0) | (b <= TINY)] = -np.inf
            np.clip(nl_raw, 0, np.inf, out=nl[sl])   # max(0, n·l) (clip's loop is faster)
        out.append({"nl": nl, "log_base": log_base, "rgb": light.rgb.astype(dtype),
                    "att": attenuation(P, light, dtype)})
    return out


def attenuation(P, light, dtype):
    """(N,) the point light's attenuation factor at the points ``P`` (N, 3) in ``dtype``, or None
    (no attenuation: a directional light, or a point light's (1, 0, 0))."""
    if not isinstance(light, PointLight) or light.attenuation == (1.0, 0.0, 0.0):
        return None
    I = light_intensity(P, light)       # (N, 3) = rgb * attenuation factor
    rgb = light.rgb.astype(dtype)
    k = int(np.argmax(rgb))
    return (I[:, k] / rgb[k]).astype(dtype)


def _normalize_cm(vec) -> None:
    """Normalise a component-major vector [x, y, z] of (B,) arrays in place (0 stays 0)."""
    length = vec[0] * vec[0]
    length += vec[1] * vec[1]
    length += vec[2] * vec[2]
    np.sqrt(length, out=length)
    # 1 / max(|v|, tiny): a zero vector times a finite number stays 0 (no masked division).
    np.clip(length, np.finfo(length.dtype).tiny, np.inf, out=length)
    inv = np.divide(1.0, length, out=length)
    for c in range(3):
        vec[c] *= inv


def combine(factors, material, Ia, count: int, dtype=np.float64, notes=None):
    """Apply a material to ``light_factors``: the same result dict as ``shade_points``, with the
    per-light terms as ``ScaledColor`` (scale (N,) x colour (3,))."""
    notes = [] if notes is None else notes
    m = material
    out = {"ambient": np.broadcast_to(ambient(m.ka, m.color, Ia).astype(dtype), (count, 3)),
           "diffuse": [], "specular": []}
    if m.ka == 0 or not any(Ia):
        notes.append("ambient is 0 (k_a = 0 or I_a = 0)")
    C, Cs = np.asarray(m.color, dtype=dtype), np.asarray(m.specular_color, dtype=dtype)
    for i, f in enumerate(factors):
        if f is None:
            notes.append(f"light {i} not computed: intensity 0")
            out["diffuse"].append(None)
            out["specular"].append(None)
            continue
        att = f["att"]
        if m.kd == 0:
            out["diffuse"].append(None)
        else:
            scale = dtype(m.kd) * f["nl"]
            if att is not None:
                scale *= att
            out["diffuse"].append(ScaledColor(scale, C * f["rgb"]))
        if m.ks == 0:
            out["specular"].append(None)
            continue
        if m.n == 0:  # 0^0 = 1: uniform highlight wherever the light reaches
            scale = (f["nl"] > 0).astype(dtype)
        else:
            scale = np.multiply(f["log_base"], dtype(m.n))
            np.exp(scale, out=scale)
        scale *= dtype(m.ks)
        if att is not None:
            scale *= att
        out["specular"].append(ScaledColor(scale, Cs * f["rgb"]))
    if m.kd == 0 and factors:
        notes.append("diffuse not computed: k_d = 0")
    if m.ks == 0 and factors:
        notes.append("specular not computed: k_s = 0")
    return out
