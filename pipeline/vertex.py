"""Stage 1 — vertex processing: model -> world -> view -> clip, and normals to world space.

Matrices are 4x4 float64 for column vectors (``p' = M @ p``), as in OpenGL and the lecture.
Normals are transformed by the inverse-transpose of the model matrix's 3x3 part, so that they
stay perpendicular to the surface under non-uniform scaling.

The per-vertex lighting of Gouraud shading is also "vertex work", but it depends on lights and
materials, not geometry; it lives in ``shade.py`` and is called by the shading stage, so that a
light or material change never re-runs this stage.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
import weakref

import numpy as np

from .stages_error import StageError


@dataclass
class VertexOut:
    """Outputs of the vertex stage, for the scene's concatenated vertices (all meshes, in order).

    - ``world``  (V, 3) float64 positions in world space.
    - ``normal`` (V, 3) float64 unit normals in world space (0 where the input normal was 0).
    - ``clip``   (V, 4) float64 homogeneous clip coordinates (x, y, z, w), OpenGL convention:
      a point is inside the view volume when -w <= x, y, z <= w. A transposed view of (4, V)
      storage: ``clip[:, c]`` is contiguous.
    - ``faces``  (F, 3) int64 vertex indices into the concatenated arrays (mesh offsets applied).
    - ``face_offsets`` (M + 1,) int64: faces of mesh i are ids face_offsets[i] .. [i+1] - 1;
      ``mesh_of(ids)`` gives the mesh index of faces (computed, not stored per face).
    - ``world_in``, ``normal_in`` (V, 3) float64: with a vertex shader, the positions and
      normals it was given (``world``, ``normal`` are its output); else None.
    ``face_normals(ids)`` gives unit geometric normals of faces on demand (only flat shading
    needs them, and only for visible faces). ``faces_cm`` is ``faces`` component-major.
    """

    world: np.ndarray
    normal: np.ndarray
    clip: np.ndarray
    faces: np.ndarray
    face_offsets: np.ndarray
    world_in: np.ndarray | None = None
    normal_in: np.ndarray | None = None

    @cached_property
    def faces_cm(self) -> np.ndarray:
        """(3, F) contiguous: row k holds vertex k of every face, int32 (int64 beyond 2^31
        vertices). Gathering the vertex ids of many faces from it is three 1-D gathers (~4x
        faster than gathering (F, 3) rows and transposing); made once per geometry. int32
        halves its memory (12 MB at 1M faces) and gathers from it no slower."""
        dtype = np.int32 if len(self.world) < 2**31 else np.int64
        return np.ascontiguousarray(self.faces.T, dtype=dtype)

    def mesh_of(self, ids) -> np.ndarray:
        """Index of the mesh each face id belongs to (same shape as ``ids``, int64)."""
        return np.searchsorted(self.face_offsets, ids, side="right") - 1

    def face_normals(self, ids) -> np.ndarray:
        """(N, 3) float64 world-space unit normals of faces ``ids`` from their winding
        (counter-clockwise = front); 0 for a zero-area face."""
        f = self.faces[ids]
        a, b, c = self.world[f[..., 0]], self.world[f[..., 1]], self.world[f[..., 2]]
        return normalize(np.cross(b - a, c - a))


def normalize(v: np.ndarray) -> np.ndarray:
    """Unit vectors along the last axis; zero-length vectors stay 0 (never NaN).
    One reciprocal per vector, then a multiply (cheaper than a masked 3-wide division)."""
    length = np.sqrt(np.einsum("...i,...i->...", v, v))
    inv = np.divide(1.0, length, out=np.zeros_like(length), where=length > 0)
    return v * inv[..., None]


def transform(p: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``p @ M.T`` for rows of points ``p`` (V, k) and a matrix ``M`` (j, k), never through BLAS.

    Why not ``@``: NumPy hands such products to OpenBLAS, whose threads then busy-wait on the
    other cores after every call — stealing them from whatever else the machine runs (other
    sessions of a server); ``einsum``'s own loop never calls BLAS."""
    return np.einsum("vk,jk->vj", p, M)


#: (a weak reference to world, its (3, V) copy): the last world positions made
#: component-major. A static mesh's are the same read-only array frame after frame (new values
#: are a new array), and the transposing copy was a fifth of this stage. (One tuple, replaced
#: whole: threads see one pair or the other; dropped with the mesh's array.)
_LAST_CM = (None, None)


