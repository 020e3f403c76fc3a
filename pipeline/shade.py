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

Where the model is evaluated is the MODE's business (``lighting.SITES``): once per face (flat),
per vertex then interpolated (Gouraud), or per visible pixel (Phong) — the same functions in all
three. ``run_shade`` is the stage: each mesh's material applied at its sites, the terms brought
to the pixels. (``pipeline/fast/lighting.py`` evaluates the same model from factors computed
once per light; ``pipeline/shader.py`` runs a user's shader at the same sites instead.)
"""
from __future__ import annotations

import numpy as np

from .interpolate import interpolate3, interpolate_sites
from .output import face_palette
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
class ScaledColor:
    """A term of the form scale (N,) x colour (3,): value[p] = scale[p] * rgb.

    The terms of ``pipeline.fast.lighting.combine`` are all of this form: k_d max(0, n·l) times C I, k_s spec times C_s I (a point light's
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


# -- the stage -----------------------------------------------------------------------------------
def unlit_terms(g, vert, materials, unlit: str, dtype, n_lights: int):
    """The unlit modes' terms: "unlit" (P, 3) the material colour (or a colour per face), a
    zero "ambient" and no light's terms (None: exactly 0)."""
    base = (face_palette(g.face) if unlit == "face" else
            np.array([m.color for m in materials])[vert.mesh_of(g.face)])
    return {"ambient": np.zeros((len(g.pix), 3), dtype=dtype), "diffuse": [None] * n_lights,
            "specular": [None] * n_lights, "unlit": base.astype(dtype)}


def to_pixels(grp, t_front, t_back=None):
    """A term at the sites of ``grp`` (a ``lighting.SiteGroup``) -> at its pixels (S, 3): the
    same (pixel), the face's value (face), or the vertices' values interpolated with the pixel's
    barycentrics (vertex; ``t_back`` the values lit with -n, for the flipped pixels)."""
    if grp.kind == "pixel":
        return t_front
    if grp.kind == "face":
        if isinstance(t_front, ScaledColor):
            return ScaledColor(t_front.scale.take(grp.index), t_front.rgb)
        return t_front[grp.index]
    if isinstance(t_front, ScaledColor):   # interpolate the scalar field only
        s = interpolate_sites(grp.bary, t_front.scale, grp.index)
        if t_back is not None:
            f = grp.flip
            s[f] = interpolate_sites(grp.bary[f], t_back.scale, grp.index[f])
        return ScaledColor(s, t_front.rgb)
    val = interpolate3(grp.bary, t_front, grp.index)
    if t_back is not None:
        f = grp.flip
        val[f] = interpolate3(grp.bary[f], t_back, grp.index[f])
    return val


def _put_ambient(terms, grp, front, back, npix, dtype):
    amb = np.asarray(front["ambient"])
    whole = isinstance(grp.sel, slice)       # this group is every visible pixel
    if amb.strides[0] == 0 and (back is None or np.asarray(back["ambient"]).strides[0] == 0
                                and np.array_equal(back["ambient"][0], amb[0])):
        # one constant: interpolating it changes nothing; for every pixel, a read-only
        # broadcast view (no (P, 3) array to fill)
        if whole:
            terms["ambient"] = np.broadcast_to(amb[0].astype(dtype), (npix, 3))
        else:
            terms["ambient"][grp.sel] = amb[0]
    else:
        terms["ambient"][grp.sel] = to_pixels(grp, amb, None if back is None
                                              else back["ambient"])


def _put_lights(terms, grp, front, back, npix, dtype):
    whole = isinstance(grp.sel, slice)
    for key in ("diffuse", "specular"):
        for i, t in enumerate(front[key]):
            if t is None:
                continue
            val = to_pixels(grp, t, None if back is None else back[key][i])
            if whole:
                terms[key][i] = val
                continue
            if terms[key][i] is None:
                terms[key][i] = np.zeros((npix, 3), dtype=dtype)
            terms[key][i][grp.sel] = val


def run_shade(mode, groups, g, vert, lights, materials, Ia, fns, specular_fn, dtype, unlit,
              combine=None):
    """Stage "shade": apply each mesh's material at its sites (``groups`` from the lighting
    stage; none for the unlit modes) and bring the terms to the pixels. ``combine(factors,
    material, Ia, count, dtype, notes)`` applies a material to precomputed light factors (the
    groups' ``front``/``back``); groups without factors evaluate the stage functions ``fns``
    (``shade_points``). Returns (terms, notes): terms "ambient" (P, 3), "diffuse"/"specular"
    lists per light of (P, 3) or None (not computed = exactly 0), "unlit" (P, 3) for the unlit
    modes."""
    notes: list[str] = []
    if not groups and mode in ("minimal", "zbuffer"):
        notes.append(f"{mode}: unlit, no lighting computed (colour = "
                     f"{'one colour per face' if unlit == 'face' else 'material colour'})")
        return unlit_terms(g, vert, materials, unlit, dtype, len(lights)), notes
    if not lights:
        notes.append("no lights: only the ambient term")
    npix = len(g.pix)
    terms = {"ambient": np.zeros((npix, 3), dtype=dtype), "diffuse": [None] * len(lights),
             "specular": [None] * len(lights)}
    for grp in groups:
        mat = materials[int(vert.mesh_of(g.face[grp.sel][0]))]

        def at_sites(factors, normal):
            if factors is None:  # substituted stages: evaluate them as written
                return shade_points(grp.P, normal, grp.v, lights, mat, Ia, fns, dtype,
                                    specular_fn, notes)
            return combine(factors, mat, Ia, len(grp.P), dtype, notes)

        front = at_sites(grp.front, grp.n)
        back = at_sites(grp.back, -grp.n) if grp.two_sided else None
        _put_ambient(terms, grp, front, back, npix, dtype)
        _put_lights(terms, grp, front, back, npix, dtype)
        if grp.kind != "pixel":
            n_px = len(grp.bary if grp.kind == "vertex" else grp.index)
            notes.append(f"{mode}: lit {len(grp.P)} {grp.kind}s for {n_px} pixels")
    return terms, list(dict.fromkeys(notes))
