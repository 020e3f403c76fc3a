"""Stage "lighting" — where the mode shades, and what the lights do there.

The mode chooses the shading SITES, once, from a table (``SITES``):

    flat     one site per visible face (and side): its centroid, its geometric normal
    gouraud  one site per vertex of a visible face: the vertex, its normal (interpolated later)
    phong    one site per visible pixel: the G-buffer's position and interpolated normal
    (VTK's flat, ``conventions="vtk"``: every visible pixel, with its face's normal)

Only sites that reach the screen are lit (deferred shading): the G-buffer's visible faces,
vertices or pixels. Everything here depends on geometry, camera and lights — not on the material —
so a material change re-runs only the shading stage. Per site group (one per mesh on screen) the
stage keeps, depending on what the shading stage will evaluate:
- ``front`` / ``back``: the per-light factors of ``pipeline.fast.lighting`` (the default model);
- ``lights``: per light, the vectors l, h, r and the intensity I (``light_vectors``: a user's
  shader reads them, see ``pipeline.shader``);
- neither: the substituted term functions of ``pipeline.stages`` evaluate everything in ``shade``.
Two-sided lighting lights a back-facing site with -n.

Far from the world origin float32 has few digits left for l = light - P and v = eye - P: when
the G-buffer's positions are relative to an origin (``GBuffer.origin``: the eye, in float32
frames), the sites' P, the eye and the point lights are taken relative to it too — differences
formed in float64 before anything is rounded to float32.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import shade
from .interpolate import GBuffer
from .project import face_vertices
from .scene import PointLight


def distinct(ids: np.ndarray, n: int):
    """``np.unique(ids, return_inverse=True)`` for small non-negative integers (< n), without
    sorting: mark the values present, number them by a cumulative sum. O(n + len(ids)).
    Returns (sorted distinct values, index of each element's value among them, shaped like
    ``ids``)."""
    present = np.zeros(n, dtype=bool)
    present[ids.reshape(-1)] = True
    slot = np.cumsum(present) - 1
    return np.flatnonzero(present), slot.take(ids)


def view_forward(camera, local_viewer: bool):
    """The ``forward`` of ``shade.view_vector``: v = -view direction everywhere for an
    orthographic camera (it has no eye point) — except with a local viewer (VTK's shader keeps
    v = normalize(camera position - P)); else None (v towards the eye)."""
    if camera.projection == "orthographic" and not local_viewer:
        d = np.subtract(camera.target, camera.eye)
        return d / np.linalg.norm(d)
    return None


@dataclass
class SiteGroup:
    """Where one mesh's visible pixels are lit ("sites"), and how sites map back to pixels.

    - ``sel`` (S,) int64 indices into the G-buffer of this mesh's visible pixels, or slice(None)
      when this mesh is the only one on screen (then the site arrays are views, not copies).
    - ``kind``: "pixel" (phong; vtk flat), "face" (flat: one site per visible face and side),
      "vertex" (gouraud: one site per vertex of a visible face).
    - ``P``, ``n`` (K, 3) world-space site positions and unit normals (flipped for the back
      side when two-sided: "face" and "pixel" kinds); ``v`` (K, 3) unit view vectors, computed
      on demand from ``eye`` / ``forward``.
    - ``index``: None (pixel), (S,) site of each pixel (face), or (S, 3) sites of its face's
      vertices (vertex); ``bary`` (S, 3) the pixel's barycentrics (vertex kind).
    - ``flip`` (S,) bool: back-facing pixels lit with -n (two-sided lighting; the vertex kind
      lights its sites twice, with n and with -n, when any is).
    - ``front``, ``back``: per-light factors for n and -n, or None; ``lights``, ``back_lights``:
      per-light vectors (``light_vectors``) for n and -n, or None.
    - ``origin`` None, or (3,) float64: ``P`` and ``eye`` are relative to it (world axes).
    """

    sel: np.ndarray
    kind: str
    P: np.ndarray
    n: np.ndarray
    eye: tuple
    forward: np.ndarray | None
    index: np.ndarray | None = None
    bary: np.ndarray | None = None
    flip: np.ndarray | None = None
    front: list | None = None
    back: list | None = None
    lights: list | None = None
    back_lights: list | None = None
    origin: np.ndarray | None = None

    def view(self, P=None) -> np.ndarray:
        """v for the sites (or for positions ``P``, a block of them)."""
        return shade.view_vector(self.P if P is None else P, self.eye, self.forward)

    @property
    def v(self) -> np.ndarray:
        return self.view()

    @property
    def two_sided(self) -> bool:
        """Whether the vertex sites are lit a second time with -n (some pixel is a back face)."""
        return self.kind == "vertex" and bool(self.flip.any())


# -- the sites of each mode ----------------------------------------------------------------------
def pixel_sites(g: GBuffer, vert, sel, flip, dtype):
    """Phong: every visible pixel, at the G-buffer's position with its interpolated normal."""
    return "pixel", g.position[sel], _flipped(g.normal[sel], flip), {}


def face_normal_pixel_sites(g: GBuffer, vert, sel, flip, dtype):
    """VTK's flat: every visible pixel, with its face's geometric normal (computed once per
    visible face)."""
    faces, inv = distinct(g.face[sel], len(vert.faces))
    fn = np.ascontiguousarray(vert.face_normals(faces).T, dtype=g.normal.dtype)
    n = np.stack([fn[c].take(inv) for c in range(3)]).T
    return "pixel", g.position[sel], _flipped(n, flip), {}