def _component_major(world: np.ndarray) -> np.ndarray:
    """(3, V) contiguous copy of ``world`` (V, 3), reused while ``world`` is the same
    read-only array."""
    global _LAST_CM
    last = _LAST_CM
    if last[0] is not None and last[0]() is world and not world.flags.writeable:
        return last[1]
    cm = np.ascontiguousarray(world.T)
    if not world.flags.writeable:       # (a transformed mesh's positions are new each frame)
        cm.flags.writeable = False
        _LAST_CM = (weakref.ref(world, _forget_cm), cm)
    return cm


def _forget_cm(ref) -> None:
    """The mesh's array is gone: so is its copy (unless another took its place)."""
    global _LAST_CM
    if _LAST_CM[0] is ref:
        _LAST_CM = (None, None)


def clip_coordinates(world: np.ndarray, view_proj: np.ndarray) -> np.ndarray:
    """(V, 4) clip coordinates [world, 1] @ view_proj.T of world positions (V, 3), as a
    transposed view of component-major storage: row j of the (4, V) array is one coordinate of
    every vertex, contiguous, which is how the clip and project stages read it (no column
    copies there). Each row is a sum of
    three products, in this order: the same numbers as the matrix product."""
    wt = _component_major(world)
    clip_cm = np.empty((4, len(world)))
    for j in range(4):
        row = clip_cm[j]
        np.multiply(wt[0], view_proj[j, 0], out=row)
        row += wt[1] * view_proj[j, 1]
        row += wt[2] * view_proj[j, 2]
        row += view_proj[j, 3]
    return clip_cm.T


def shaded_vertices(vertex_shader, P: np.ndarray, N: np.ndarray):
    """``vertex_shader(P, N) -> (P', N')``: world positions and unit normals (V, 3) float64 in,
    displaced positions and normals out (checked: two (V, 3) arrays of finite real numbers;
    the normals renormalised). Any problem is ``StageError("vertex_shader", ...)``."""
    name = getattr(vertex_shader, "__name__", type(vertex_shader).__name__)
    try:
        out = vertex_shader(P, N)
    except Exception as exc:     # the user's bug, reported as theirs
        raise StageError("vertex_shader", f"{name} raised {type(exc).__name__}: {exc}") from exc
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise StageError("vertex_shader", f"{name} must return (P, N), two arrays")
    try:
        P2, N2 = (np.asarray(a) for a in out)
    except Exception as exc:
        raise StageError("vertex_shader", f"{name} returned something not an array") from exc
    for what, a in (("P", P2), ("N", N2)):
        if a.dtype == object or not np.issubdtype(a.dtype, np.number) or np.iscomplexobj(a):
            raise StageError("vertex_shader", f"{name} returned {what} of dtype {a.dtype}, "
                                              f"not real numbers")
        if a.shape != P.shape:
            raise StageError("vertex_shader", f"{name} returned {what} of shape {a.shape}, "
                                              f"expected {P.shape}")
        if not np.all(np.isfinite(a)):
            raise StageError("vertex_shader", f"{name} returned NaN/inf in {what}")
    return np.asarray(P2, dtype=np.float64), normalize(np.asarray(N2, dtype=np.float64))


def run_vertex(meshes, view: np.ndarray, projection: np.ndarray,
               vertex_shader=None) -> VertexOut:
    """Transform every mesh's vertices and normals; concatenate meshes in scene order; then the
    user's ``vertex_shader`` on the world positions and normals, if any."""
    world, normal, faces = [], [], []
    offset = 0
    for mesh in meshes:
        model = mesh.transform
        if np.array_equal(model, np.eye(4)):   # the common case: no copy, no arithmetic
            world.append(mesh.vertices)
            normal.append(mesh.vertex_normals)
        else:
            world.append(transform(mesh.vertices, model[:3, :3]) + model[:3, 3])
            normal_matrix = np.linalg.inv(model[:3, :3]).T  # inverse-transpose keeps n ⟂ surface
            normal.append(normalize(transform(mesh.vertex_normals, normal_matrix)))
        faces.append(mesh.faces + offset if offset else mesh.faces)
        offset += len(mesh.vertices)
    world = world[0] if len(world) == 1 else np.concatenate(world)
    # One mesh (the common case): its own read-only arrays, no copies.
    one = len(faces) == 1
    normal = normal[0] if one else np.concatenate(normal)
    world_in = normal_in = None
    if vertex_shader is not None:
        world_in, normal_in = world, normal
        world, normal = shaded_vertices(vertex_shader, world, normal)
        for a in (world, normal):
            a.flags.writeable = False
    clip = clip_coordinates(world, projection @ view)
    face_offsets = np.concatenate([[0], np.cumsum([len(f) for f in faces])]).astype(np.int64)
    return VertexOut(world=world, normal=normal, clip=clip,
                     faces=faces[0] if one else np.concatenate(faces), face_offsets=face_offsets,
                     world_in=world_in, normal_in=normal_in)
