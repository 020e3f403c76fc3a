"""Stage 6 — shading: the lecture's local illumination model, term by term.

    L = k_a I_a C + sum_i [ k_d I_i C max(0, n·l_i)  +  k_s I_i C_s spec_i ]
    Blinn-Phong (default):  spec_i = max(0, n·h_i)^n,  h = normalize(l + v)
    Phong:                  spec_i = max(0, v·r_i)^n,  r = 2 (n·l) n - l

All vectors are unit vectors pointing AWAY from the surface point: l towards the light, v towards
the eye. I_i is the light's RGB intensity (colour * intensity, attenuated for a point light);
C = material colour, C_s = specular colour. Products of colours are component-wise (RGB).

A light that is behind the surface (n·l <= 0) gives no highlight either: the specular term is
gated by n·l > 0, as in OpenGL and VTK (without the gate a highlight can shine through the back of
an object when v is near -l).

Each function below is a pure function of arrays — the vectorised "shader" of one term. They are
the stages a student may substitute (see ``pipeline.stages``), so their signatures are documented
and kept. Shapes: N points; vectors (N, 3); colours and intensities (3,) or (N, 3); floats in the
dtype given (float64 or float32). Never NaN: zero vectors stay zero, 0^0 = 1, tiny^n = 0.

Where the model is evaluated is the MODE's business (render.py): once per face (flat), per vertex
then interpolated (Gouraud), or per visible pixel (Phong) — the same functions in all three.
"""
from __future__ import annotations

import numpy as np

from .scene import DirectionalLight, PointLight
from .stages_error import StageError
from .vertex import normalize

#: Bases below this are treated as 0 in x^n: avoids denormals (32x slower) and log(0).
TINY = 1e-30


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of (N, 3) arrays -> (N,)."""
    return np.einsum("ij,ij->i", a, b)


def light_vector(P: np.ndarray, light) -> np.ndarray:
    """l: unit vector from each point towards the light, (N, 3).
    Directional: l = -direction (the light travels along ``direction``). Point: l = normalize(
    position - P); a light exactly at the point gives l = 0 (so it adds nothing, never NaN)."""
    if isinstance(light, DirectionalLight):
        return np.broadcast_to(-np.asarray(light.direction, dtype=P.dtype), P.shape)
    return normalize(np.asarray(light.position, dtype=P.dtype) - P)


def light_intensity(P: np.ndarray, light) -> np.ndarray:
    """I_i reaching each point, (N, 3) or (3,): colour * intensity, divided by
    a0 + a1 d + a2 d^2 for a point light at distance d (0 where that is 0: the light is at the
    point itself, where l is undefined and taken as 0)."""
    rgb = light.rgb.astype(P.dtype)
    if isinstance(light, PointLight) and light.attenuation != (1.0, 0.0, 0.0):
        a0, a1, a2 = light.attenuation
        d = np.linalg.norm(np.asarray(light.position, dtype=P.dtype) - P, axis=1)
        att = a0 + a1 * d + a2 * d * d
        # With a0 = 0 a light exactly at the point would be infinitely bright; there l = 0 too
        # (light_vector), so it contributes nothing — say so with 0 rather than 0 * inf = NaN.
        scale = np.divide(1.0, att, out=np.zeros_like(att), where=att > 0)
        return rgb * scale[:, None]
    return rgb


def view_vector(P: np.ndarray, eye, forward=None) -> np.ndarray:
    """v: unit vector from each point towards the eye, (N, 3) (a local viewer). For an
    orthographic camera pass ``forward`` (the view direction): then v = -forward everywhere."""
    if forward is not None:
        return np.broadcast_to(-np.asarray(forward, dtype=P.dtype), P.shape)
    return normalize(np.asarray(eye, dtype=P.dtype) - P)


def reflect(n: np.ndarray, l: np.ndarray) -> np.ndarray:
    """r = 2 (n·l) n - l: l mirrored about n (unit when n and l are)."""
    return 2 * dot(n, l)[:, None] * n - l


def half_vector(l: np.ndarray, v: np.ndarray) -> np.ndarray:
    """h = normalize(l + v): halfway between the light and eye directions (0 if l = -v)."""
    return normalize(l + v)


def power(x: np.ndarray, n: float) -> np.ndarray:
    """max(0, x)^n, NaN-free for every n >= 0: bases are clamped to [0, 1] (float rounding can
    push a cosine above 1), 0^0 = 1, and bases below TINY give 0 for n > 0 (no denormals)."""
    x = np.clip(x, 0, 1)
    if n == 0:
        return np.ones_like(x)
    out = np.zeros_like(x)
    big = x > TINY
    out[big] = np.exp(n * np.log(x[big]))  # 4x faster than x ** n in float32
    return out


def ambient(ka: float, color, Ia) -> np.ndarray:
    """Ambient term k_a I_a C, (3,)."""
    return ka * np.asarray(Ia) * np.asarray(color)


def diffuse(n, l, kd: float, color, I) -> np.ndarray:
    """Lambert's cosine law: k_d I C max(0, n·l), (N, 3)."""
    return (kd * np.maximum(dot(n, l), 0))[:, None] * (np.asarray(color) * I)