def face_sites(g: GBuffer, vert, sel, flip, dtype):
    """Flat: one colour per face — each visible face (and side) lit once, at its centroid."""
    uniq, inv = distinct(g.face[sel] * 2 + flip, 2 * len(vert.faces))
    faces, back = uniq // 2, (uniq % 2).astype(bool)
    P = vert.world[vert.faces[faces]].mean(axis=1)
    n = vert.face_normals(faces) * np.where(back, -1.0, 1.0)[:, None]
    return "face", P, n, {"index": inv}


def vertex_sites(g: GBuffer, vert, sel, flip, dtype):
    """Gouraud: the vertices of the visible faces only (their colours are interpolated)."""
    fv = face_vertices(vert, g.face[sel])          # (3, S) vertex ids
    uv, inv = distinct(fv, len(vert.world))
    w = g.bary if g.weights is None else g.weights
    return "vertex", vert.world[uv], vert.normal[uv], {
        "index": inv.T, "bary": np.asarray(w[sel], dtype=dtype), "flip": flip}


def _flipped(n, flip):
    """n with the rows ``flip`` negated (component-major: (3, N) rows times the sign)."""
    if not flip.any():
        return n
    return (np.ascontiguousarray(n.T) * np.where(flip, -1.0, 1.0).astype(n.dtype)).T


#: Mode -> the function choosing its shading sites (the unlit modes have none).
SITES = {"flat": face_sites, "gouraud": vertex_sites, "phong": pixel_sites}
#: ... with VTK's conventions (flat = the face normal lit per pixel).
SITES_VTK = {**SITES, "flat": face_normal_pixel_sites}


# -- the stage -----------------------------------------------------------------------------------
def light_vectors(P, n, v, lights, light_vector=shade.light_vector) -> list:
    """Per light that is on (intensity and colour not 0): dict(light=i, l, h, r (K, 3) unit,
    I (K, 3) or (3,) colour x intensity x attenuation), float64; the lights that are off are
    left out. ``light_vector`` the (substitutable) l."""
    P, n, v = (np.asarray(a, dtype=np.float64) for a in (P, n, v))
    out = []
    for i, light in enumerate(lights):
        if light.intensity == 0 or not any(light.color):
            continue
        l = np.asarray(light_vector(P, light), dtype=np.float64)
        out.append({"light": i, "l": np.ascontiguousarray(np.broadcast_to(l, P.shape)),
                    "h": shade.half_vector(l, v), "r": shade.reflect(n, l),
                    "I": shade.light_intensity(P, light)})
    return out


def relative(lights, origin) -> tuple:
    """The lights as seen from ``origin``: point lights moved by -origin (float64)."""
    return tuple(replace(li, position=tuple(np.subtract(li.position, origin)))
                 if isinstance(li, PointLight) else li for li in lights)


def run_lighting(sites, g: GBuffer, vert, lights, camera, two_sided, dtype, local_viewer,
                 factors=None, vectors=False, light_vector=shade.light_vector) -> list:
    """Stage "lighting": the shading sites of every mesh on screen (``sites``: the mode's
    function from ``SITES``, None for the unlit modes) and what the shading stage needs there:
    ``factors(P, n, eye, forward, lights, dtype)`` -> per-light factors, when given; the
    vectors l, h, r, I when ``vectors`` (a shader). Returns a list of SiteGroup."""
    if sites is None:
        return []
    forward = view_forward(camera, local_viewer)
    origin, eye = g.origin, camera.eye
    if origin is not None:      # positions relative to the G-buffer's origin (see above)
        eye, lights = tuple(np.subtract(camera.eye, origin)), relative(lights, origin)
    groups = []
    n_meshes = len(vert.face_offsets) - 1
    mesh_of_pixel = vert.mesh_of(g.face) if n_meshes > 1 else None
    ids = ([0] if len(g.pix) else []) if n_meshes == 1 else np.flatnonzero(
        np.bincount(mesh_of_pixel, minlength=n_meshes))     # the meshes on screen (no sort)
    for m_id in ids:
        # One mesh on screen (the common case): a slice, so the site arrays are views.
        sel = slice(None) if len(ids) == 1 else np.flatnonzero(mesh_of_pixel == m_id)
        count = len(g.pix) if len(ids) == 1 else len(sel)
        flip = (~g.front[sel]) if two_sided else np.zeros(count, dtype=bool)
        kind, P, n, extra = sites(g, vert, sel, flip, dtype)
        if origin is not None and kind != "pixel":     # (the G-buffer's are relative already)
            P = P - origin
        grp = SiteGroup(sel, kind, P, n, eye, forward, origin=origin, **extra)
        if factors is not None:
            grp.front = factors(grp.P, grp.n, eye, forward, lights, dtype)
            if grp.two_sided:
                grp.back = factors(grp.P, -grp.n, eye, forward, lights, dtype)
        if vectors:
            v = grp.v
            grp.lights = light_vectors(grp.P, grp.n, v, lights, light_vector)
            if grp.two_sided:
                grp.back_lights = light_vectors(grp.P, -grp.n, v, lights, light_vector)
        groups.append(grp)
    return groups
