"""Per-session state of the lesson app: one ``LessonState`` per browser session.

It owns its own ``Scene`` (never shared), so the engine's stage cache — which lives on the Scene
object — makes a shading-only change (k_a, k_d, k_s, n, I_a) re-run only the shade stage, and two
users never see each other's settings. The state is plain Python (no Panel), so tests and the
benchmark drive it directly, and the check answers are computed with the same code.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline import Camera, DirectionalLight, Material, PointLight, Scene, render

from .lessons import Lesson, LessonError, mesh_path


@dataclass
class LightSpec:
    """One light as the UI edits it. ``vector`` is the direction of travel (directional) or the
    position (point), world space; ``on`` False keeps it in the list but out of the scene."""

    type: str = "directional"
    vector: tuple = (1.0, -1.0, -1.0)
    color: tuple = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    on: bool = True

    def light(self):
        """The engine light (raises ValueError on a zero direction etc.); a light that is off
        is the same light with intensity 0 (it keeps its place, and so its number, in the
        scene's list; the engine computes nothing for it and says so)."""
        intensity = self.intensity if self.on else 0.0
        if self.type == "point":
            return PointLight(position=self.vector, color=self.color, intensity=intensity)
        return DirectionalLight(direction=self.vector, color=self.color, intensity=intensity)

    @classmethod
    def from_light(cls, light, on=True):
        if isinstance(light, PointLight):
            return cls("point", light.position, light.color, light.intensity, on)
        return cls("directional", light.direction, light.color, light.intensity, on)

    @classmethod
    def from_dict(cls, d: dict):
        vec = d["position"] if d["type"] == "point" else d["direction"]
        return cls(d["type"], tuple(vec), tuple(d["color"]), float(d["intensity"]),
                   bool(d.get("on", True)))


def build_lesson_scene(scene_name: str, tessellation=None, eye=None):
    """(Scene, Camera) for a lesson's ``scene`` value: a catalog name or ``mesh:<file>``."""
    from explorer.scenes import build_scene

    if scene_name.startswith("mesh:"):
        return build_scene(str(mesh_path(scene_name[5:])), tessellation=tessellation, eye=eye)
    return build_scene(scene_name, tessellation=tessellation, eye=eye)


#: Uploaded mesh files: at most this many bytes and triangles (the server must stay responsive).
MAX_UPLOAD_BYTES = 20_000_000
MAX_UPLOAD_FACES = 1_000_000
UPLOAD_SUFFIXES = (".ply", ".obj", ".stl", ".off")


def mesh_from_upload(filename: str, data: bytes):
    """A ``Mesh`` from the bytes of an uploaded file (never written to disk; the name only picks
    the format). Normalised to the unit sphere. Raises LessonError with a clear message."""
    import io
    from pathlib import PurePath

    import trimesh

    from explorer.scenes import normalized
    from pipeline import Mesh

    suffix = PurePath(str(filename)).suffix.lower()
    if suffix not in UPLOAD_SUFFIXES:
        raise LessonError(f"upload {filename!r}: use a {', '.join(UPLOAD_SUFFIXES)} file")
    if not data:
        raise LessonError(f"upload {filename!r}: the file is empty")
    if len(data) > MAX_UPLOAD_BYTES:
        raise LessonError(f"upload {filename!r}: larger than {MAX_UPLOAD_BYTES // 10**6} MB")
    try:
        tm = trimesh.load(io.BytesIO(data), file_type=suffix[1:], process=False)
        mesh = Mesh.from_trimesh(tm, name=PurePath(str(filename)).stem[:40] or "upload")
    except Exception as exc:  # trimesh and the Mesh checks raise many kinds
        raise LessonError(f"cannot read {filename!r} as a {suffix[1:].upper()} mesh: "
                          f"{exc}") from None
    if len(mesh.faces) > MAX_UPLOAD_FACES:
        raise LessonError(f"upload {filename!r}: {len(mesh.faces)} triangles, at most "
                          f"{MAX_UPLOAD_FACES} allowed")
    return normalized(mesh)


def orbit_eye(target, distance, azimuth, elevation):
    """Camera position (3,) float64 world space on a sphere around ``target``: ``azimuth`` about
    +y from +z, ``elevation`` above the xz plane, both in degrees."""
    a, e = math.radians(azimuth), math.radians(elevation)
    return (target[0] + distance * math.cos(e) * math.sin(a),
            target[1] + distance * math.sin(e),
            target[2] + distance * math.cos(e) * math.cos(a))


def eye_to_orbit(eye, target):
    """(distance, azimuth, elevation) of ``eye`` around ``target`` (inverse of orbit_eye)."""
    d = np.subtract(eye, target)
    r = float(np.linalg.norm(d))
    return r, math.degrees(math.atan2(d[0], d[2])), math.degrees(math.asin(np.clip(d[1] / r, -1, 1)))


@dataclass
class LessonState:
    """Everything one session's view depends on. Change fields, then call ``render()``.

    - ``scene_name``: catalog name or ``mesh:<file>``; ``tessellation``.
    - ``mode``, ``specular``, ``unlit``: render options.
    - ``material``: the ``Material`` applied to every mesh (k_a, k_d, k_s, n, colours).
    - ``lights``: list of ``LightSpec``; ``ambient``: I_a (RGB).
    - ``distance``, ``azimuth``, ``elevation`` (degrees): camera orbit around ``target``;
      ``fov`` vertical degrees; ``size`` square image side in pixels.
    """

    scene_name: str = "sphere"
    tessellation: int | None = None
    mode: str = "phong"
    specular: str = "blinn"
    unlit: str = "material"
    material: Material = field(default_factory=Material)
    lights: list = field(default_factory=list)
    ambient: tuple = (1.0, 1.0, 1.0)
    target: tuple = (0.0, 0.0, 0.0)
    distance: float = 4.0
    azimuth: float = 0.0
    elevation: float = 0.0
    fov: float = 30.0
    size: int = 384
    near: float = 0.1
    far: float = 100.0
    upload: object = None  # the uploaded Mesh, shown when scene_name == "upload"
    _scene: Scene | None = None
    _ref_scene: Scene | None = None
    _scene_key: tuple | None = None
    frame: object = None
    render_ms: float = 0.0

    # -- building ----------------------------------------------------------------------------
    @classmethod
    def from_lesson(cls, lesson: Lesson, **overrides) -> "LessonState":
        """The state a lesson opens with; ``overrides`` replace setup keys (probe overrides)."""
        setup = dict(lesson.setup)
        setup.update(overrides)
        return cls.from_setup(setup)

    @classmethod
    def from_setup(cls, setup: dict) -> "LessonState":
        st = cls(scene_name=setup["scene"], tessellation=setup.get("tessellation"),
                 mode=setup["mode"], specular=setup["specular"], unlit=setup["unlit"],
                 ambient=tuple(setup["ambient"]), fov=float(setup["fov"]),
                 size=int(setup["size"]))
        scene, cam = st._build_scene(eye=setup.get("eye"))
        st.distance, st.azimuth, st.elevation = eye_to_orbit(cam.eye, cam.target)
        st.target, st.near, st.far = cam.target, cam.near, cam.far
        base = scene.meshes[0].material
        mat = dict(setup.get("material", {}))
        for k in ("color", "specular_color"):
            if k in mat:
                mat[k] = tuple(mat[k])
        st.material = replace(base, **mat)
        if "lights" in setup:
            st.lights = [LightSpec.from_dict(d) for d in setup["lights"]]
        else:
            st.lights = [LightSpec.from_light(li) for li in scene.lights]
        return st

    def _build_scene(self, eye=None):
        try:
            if self.scene_name == "upload":
                if self.upload is None:
                    raise LessonError("no mesh has been uploaded")
                from explorer.scenes import lit_scene
                mesh = self.upload
                mesh.material = Material()
                scene, cam = lit_scene([mesh], None, eye if eye is not None else (0.0, 0.0, 4.0))
            else:
                scene, cam = build_lesson_scene(self.scene_name, self.tessellation, eye)
        except LessonError:
            raise
        except ValueError as exc:
            raise LessonError(f"scene {self.scene_name!r}: {exc}") from None
        self._scene = scene
        self._scene_key = (self.scene_name, self.tessellation, id(self.upload))
        self._mesh_materials = [m.material for m in scene.meshes]
        return scene, cam

    # -- the scene and camera as the engine sees them ----------------------------------------
    @property
    def scene(self) -> Scene:
        """This session's Scene, updated in place (so the stage cache stays valid)."""
        if self._scene is None or self._scene_key != (self.scene_name, self.tessellation,
                                                       id(self.upload)):
            self._build_scene()
        s = self._scene
        # The overlap scene keeps one colour per mesh; the lesson's material keeps those colours
        # unless it sets a colour itself.
        for m, own in zip(s.meshes, self._mesh_materials):
            mat = self.material if len(s.meshes) == 1 else replace(self.material, color=own.color)
            if m.material != mat:
                m.material = mat
        # every light, those that are off too (intensity 0): light i of the page is light i of
        # the engine, its buffers diffuse[i] / specular[i] and the inspector's "light i"
        lights = [li.light() for li in self.lights]
        if s.lights != lights:
            s.lights[:] = lights
        ambient = tuple(float(c) for c in self.ambient)
        if s.ambient != ambient:
            s.ambient = ambient
        return s

    @property
    def camera(self) -> Camera:
        eye = orbit_eye(self.target, self.distance, self.azimuth, self.elevation)
        up = (0.0, 1.0, 0.0) if abs(self.elevation) < 89.9 else (0.0, 0.0, -1.0)
        return Camera.look_at(eye, self.target, up=up, fov=self.fov, near=self.near, far=self.far)

    def render(self, conventions: str = "textbook", size: int | None = None):
        """Render with the current settings; keeps ``frame`` and ``render_ms`` (textbook only)."""
        side = int(size or self.size)
        t0 = time.perf_counter()
        frame = render(self.scene, self.camera, mode=self.mode, size=(side, side),
                       specular=self.specular, unlit=self.unlit, conventions=conventions)
        if conventions == "textbook" and size is None:
            self.frame, self.render_ms = frame, (time.perf_counter() - t0) * 1e3
        return frame

    def reference(self):
        """The PyVista/VTK reference of the current settings and the engine's frame rendered
        with ``conventions="vtk"`` for a like-for-like diff: (RefResult, Frame)."""
        from explorer.reference import reference_render

        side = (self.size, self.size)
        s = self.scene
        ref = reference_render(s, self.camera, mode=self.mode, size=side)
        # The stage cache keeps the last two keys per stage; rendering the vtk-conventions frame
        # from the main Scene would compete with the user's own switches (mode, camera) for
        # those slots. A second Scene holding the same meshes has its own cache.
        twin = self._ref_scene
        if twin is None or twin.meshes != s.meshes:
            twin = self._ref_scene = Scene(meshes=list(s.meshes), lights=list(s.lights),
                                           ambient=s.ambient, background=s.background)
        if twin.lights != s.lights:
            twin.lights[:] = list(s.lights)
        twin.ambient, twin.background = s.ambient, s.background
        eng = render(twin, self.camera, mode=self.mode, size=side, specular="phong",
                     unlit="material", conventions="vtk")
        return ref, eng

    def grid_scene(self) -> Scene:
        """A twin of this session's Scene (the same meshes' arrays, its own materials and
        stage cache) for pictures that render many variants (the k_s × n grid): they change
        the twin's materials, never the session's, and leave its cache alone."""
        from pipeline import Mesh

        s = self.scene
        meshes = [Mesh(m.vertices, m.faces, m.normals, m.material, m.transform, m.name)
                  for m in s.meshes]
        return Scene(meshes=meshes, lights=list(s.lights), ambient=s.ambient,
                     background=s.background)

    def params(self) -> dict:
        """The settings as JSON-able data (shown in the page; the browser tests read it)."""
        m = self.material
        return {"scene": self.scene_name, "tessellation": self.tessellation,
                "mode": self.mode, "specular": self.specular,
                "unlit": self.unlit, "ka": m.ka, "kd": m.kd, "ks": m.ks, "n": m.n,
                "color": list(m.color), "ambient": list(self.ambient),
                "lights": [dict(type=li.type, vector=list(li.vector), color=list(li.color),
                                intensity=li.intensity, on=li.on) for li in self.lights],
                "azimuth": self.azimuth, "elevation": self.elevation,
                "distance": self.distance, "fov": self.fov, "size": self.size}

    @classmethod
    def from_params(cls, lesson: Lesson, p: dict) -> "LessonState":
        """Rebuild a state from ``params()`` output (the browser tests use this)."""
        st = cls.from_lesson(lesson)
        st.scene_name, st.mode, st.specular, st.unlit = p["scene"], p["mode"], p["specular"], \
            p["unlit"]
        st.tessellation = p.get("tessellation", st.tessellation)
        st.material = replace(st.material, ka=p["ka"], kd=p["kd"], ks=p["ks"], n=p["n"],
                              color=tuple(p["color"]))
        st.ambient = tuple(p["ambient"])
        st.lights = [LightSpec(d["type"], tuple(d["vector"]), tuple(d["color"]), d["intensity"],
                               d["on"]) for d in p["lights"]]
        st.azimuth, st.elevation, st.distance = p["azimuth"], p["elevation"], p["distance"]
        st.fov, st.size = p["fov"], p["size"]
        return st
