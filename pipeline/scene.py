"""What is drawn: meshes, materials, lights, the camera and the scene that holds them.

These are plain data with validation. Every constructor checks its input and raises
``ValueError`` naming the problem, so a bad mesh or camera never reaches a stage.

Coordinate spaces (the lecture's chain): model --(mesh.transform)--> world --(camera.view)-->
view (eye at the origin, looking down -z, y up) --(camera.projection)--> clip.

Immutability is what makes the stage cache sound: ``Material``, lights and ``Camera`` are frozen
(change them by assigning a new one), and a ``Mesh`` keeps its arrays read-only and counts every
assignment to its geometry in ``mesh.version``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Largest image side `render` accepts (pixels). 8192 keeps every snapped coordinate and edge
#: function well inside exact int64 arithmetic and one frame's buffers under ~4 GB.
MAX_IMAGE_SIDE = 8192


def _vec3(value, name: str) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have 3 components, got {np.asarray(value).shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {tuple(arr)}")
    return tuple(float(c) for c in arr)


def _color(value, name: str) -> tuple[float, float, float]:
    rgb = _vec3(value, name)
    if min(rgb) < 0:
        raise ValueError(f"{name} must not be negative, got {rgb}")
    return rgb


def _nonneg(value, name: str) -> float:
    x = float(value)
    if not math.isfinite(x) or x < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return x


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.ascontiguousarray(arr)
    arr.flags.writeable = False
    return arr


def _g(v, digits: int = 6) -> str:
    """A number or a vector as short text for reprs: ``0.5``, ``(1, -1, 0.57735)``."""
    if np.ndim(v) == 0:
        return f"{float(v):.{digits}g}"
    return "(" + ", ".join(f"{float(c):.{digits}g}" for c in v) + ")"


def _fields_repr(obj, names) -> str:
    return f"{type(obj).__name__}(" + ", ".join(f"{k}={_g(getattr(obj, k))}" for k in names) + ")"


# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Material:
    """Phong material. ``color`` is C_d (also used as the ambient colour C_a, as VTK does);
    ``specular_color`` is C_s. ``ka``, ``kd``, ``ks`` are the lecture's coefficients (>= 0) and
    ``n`` the specular exponent (>= 0; 0 makes the highlight uniform where lit)."""

    color: tuple = (0.8, 0.8, 0.8)
    ka: float = 0.1
    kd: float = 0.7
    ks: float = 0.3
    n: float = 32.0
    specular_color: tuple = (1.0, 1.0, 1.0)

    def __post_init__(self):
        object.__setattr__(self, "color", _color(self.color, "Material.color"))
        object.__setattr__(self, "specular_color",
                           _color(self.specular_color, "Material.specular_color"))
        for name in ("ka", "kd", "ks", "n"):
            object.__setattr__(self, name, _nonneg(getattr(self, name), f"Material.{name}"))

    def __repr__(self):  # (the specular colour only when it is not white, the default)
        white = self.specular_color == (1.0, 1.0, 1.0)
        return _fields_repr(self, ("color", "ka", "kd", "ks", "n")
                            + (() if white else ("specular_color",)))


@dataclass(frozen=True)
class DirectionalLight:
    """A light at infinity. ``direction`` is the way the light TRAVELS (from the light into the
    scene), like VTK's position -> focal point; the lecture's l is its negation, normalised.
    Radiance reaching every point: ``intensity * color``."""

    direction: tuple = (0.0, 0.0, -1.0)
    color: tuple = (1.0, 1.0, 1.0)
    intensity: float = 1.0

    def __post_init__(self):
        d = np.asarray(_vec3(self.direction, "DirectionalLight.direction"))
        norm = float(np.linalg.norm(d))
        if norm < 1e-12:
            raise ValueError("DirectionalLight.direction must not be the zero vector")
        object.__setattr__(self, "direction", tuple(float(c) for c in d / norm))
        object.__setattr__(self, "color", _color(self.color, "DirectionalLight.color"))
        object.__setattr__(self, "intensity", _nonneg(self.intensity, "DirectionalLight.intensity"))

    def __repr__(self):
        return _fields_repr(self, ("direction", "color", "intensity"))

    @property
    def rgb(self) -> np.ndarray:
        """I_i as an RGB triple: intensity * color, shape (3,), float64."""
        return self.intensity * np.asarray(self.color)


@dataclass(frozen=True)
class PointLight:
    """A local light at ``position`` (world space) radiating equally in all directions.
    ``attenuation`` = (a0, a1, a2) scales it by 1 / (a0 + a1 d + a2 d^2); the default (1, 0, 0)
    is no fall-off, as in the lecture and in VTK."""

    position: tuple = (0.0, 0.0, 5.0)
    color: tuple = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    attenuation: tuple = (1.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "position", _vec3(self.position, "PointLight.position"))
        object.__setattr__(self, "color", _color(self.color, "PointLight.color"))
        object.__setattr__(self, "intensity", _nonneg(self.intensity, "PointLight.intensity"))
        att = _color(self.attenuation, "PointLight.attenuation")
        if att == (0.0, 0.0, 0.0):
            raise ValueError("PointLight.attenuation must not be all zero")
        object.__setattr__(self, "attenuation", att)

    def __repr__(self):
        names = ("position", "color", "intensity")
        return _fields_repr(self, names + (("attenuation",) if self.attenuation != (1, 0, 0)
                                           else ()))

    @property
    def rgb(self) -> np.ndarray:
        """I_i as an RGB triple: intensity * color, shape (3,), float64 (before attenuation)."""
        return self.intensity * np.asarray(self.color)


# --------------------------------------------------------------------------------------------
_GEOMETRY = ("vertices", "faces", "normals", "transform")


class Mesh:
    """A triangle mesh in model space.

    - ``vertices`` (V, 3) float64, model space.
    - ``faces`` (F, 3) int64 indices into vertices, counter-clockwise seen from the outside (the
      front side). Polygon faces given as (F, k) are fan-triangulated.
    - ``normals`` (V, 3) float64 unit per-vertex normals in model space, or None: then they are the
      area-weighted average of the adjacent face normals.
    - ``transform`` (4, 4) float64 model -> world matrix (column vectors), identity by default.
    - ``material`` a ``Material``; assigning a new one re-runs shading only.

    The arrays are stored read-only; assigning any of them bumps ``version`` so that the stage cache
    knows the geometry changed.
    """

    def __init__(self, vertices, faces, normals=None, material: Material | None = None,
                 transform=None, name: str = "mesh"):
        self.name = str(name)
        self.version = 0
        self.vertices = vertices
        self.faces = faces
        self.normals = normals
        self.transform = transform
        self.material = Material() if material is None else material

    # Validation lives in __setattr__ so that later assignments are checked too.
    def __setattr__(self, key, value):
        if key == "vertices":
            v = np.asarray(value, dtype=np.float64)
            if v.ndim != 2 or v.shape[1] != 3:
                raise ValueError(f"mesh vertices must have shape (V, 3), got {v.shape}")
            if len(v) == 0:
                raise ValueError("mesh is empty: it has no vertices")
            bad = ~np.isfinite(v).all(axis=1)
            if bad.any():
                raise ValueError(f"mesh vertices must be finite: {int(bad.sum())} vertices hold "
                                 f"NaN or inf (first: vertex {int(np.argmax(bad))})")
            value = _readonly(v)
        elif key == "faces":
            f = np.asarray(value)
            if f.ndim != 2 or f.shape[1] < 3:
                raise ValueError(f"mesh faces must have shape (F, 3) (or (F, k>=3) polygons), "
                                 f"got {f.shape}")
            if len(f) == 0:
                raise ValueError("mesh is empty: it has no faces")
            if not np.issubdtype(f.dtype, np.integer):
                if not np.all(np.isfinite(f)) or np.any(f != np.round(f)):
                    raise ValueError("mesh faces must hold integer vertex indices")
            f = f.astype(np.int64)
            if f.shape[1] > 3:  # fan triangulation of convex polygons: (0, i, i+1)
                k = f.shape[1]
                f = np.concatenate([f[:, [0, i, i + 1]] for i in range(1, k - 1)], axis=0)
            nv = len(self.__dict__.get("vertices", ()))
            if f.min() < 0 or f.max() >= nv:
                raise ValueError(f"mesh face indices out of range: must be in [0, {nv - 1}], "
                                 f"found {int(f.min())}..{int(f.max())}")
            value = _readonly(f)
        elif key == "normals":
            if value is not None:
                n = np.asarray(value, dtype=np.float64)
                nv = len(self.__dict__["vertices"])
                if n.shape != (nv, 3):
                    raise ValueError(f"mesh normals must have shape ({nv}, 3), got {n.shape}")
                if not np.all(np.isfinite(n)):
                    raise ValueError("mesh normals must be finite")
                value = _readonly(n)
        elif key == "transform":
            t = np.eye(4) if value is None else np.asarray(value, dtype=np.float64)
            if t.shape != (4, 4) or not np.all(np.isfinite(t)):
                raise ValueError(f"mesh transform must be a finite 4x4 matrix, got {t.shape}")
            if abs(np.linalg.det(t[:3, :3])) < 1e-300:
                raise ValueError("mesh transform is singular (its 3x3 part has determinant 0)")
            value = _readonly(t)
        elif key == "material":
            if not isinstance(value, Material):
                raise ValueError(f"mesh material must be a Material, got {type(value).__name__}")
        object.__setattr__(self, key, value)
        if key in _GEOMETRY and "version" in self.__dict__:
            object.__setattr__(self, "version", self.version + 1)

    @property
    def vertex_normals(self) -> np.ndarray:
        """(V, 3) float64 model-space unit normals: the given ones, or area-weighted face normals
        averaged at each vertex (a vertex no face touches, or whose faces cancel, gets 0)."""
        if self.normals is not None:
            return self.normals
        cached = self.__dict__.get("_auto_normals")
        if cached is not None and cached[0] == self.version:
            return cached[1]
        v, f = self.vertices, self.faces
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # length = 2 * area
        acc = np.zeros_like(v)
        for k in range(3):
            np.add.at(acc, f[:, k], fn)
        length = np.linalg.norm(acc, axis=1, keepdims=True)
        normals = _readonly(np.divide(acc, length, out=np.zeros_like(acc), where=length > 0))
        object.__setattr__(self, "_auto_normals", (self.version, normals))
        return normals

    @classmethod
    def from_trimesh(cls, tm, material: Material | None = None, name: str | None = None) -> "Mesh":
        """From a ``trimesh.Trimesh`` (a ``trimesh.Scene`` is flattened into one mesh)."""
        import trimesh  # optional dependency, only for loading

        if isinstance(tm, trimesh.Scene):
            geoms = [g for g in tm.dump() if isinstance(g, trimesh.Trimesh)]
            if not geoms:
                raise ValueError("the file holds no triangle mesh")
            tm = trimesh.util.concatenate(geoms)
        if not isinstance(tm, trimesh.Trimesh):
            raise ValueError(f"the file holds a {type(tm).__name__}, not a triangle mesh")
        return cls(np.array(tm.vertices), np.array(tm.faces), material=material,
                   name=name or "mesh")

    @classmethod
    def load(cls, path, material: Material | None = None) -> "Mesh":
        """Any format trimesh reads (PLY, OBJ, STL, OFF, GLB, ...). Raises ValueError naming the
        file if it is missing, unreadable or holds no triangles."""
        import trimesh

        p = Path(path)
        if not p.is_file():
            raise ValueError(f"mesh file not found: {p}")
        try:
            tm = trimesh.load(str(p), process=False)
        except Exception as exc:  # trimesh raises many kinds; the user needs the file name
            raise ValueError(f"cannot read mesh file {p.name}: {exc}") from exc
        try:
            return cls.from_trimesh(tm, material=material, name=p.stem)
        except ValueError as exc:
            raise ValueError(f"mesh file {p.name}: {exc}") from exc

    def __repr__(self):
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        moved = "" if np.array_equal(self.transform, np.eye(4)) else ", transformed"
        return (f"Mesh({self.name!r}: {len(self.vertices)} vertices, {len(self.faces)} "
                f"triangles, normals {'given' if self.normals is not None else 'from faces'}, "
                f"model box {_g(lo, 3)}..{_g(hi, 3)}{moved}; {self.material!r})")


# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Camera:
    """A pinhole (perspective) or orthographic camera.

    ``fov`` is the VERTICAL field of view in degrees (perspective); ``height`` is the height of the
    view volume in world units (orthographic). ``near`` and ``far`` are positive distances along
    the view direction. Build one with ``Camera.look_at`` or ``Camera.orthographic``.
    """

    eye: tuple
    target: tuple
    up: tuple = (0.0, 1.0, 0.0)
    fov: float = 30.0
    near: float = 0.1
    far: float = 100.0
    projection: str = "perspective"
    height: float = 2.0

    def __post_init__(self):
        eye = np.asarray(_vec3(self.eye, "Camera.eye"))
        target = np.asarray(_vec3(self.target, "Camera.target"))
        up = np.asarray(_vec3(self.up, "Camera.up"))
        for k, v in (("eye", eye), ("target", target), ("up", up)):
            object.__setattr__(self, k, tuple(float(c) for c in v))
        d = target - eye
        if np.linalg.norm(d) <= 1e-12 * max(1.0, np.abs(eye).max()):
            raise ValueError("Camera: eye == target, the view direction is undefined")
        if np.linalg.norm(up) == 0:
            raise ValueError("Camera: up must not be the zero vector")
        s = np.linalg.norm(np.cross(d / np.linalg.norm(d), up / np.linalg.norm(up)))
        if s < 1e-9:
            raise ValueError("Camera: up is parallel to the view direction (target - eye)")
        if self.projection not in ("perspective", "orthographic"):
            raise ValueError(f"Camera.projection must be 'perspective' or 'orthographic', "
                             f"got {self.projection!r}")
        near, far = float(self.near), float(self.far)
        if not (math.isfinite(near) and near > 0):
            raise ValueError(f"Camera: near must be > 0, got {self.near!r}")
        if not (math.isfinite(far) and far > near):
            raise ValueError(f"Camera: far must be > near ({near}), got {self.far!r}")
        fov = float(self.fov)
        if self.projection == "perspective" and not (0 < fov < 180):
            raise ValueError(f"Camera: fov must be in (0, 180) degrees, got {self.fov!r}")
        height = float(self.height)
        if not (math.isfinite(height) and height > 0):
            raise ValueError(f"Camera: orthographic height must be > 0, got {self.height!r}")
        object.__setattr__(self, "near", near)
        object.__setattr__(self, "far", far)
        object.__setattr__(self, "fov", fov)
        object.__setattr__(self, "height", height)

    @classmethod
    def look_at(cls, eye, target, up=(0.0, 1.0, 0.0), fov=30.0, near=0.1, far=100.0) -> "Camera":
        return cls(eye=eye, target=target, up=up, fov=fov, near=near, far=far)

    @classmethod
    def orthographic(cls, eye, target, up=(0.0, 1.0, 0.0), height=2.0, near=0.1,
                     far=100.0) -> "Camera":
        return cls(eye=eye, target=target, up=up, near=near, far=far,
                   projection="orthographic", height=height)

    def view_matrix(self) -> np.ndarray:
        """(4, 4) float64 world -> view: the standard look-at (eye at origin, looking down -z)."""
        eye, target, up = (np.asarray(a) for a in (self.eye, self.target, self.up))
        f = target - eye
        f /= np.linalg.norm(f)
        s = np.cross(f, up)
        s /= np.linalg.norm(s)
        u = np.cross(s, f)
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = s, u, -f
        m[:3, 3] = -m[:3, :3] @ eye
        return m

    def projection_matrix(self, aspect: float) -> np.ndarray:
        """(4, 4) float64 view -> clip, OpenGL convention: after the divide, the visible volume is
        x, y, z in [-1, 1], z = -1 at the near plane. ``aspect`` = width / height."""
        n, f = self.near, self.far
        m = np.zeros((4, 4))
        if self.projection == "perspective":
            t = 1.0 / math.tan(math.radians(self.fov) / 2)
            m[0, 0], m[1, 1] = t / aspect, t
            m[2, 2], m[2, 3] = -(f + n) / (f - n), -2 * f * n / (f - n)
            m[3, 2] = -1.0
        else:
            half_h = self.height / 2
            m[0, 0], m[1, 1] = 1 / (half_h * aspect), 1 / half_h
            m[2, 2], m[2, 3] = -2 / (f - n), -(f + n) / (f - n)
            m[3, 3] = 1.0
        return m


# --------------------------------------------------------------------------------------------
@dataclass(eq=False)
class Scene:
    """Meshes, lights, the ambient light I_a (RGB) and the background colour (linear RGB).

    ``meshes`` and ``lights`` are ordinary lists: append, remove or replace items freely. Meshes
    are drawn in list order, and their faces are numbered consecutively in that order (the
    ``Frame.face`` ids).
    """

    meshes: list = field(default_factory=list)
    lights: list = field(default_factory=list)
    ambient: tuple = (1.0, 1.0, 1.0)
    background: tuple = (0.0, 0.0, 0.0)

    def __repr__(self):
        tris = sum(len(m.faces) for m in self.meshes if isinstance(m, Mesh))
        return (f"Scene({len(self.meshes)} mesh{'es' if len(self.meshes) != 1 else ''}, {tris} "
                f"triangles, {len(self.lights)} light{'s' if len(self.lights) != 1 else ''}, "
                f"ambient {_g(self.ambient)}, background {_g(self.background)})")

    def __str__(self):
        """One line per mesh (with its face ids, as ``Frame.face`` numbers them) and light."""
        first = self.face_offsets if all(isinstance(m, Mesh) for m in self.meshes) else None
        out = [repr(self)]
        for i, m in enumerate(self.meshes):
            if first is None or not isinstance(m, Mesh):
                out.append(f"  meshes[{i}] {m!r}")
                continue
            moved = "" if np.array_equal(m.transform, np.eye(4)) else ", transformed"
            out.append(f"  meshes[{i}] {m.name!r}: faces {first[i]}..{first[i + 1] - 1} "
                       f"({len(m.faces)} triangles, {len(m.vertices)} vertices{moved}), "
                       f"{m.material!r}")
        out += [f"  lights[{i}] {light!r}" for i, light in enumerate(self.lights)]
        return "\n".join(out)

    def _repr_pretty_(self, p, cycle):  # IPython / Jupyter: the long form
        p.text(repr(self) if cycle else str(self))

    def validate(self) -> None:
        """Raise ValueError naming the first bad item (called by ``render``)."""
        if not self.meshes:
            raise ValueError("scene has no meshes")
        for i, m in enumerate(self.meshes):
            if not isinstance(m, Mesh):
                raise ValueError(f"scene.meshes[{i}] is a {type(m).__name__}, not a Mesh")
        for i, light in enumerate(self.lights):
            if not isinstance(light, (DirectionalLight, PointLight)):
                raise ValueError(f"scene.lights[{i}] is a {type(light).__name__}, "
                                 f"not a DirectionalLight or PointLight")
        self.ambient = _color(self.ambient, "Scene.ambient")
        self.background = _color(self.background, "Scene.background")

    @property
    def face_offsets(self) -> np.ndarray:
        """(M + 1,) int64: faces of mesh i are ids face_offsets[i] .. face_offsets[i+1] - 1."""
        return np.concatenate([[0], np.cumsum([len(m.faces) for m in self.meshes])]).astype(np.int64)
