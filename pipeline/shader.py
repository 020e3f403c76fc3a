"""Programmable shading: a user's fragment shader, run where the mode shades.

    def fragment(s):                      # s: ShadingSites, the sites of ONE mesh
        return rgb                        # (K, 3) linear RGB, one colour per site

    frame = render(scene, camera, "phong", (W, H), shader=fragment)

The engine calls ``fragment`` once per mesh on screen, with whole arrays (vectorised: never per
pixel), at the mode's shading sites (``lighting.SITES``):

    flat     s.kind == "face"    K = visible faces (and sides); the colour fills the face
    gouraud  s.kind == "vertex"  K = vertices of visible faces; colours interpolated per pixel
    phong    s.kind == "pixel"   K = visible pixels
    (``conventions="vtk"`` flat: s.kind == "pixel", n the face normal — VTK lights flat per pixel)

then clamps the colour to [0, 1] as for the built-in model. The unlit modes (minimal, zbuffer)
have no shading sites: ``render`` refuses a shader there (ValueError).

Every array in ``s`` is float64 world space, exactly the vectors the built-in lighting uses:
``n`` flipped to -n for a back face with two-sided lighting (``conventions="vtk"`` or
``two_sided=True``; a Gouraud mesh with back faces on screen then has its vertices twice, once
with n and once with -n), ``v`` = -view direction for an orthographic camera without a local
viewer (VTK always uses the local viewer normalize(eye - P)). ``s`` holds only arrays, floats,
strings and the ``Material``, so it can be sent to another process and rebuilt there.

``lecture_model`` is the lecture's model written as a shader: it gives the built-in image
(``specular="blinn"``) to rounding (tests check 1e-12).

With a shader, the substituted term functions of ``overrides`` (ambient, diffuse, specular)
are not called — the shader is the model; a substituted ``light_vector`` still gives ``l``.

The shader's result is checked — a tuple or array of real numbers (at most 3K of them, counted
before anything converts it), shape (K, 3), finite — and every problem, an exception inside the
shader included, raises ``StageError`` with stage "shader".
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .returned import as_numbers
from .scene import Material
from .shade import power, to_pixels
from .stages_error import StageError


@dataclass(frozen=True)
class SiteLight:
    """One light that is on, at the K sites (float64, world space).

    - ``l`` (K, 3) unit vector from the site towards the light;
    - ``h`` (K, 3) unit half vector normalize(l + v) (0 where l = -v);
    - ``r`` (K, 3) l mirrored about n: 2 (n·l) n - l (unit);
    - ``I`` (K, 3) or (3,) the light's colour x intensity x attenuation at the sites (a point
      light with attenuation: (K, 3); otherwise the same at every site: (3,)).
    """

    l: np.ndarray
    h: np.ndarray
    r: np.ndarray
    I: np.ndarray


@dataclass(frozen=True)
class ShadingSites:
    """The shading sites of one mesh, the input of a fragment shader (all float64).

    - ``kind``: "face" (flat), "vertex" (gouraud) or "pixel" (phong; vtk flat): where it runs.
    - ``P`` (K, 3) world-space positions: face centroids, vertices or the visible pixels'
      surface points.
    - ``n`` (K, 3) world-space unit normals as the built-in lighting uses them (face normal,
      vertex normal, interpolated normal; -n for a two-sided back face).
    - ``v`` (K, 3) unit vectors from the site towards the eye.
    - ``lights``: tuple of ``SiteLight``, one per light that is on (intensity and colour not 0),
      in the scene's order.
    - ``material``: the mesh's ``Material`` (``ka, kd, ks, n, color, specular_color``).
    - ``ambient`` (3,) the scene's ambient light I_a.
    """

    kind: str
    P: np.ndarray
    n: np.ndarray
    v: np.ndarray
    lights: tuple
    material: Material
    ambient: np.ndarray

    def __len__(self):
        return len(self.P)


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def lecture_model(s: ShadingSites) -> np.ndarray:
    """The lecture's model as a shader: k_a I_a C + sum_i [k_d I_i C max(0, n·l_i)
    + k_s I_i C_s max(0, n·h_i)^n] (Blinn-Phong), the highlight gated by n·l > 0."""
    m = s.material
    C, Cs = np.asarray(m.color), np.asarray(m.specular_color)
    rgb = np.broadcast_to(m.ka * s.ambient * C, s.P.shape).copy()
    for light in s.lights:
        nl = _dot(s.n, light.l)
        rgb += m.kd * np.maximum(nl, 0)[:, None] * (C * light.I)
        spec = np.where(nl > 0, power(_dot(s.n, light.h), m.n), 0.0)
        rgb += m.ks * spec[:, None] * (Cs * light.I)
    return rgb


# -- what the engine does with a shader ----------------------------------------------------------
def name_of(shader) -> str:
    """The shader's name for messages (its function name, else its type)."""
    return getattr(shader, "__name__", type(shader).__name__)