def specular_blinn(n, l, v, ks: float, color, I, shininess: float) -> np.ndarray:
    """Blinn-Phong: k_s I C_s max(0, n·h)^n with h = normalize(l + v), gated by n·l > 0."""
    nh = dot(n, half_vector(l, v))
    s = np.where(dot(n, l) > 0, power(nh, shininess), 0)
    return (ks * s)[:, None] * (np.asarray(color) * I)


def specular_phong(n, l, v, ks: float, color, I, shininess: float) -> np.ndarray:
    """Phong: k_s I C_s max(0, v·r)^n with r = 2 (n·l) n - l, gated by n·l > 0."""
    rv = dot(v, reflect(n, l))
    s = np.where(dot(n, l) > 0, power(rv, shininess), 0)
    return (ks * s)[:, None] * (np.asarray(color) * I)


def specular_vtk(n, l, v, ks: float, color, I, shininess: float) -> np.ndarray:
    """VTK's Phong (OpenGL2 polydata shader): k_s I C_s max(1e-5, v·r)^n where n·l > 0. The
    1e-5 floor differs from the textbook max(0, ·) (it matters only for n near 0)."""
    rv = np.maximum(dot(v, reflect(n, l)), 1e-5)
    s = np.where(dot(n, l) > 0, power(rv, shininess), 0)
    return (ks * s)[:, None] * (np.asarray(color) * I)


SPECULAR_MODELS = {"blinn": "specular_blinn", "phong": "specular_phong"}


# ---------------------------------------------------------------------------------------------
# The engine's fast path, split in two so that a material change re-runs only the cheap half.
#   light_factors: everything that depends on geometry and lights, not on the material —
#                  per light, max(0, n·l), the specular base (n·h or v·r, gated) and I_i;
#   combine:       the material's coefficients applied to those factors.
# It computes exactly the functions above (tests check that), just without recomputing vectors.

class ScaledColor:
    """A term of the form scale (N,) x colour (3,): value[p] = scale[p] * rgb.

    Every fast-path term is one: k_d max(0, n·l) times C I, k_s spec times C_s I (a point light's
    attenuation is part of the scale). Storing the scalar field and the colour is a third of the
    memory and work of an (N, 3) array; the (N, 3) values are built only when asked for —
    ``np.asarray(term)``, ``term[i]``, or any NumPy operation on it."""

    def __init__(self, scale: np.ndarray, rgb: np.ndarray):
        self.scale = scale                      # (N,) float
        self.rgb = np.asarray(rgb, dtype=scale.dtype)   # (3,)
        self.shape = (len(scale), 3)
        self.dtype = scale.dtype

    def __len__(self):
        return len(self.scale)

    def __array__(self, dtype=None, copy=None):
        out = self.scale[:, None] * self.rgb
        return out if dtype is None else out.astype(dtype)

    def __getitem__(self, idx):
        sc = self.scale[idx]
        return sc * self.rgb if np.ndim(sc) == 0 else sc[..., None] * self.rgb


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
                b = (nl_raw + nv) / np.sqrt(np.maximum(2 + 2 * lv, 1e-300))
            else:
                b = 2 * nl_raw * nv - lv
            # Clamp to [0, 1] — VTK's floor max(1e-5, v·r) included: [1e-5, 1]. (np.clip with
            # both bounds: NumPy 2.4's fast loop, ~6x a np.maximum and a np.minimum.)
            np.clip(b, 1e-5 if specular == "vtk" else 0, 1, out=b)
            with np.errstate(divide="ignore"):
                np.log(b, out=log_base[sl])      # log(0) = -inf: exp(n * -inf) = 0 for n > 0
            # Base 0 where the light is behind the surface (n·l <= 0), and no denormal bases
            # (32x slower in exp): log = -inf, one masked write for both.
            log_base[sl][(nl_raw <= 0) | (b <= TINY)] = -np.inf
            np.clip(nl_raw, 0, np.inf, out=nl[sl])   # max(0, n·l) (clip's loop is faster)
        att = None
        if point and light.attenuation != (1.0, 0.0, 0.0):
            I = light_intensity(P, light)       # (N, 3) = rgb * attenuation factor
            rgb = light.rgb.astype(dtype)
            k = int(np.argmax(rgb))
            att = (I[:, k] / rgb[k]).astype(dtype)
        out.append({"nl": nl, "log_base": log_base, "rgb": light.rgb.astype(dtype), "att": att})
    return out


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


def shade_points(P, n, v, lights, material, Ia, fns: dict, dtype=np.float64,
                 specular="specular_blinn", notes=None):
    """Evaluate every term at N points with the stage functions in ``fns`` (the defaults of this
    module, or a student's substitutes) — the readable path, used when stages are substituted.

    ``P`` (N, 3) world positions, ``n`` (N, 3) unit normals, ``v`` (N, 3) unit view vectors,
    ``Ia`` (3,) ambient light; ``specular`` the name of the specular stage in ``fns``. Returns the
    same dict as ``combine``: "ambient" (N, 3), "diffuse"/"specular" lists per light of (N, 3) or
    None (not computed: exactly 0).
    """
    notes = [] if notes is None else notes
    P, n, v = (np.asarray(a, dtype=dtype) for a in (P, n, v))
    m = material
    amb = np.asarray(fns["ambient"](m.ka, m.color, Ia), dtype=dtype)
    if amb.shape not in ((3,), P.shape):
        raise StageError("ambient", f"returned shape {amb.shape}, expected (3,) or {P.shape}")
    out = {"ambient": np.broadcast_to(amb, P.shape).copy(), "diffuse": [], "specular": []}
    for i, light in enumerate(lights):
        if light.intensity == 0 or not any(light.color):
            notes.append(f"light {i} not computed: intensity 0")
            out["diffuse"].append(None)
            out["specular"].append(None)
            continue
        l = np.asarray(fns["light_vector"](P, light), dtype=dtype)
        if l.shape != P.shape:
            raise StageError("light_vector", f"returned shape {l.shape}, expected {P.shape}")
        I = light_intensity(P, light)
        for key, name, args in (("diffuse", "diffuse", (n, l, m.kd, m.color, I)),
                                ("specular", specular, (n, l, v, m.ks, m.specular_color, I, m.n))):
            term = np.asarray(fns[name](*args), dtype=dtype)
            if term.shape != P.shape:
                raise StageError(name, f"returned shape {term.shape}, expected {P.shape}")
            out[key].append(term)
    return out