def checked_call(shader, s: ShadingSites) -> np.ndarray:
    """``shader(s)`` as (K, 3) float64, or StageError("shader", ...) saying what is wrong."""
    name, K = name_of(shader), len(s.P)
    try:
        out = shader(s)
    except Exception as exc:  # the user's bug, reported as theirs
        raise StageError("shader", f"{name} raised {type(exc).__name__}: {exc}") from exc
    arr = as_numbers(out, "shader", 3 * K, name, "real numbers")  # checked before anything converts it
    if arr.shape != (K, 3):
        raise StageError("shader", f"{name} returned shape {arr.shape}, expected ({K}, 3): one "
                                   f"RGB colour per {s.kind} site")
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        raise StageError("shader", f"{name} returned {int((~np.isfinite(arr)).sum())} NaN/inf "
                                   f"values")
    return arr


def sites_of(grp, material, Ia) -> ShadingSites:
    """The ShadingSites of a lighting-stage site group (``lighting.SiteGroup`` with its
    ``lights`` vectors): for a two-sided Gouraud group, the sites lit with n then with -n."""
    P = np.asarray(grp.P, dtype=np.float64)
    if grp.origin is not None:                  # (float32 frames: relative to the eye)
        P = P + grp.origin
    n = np.asarray(grp.n, dtype=np.float64)
    v = np.asarray(grp.v, dtype=np.float64)
    per_light = grp.lights
    if grp.two_sided:
        P, n, v = np.concatenate([P, P]), np.concatenate([n, -n]), np.concatenate([v, v])
        per_light = [{k: (np.concatenate([a[k], b[k]]) if np.ndim(a[k]) == 2 else a[k])
                      for k in ("l", "h", "r", "I")} for a, b in zip(grp.lights,
                                                                       grp.back_lights)]
    lights = tuple(SiteLight(*(np.asarray(d[k], dtype=np.float64) for k in ("l", "h", "r", "I")))
                   for d in per_light)
    return ShadingSites(grp.kind, P, n, v, lights, material, np.asarray(Ia, dtype=np.float64))


def run_shader(shader, groups, g, vert, lights, materials, Ia):
    """Stage "shade" with a shader: at every group's sites, ``shader(ShadingSites)``, then the
    colours brought to the pixels (``shade.to_pixels``: per face, interpolated per vertex).
    Returns (terms, notes): terms "shader" (P, 3) float64 unclamped, the built-in "ambient"
    (zero) and per-light terms (None: not computed), and "shader_sites": per group
    (group, ShadingSites, (K, 3) output) for the Frame and ``explain``."""
    npix = len(g.pix)
    out = np.zeros((npix, 3))
    per_site = []
    for grp in groups:
        mat = materials[int(vert.mesh_of(g.face[grp.sel][0]))]
        s = sites_of(grp, mat, Ia)
        rgb = checked_call(shader, s)
        k = len(grp.P)
        front, back = (rgb[:k], rgb[k:]) if grp.two_sided else (rgb, None)
        out[grp.sel] = to_pixels(grp, front, back)
        per_site.append((grp, s, rgb))
    notes = [f"shader {name_of(shader)}: ran at "
             + ", ".join(f"{len(s.P)} {s.kind} sites" for _, s, _ in per_site)
             + "; the built-in terms (ambient, diffuse, specular) were not computed"]
    terms = {"ambient": np.zeros((npix, 3)), "diffuse": [None] * len(lights),
             "specular": [None] * len(lights), "shader": out, "shader_sites": per_site}
    return terms, notes

