"""The homework assignments: which stage functions a student writes, and the test scenes.

An ``Assignment`` is a set of substitutable engine stages (``pipeline.stages``) plus a list of
``GradingTest``s. Each test renders one small scene twice — once with the engine's own stages
(the expected side, in the grader's process) and once with the student's functions plugged in
through ``render(..., overrides=...)`` (in a sandboxed child process) — and compares buffers
in STAGE ORDER (``Check``s: coverage before depth before barycentrics before each term before the
final image), so the first failing check names the first wrong stage.

Each test substitutes only the stages it is about, so a function the student has not written yet
(a stub raising NotImplementedError) costs only the tests that need it.

Visibility follows Gradescope: ``visible`` tests show their feedback at once; ``after_due_date``
("hidden") tests only after the due date.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline import Camera, DirectionalLight, Material, Mesh, PointLight, Scene

# Buffers a check may compare, in the order the pipeline produces them.
BUFFER_ORDER = ("coverage", "face", "mesh", "depth", "bary", "position", "normal", "ambient",
                "diffuse", "specular", "color")

#: Tolerances: a pixel passes a check when |got - expected| <= tolerance in every channel.
#: Integer buffers must match exactly; ``color`` is compared in 8-bit levels.
TOLERANCE = {"coverage": 0, "face": 0, "mesh": 0, "depth": 1e-6, "bary": 1e-5, "position": 1e-5,
             "normal": 1e-5, "term": 1e-5, "color": 1}


def buffer_kind(name: str) -> str:
    """'diffuse[2]' -> 'diffuse'; 'coverage' -> 'coverage'."""
    return name.split("[")[0]


def tolerance(name: str) -> float:
    kind = buffer_kind(name)
    return TOLERANCE.get(kind, TOLERANCE["term"])


@dataclass(frozen=True)
class Check:
    """Compare one buffer of the Frame (``"coverage"``, ``"depth"``, ``"diffuse[0]"``, ...;
    ``"color"`` = the 8-bit output image) for ``points`` points. ``where``: compare only a
    part of the image — ``"unlit[i]"`` = the pixels light i does not reach (n·l <= 0: the
    expected diffuse term of light i is 0), so the check is lost only by a missing n·l gate."""

    buffer: str
    points: float
    where: str | None = None


@dataclass(frozen=True)
class GradingTest:
    """One graded scene. ``number`` like "2.3"; ``stages``: the student's functions plugged in;
    ``scene``: key of ``SCENE_BUILDERS``; ``render``: extra keyword arguments of ``render``
    (mode, specular, ...); ``about``: one sentence for the feedback."""

    number: str
    name: str
    scene: str
    stages: tuple
    checks: tuple
    about: str
    mode: str = "phong"
    size: tuple = (64, 64)
    specular: str = "blinn"
    visibility: str = "visible"

    @property
    def max_score(self) -> float:
        return float(sum(c.points for c in self.checks))

    def render_kwargs(self) -> dict:
        return {"mode": self.mode, "size": tuple(self.size), "specular": self.specular}


@dataclass(frozen=True)
class Assignment:
    """``stages``: the functions the student writes (names of ``pipeline.stages.DEFAULTS``), in
    the order of the starter file; ``starter``: file name written by ``homework init``."""

    name: str
    title: str
    stages: tuple
    tests: tuple
    starter: str
    notes: tuple = field(default_factory=tuple)

    def test(self, number: str) -> GradingTest:
        for t in self.tests:
            if t.number == number:
                return t
        raise KeyError(f"assignment {self.name!r} has no test {number!r}")

    @property
    def max_score(self) -> float:
        return float(sum(t.max_score for t in self.tests))


# ---------------------------------------------------------------------------------------------
# Scenes. Small, deterministic, built fresh for every call (a Scene carries a stage cache).
MATERIAL = Material(color=(0.85, 0.55, 0.3), ka=0.15, kd=0.7, ks=0.5, n=24.0,
                    specular_color=(1.0, 0.95, 0.9))


def _sphere(tessellation=16, radius=1.0) -> Mesh:
    """UV sphere with analytic normals, wound outwards (pure NumPy: no trimesh)."""
    bands, segs = int(tessellation), 2 * int(tessellation)
    theta = np.linspace(0, np.pi, bands + 1)
    phi = np.linspace(0, 2 * np.pi, segs, endpoint=False)
    T, P = np.meshgrid(theta, phi, indexing="ij")
    n = np.stack([np.sin(T) * np.cos(P), np.cos(T), np.sin(T) * np.sin(P)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(bands), np.arange(segs), indexing="ij")
    a = i * segs + j
    b = i * segs + (j + 1) % segs
    c = (i + 1) * segs + (j + 1) % segs
    d = (i + 1) * segs + j
    # counter-clockwise seen from outside: the face normals point outwards, as the vertex
    # normals do (flat shading lights a face with its face normal)
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    return Mesh(radius * n, faces, normals=n, name="sphere")


def _quad(half=1.0) -> Mesh:
    v = [[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]]
    return Mesh(v, [[0, 1, 2], [0, 2, 3]], normals=[[0, 0, 1]] * 4, name="quad")


def _grid(cells=3, half=1.0) -> Mesh:
    """cells x cells quads in z = 0 (2 triangles each), diagonals alternating: many shared edges
    — horizontal, vertical and diagonal — through pixel centres under ``_ortho_camera``."""
    k = cells + 1
    xs = np.linspace(-half, half, k)
    X, Y = np.meshgrid(xs, xs)
    v = np.stack([X.ravel(), Y.ravel(), np.zeros(k * k)], -1)
    faces = []
    for r in range(cells):
        for c in range(cells):
            a, b, cc, d = r * k + c, r * k + c + 1, (r + 1) * k + c + 1, (r + 1) * k + c
            faces += ([[a, b, cc], [a, cc, d]] if (r + c) % 2 == 0 else [[a, b, d], [b, cc, d]])
    return Mesh(v, faces, normals=[[0, 0, 1]] * len(v), name="grid")


def _torus(major=1.0, minor=0.4, nu=24, nv=12) -> Mesh:
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    w = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    U, V = np.meshgrid(u, w, indexing="ij")
    centre = np.stack([major * np.cos(U), np.zeros_like(U), major * np.sin(U)], -1)
    normal = np.stack([np.cos(V) * np.cos(U), np.sin(V), np.cos(V) * np.sin(U)], -1)
    verts = (centre + minor * normal).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    faces = np.concatenate([np.stack([a, d, c], -1).reshape(-1, 3),
                            np.stack([a, c, b], -1).reshape(-1, 3)])
    return Mesh(verts, faces, normals=normal.reshape(-1, 3), name="torus")


def _rot(axis, degrees):
    from explorer.scenes import rotation
    return rotation(axis, degrees)


def _move(t):
    from explorer.scenes import translation
    return translation(t)


def _scene(meshes, lights, eye, ambient=(1.0, 1.0, 1.0), camera=None):
    for m in meshes:
        if m.material == Material():
            m.material = MATERIAL
    cam = camera or Camera.look_at(eye, (0, 0, 0), fov=30.0, near=0.5, far=20.0)
    return Scene(meshes=list(meshes), lights=list(lights), ambient=ambient), cam


SUN = DirectionalLight(direction=(1.0, -1.0, -1.0), color=(1.0, 0.95, 0.85))
BULB = PointLight(position=(-1.6, 1.2, 2.0), color=(0.7, 0.85, 1.0), intensity=1.0)
#: A light from behind and to the side (l·v < 0): most of the visible sphere is unlit, and there
#: n·h and v·r are large — an ungated highlight shows on the dark side.
BACKLIGHT = DirectionalLight(direction=(0.3, -0.1, 0.95), color=(1.0, 0.95, 0.85))


def _ortho_camera():
    """20 pixels per world unit on a 64 x 64 image."""
    return Camera.orthographic((0, 0, 3), (0, 0, 0), height=3.2, near=0.5, far=10.0)


def _grid_scene():
    m = _grid(3, 1.2)
    m.transform = _move((0.025, 0.025, 0.0))  # half a pixel: grid lines on pixel centres
    return _scene([m], [SUN], None, camera=_ortho_camera())


SCENE_BUILDERS = {
    "sphere-sun": lambda: _scene([_sphere()], [SUN], (0, 0, 4.0)),
    "sphere-bulb": lambda: _scene([_sphere()], [BULB], (0, 0, 4.0)),
    "torus-four-lights": lambda: _scene(
        [_torus_tilted()],
        [DirectionalLight((1, -1, -1), color=(1.0, 0.9, 0.8), intensity=0.6),
         DirectionalLight((-1, 0.2, -0.5), color=(0.3, 0.5, 1.0), intensity=0.5),
         PointLight((1.5, 1.5, 1.5), color=(1.0, 0.6, 0.6), intensity=0.8),
         PointLight((-1.2, -1.0, 2.0), color=(0.5, 1.0, 0.5), intensity=0.6)],
        (0, 0, 5.0), ambient=(0.6, 0.6, 0.7)),
    "sphere-three-lights": lambda: _scene(
        [_sphere(12)],
        [DirectionalLight((0.5, -1, -1), color=(1, 1, 1), intensity=0.7),
         PointLight((1.8, 0.5, 1.5), color=(1.0, 0.5, 0.2), intensity=0.9),
         PointLight((-1.5, -1.2, 1.8), color=(0.3, 0.6, 1.0), intensity=0.8)],
        (0.3, 0.5, 4.0)),
    "overlap-two-lights": lambda: _overlap([SUN, BULB]),
    "sphere-two-lights": lambda: _scene(
        [_sphere()],
        [DirectionalLight((1.0, -0.6, -1.0), color=(1.0, 0.85, 0.6), intensity=0.9),
         PointLight((-1.8, 0.9, 1.8), color=(0.45, 0.7, 1.0), intensity=1.0)],
        (0.0, 0.3, 4.0), ambient=(0.55, 0.65, 0.9)),
    "quad-facing-light": lambda: _scene(
        [_quad()], [DirectionalLight((0.0, 0.0, -1.0), color=(1.0, 0.95, 0.85))],
        (0.5, 0.4, 3.6), ambient=(0.8, 0.9, 1.0)),
    "quad": lambda: _scene([_quad()], [SUN], (0, 0, 4.5)),
    "grid-ortho": _grid_scene,
    "tilted-triangle": lambda: _tilted_triangle(),
    "overlap": lambda: _overlap([SUN]),
    "sphere-phong": lambda: _scene([_sphere(14)], [SUN, BULB], (0.4, 0.8, 3.6)),
    "sphere-backlight": lambda: _scene([_sphere()], [BACKLIGHT], (0, 0, 4.0)),
    "coplanar": lambda: _coplanar(),
    "torus-phong": lambda: _scene([_torus_tilted()], [SUN, BULB], (0, 0, 5.0)),
}


def _torus_tilted() -> Mesh:
    m = _torus()
    m.transform = _rot("x", 35)
    return m


def _tilted_triangle():
    """One big triangle seen at a grazing angle (strong perspective), lit by a near point
    light: screen-space (affine) barycentrics are visibly wrong here."""
    m = Mesh([[-1.2, -1.0, 0], [1.2, -1.0, 0], [0.0, 1.4, 0]], [[0, 1, 2]],
             normals=[[0, 0, 1], [0.3, 0, 0.95], [0, 0.3, 0.95]], name="triangle")
    m.transform = _rot("x", -62)
    return _scene([m], [PointLight((0.3, 0.6, 0.8), intensity=1.0)], (0, 0, 3.2))


def _overlap(lights):
    a, b, s = _cube(1.2), _cube(1.2), _sphere(10, 0.55)
    a.transform = _move((-0.35, 0, 0)) @ _rot("y", 30)
    b.transform = _move((0.35, 0.1, -0.3)) @ _rot("x", 25) @ _rot("y", -20)
    s.transform = _move((0.0, -0.2, 0.45))
    a.material = Material(color=(0.9, 0.3, 0.25), ka=0.1, kd=0.7, ks=0.4, n=16)
    b.material = Material(color=(0.25, 0.5, 0.9), ka=0.1, kd=0.7, ks=0.4, n=16)
    s.material = Material(color=(0.3, 0.8, 0.35), ka=0.1, kd=0.7, ks=0.4, n=16)
    a.name, b.name, s.name = "cube A", "cube B", "sphere"
    return _scene([a, b, s], lights, (0.8, 1.2, 4.5))


def _coplanar():
    """Two quads in the same plane, overlapping in the middle, drawn in order (A, then B):
    where they overlap every fragment of B has EXACTLY the depth of A's, so a strict depth
    test keeps A and `<=` lets B overwrite it."""
    a, b = _quad(0.8), _quad(0.8)
    a.transform = _move((-0.35, 0.0, 0.0)) @ _rot("x", -25)
    b.transform = _move((0.35, 0.0, 0.0)) @ _rot("x", -25)
    a.material = Material(color=(0.9, 0.3, 0.25), ka=0.2, kd=0.7, ks=0.0, n=8)
    b.material = Material(color=(0.25, 0.5, 0.9), ka=0.2, kd=0.7, ks=0.0, n=8)
    a.name, b.name = "quad A (drawn first)", "quad B (drawn second)"
    return _scene([a, b], [SUN], (0, 0.4, 4.0))


def _cube(size):
    from explorer.scenes import cube_mesh
    return cube_mesh(size)


def build(scene_key: str):
    """(Scene, Camera) of a test scene, built fresh."""
    return SCENE_BUILDERS[scene_key]()


# ---------------------------------------------------------------------------------------------
def _terms(n_lights):
    names = ["ambient"]
    names += [f"diffuse[{i}]" for i in range(n_lights)]
    names += [f"specular[{i}]" for i in range(n_lights)]
    return tuple(Check(b, 1.0) for b in names) + (Check("color", 2.0),)


ALL_SHADING = ("light_vector", "ambient", "diffuse", "specular_blinn", "specular_phong")

SHADING = Assignment(
    name="shading", title="Local shading: ambient, Lambert, Phong and Blinn-Phong, many lights",
    stages=ALL_SHADING, starter="shading.py",
    tests=(
        GradingTest("1.1", "ambient term", "sphere-sun", ("ambient",),
                    (Check("ambient", 2.0),),
                    "k_a I_a C everywhere the sphere is visible."),
        GradingTest("1.2", "Lambert diffuse, directional light", "sphere-sun",
                    ("light_vector", "diffuse"), (Check("diffuse[0]", 3.0),),
                    "k_d I C max(0, n·l) for a directional light (l = -direction)."),
        GradingTest("1.3", "Lambert diffuse, point light", "sphere-bulb",
                    ("light_vector", "diffuse"), (Check("diffuse[0]", 3.0),),
                    "k_d I C max(0, n·l) for a point light (l = normalize(position - P))."),
        GradingTest("1.4", "Blinn-Phong specular, directional light", "sphere-sun",
                    ("light_vector", "specular_blinn"), (Check("specular[0]", 3.0),),
                    "k_s I C_s max(0, n·h)^n with h = normalize(l + v), gated by n·l > 0.",
                    specular="blinn"),
        GradingTest("1.5", "Phong specular, directional light", "sphere-sun",
                    ("light_vector", "specular_phong"), (Check("specular[0]", 3.0),),
                    "k_s I C_s max(0, v·r)^n with r = 2(n·l)n - l, gated by n·l > 0.",
                    specular="phong"),
        GradingTest("1.6", "Blinn-Phong specular, point light", "sphere-bulb",
                    ("light_vector", "specular_blinn"), (Check("specular[0]", 2.0),),
                    "Blinn-Phong highlight of a point light.", specular="blinn"),
        GradingTest("1.7", "Phong specular, point light", "sphere-bulb",
                    ("light_vector", "specular_phong"), (Check("specular[0]", 2.0),),
                    "Phong highlight of a point light.", specular="phong"),
        GradingTest("1.8", "four coloured lights (2 directional, 2 point), Blinn-Phong, "
                    "per-pixel shading", "torus-four-lights", ALL_SHADING, _terms(4),
                    "The whole model summed over four lights of both kinds.", specular="blinn",
                    size=(80, 64)),
        GradingTest("1.9", "Gouraud shading, three lights, Phong specular",
                    "sphere-three-lights", ALL_SHADING, _terms(3),
                    "Your functions evaluated at the vertices, then interpolated.",
                    mode="gouraud", specular="phong", visibility="after_due_date"),
        GradingTest("1.10", "flat shading, three objects, two lights, Blinn-Phong",
                    "overlap-two-lights", ALL_SHADING, _terms(2),
                    "One colour per face, lit at the face centroid.", mode="flat",
                    specular="blinn", visibility="after_due_date"),
        GradingTest("1.11", "Blinn-Phong: no highlight where the light is behind the surface",
                    "sphere-backlight", ("light_vector", "specular_blinn"),
                    (Check("specular[0]", 2.0, where="unlit[0]"),),
                    "A light from behind: where n·l <= 0 the specular term must be 0, although "
                    "n·h is large there (only the unlit pixels are compared).",
                    specular="blinn"),
        GradingTest("1.12", "Phong: no highlight where the light is behind the surface",
                    "sphere-backlight", ("light_vector", "specular_phong"),
                    (Check("specular[0]", 2.0, where="unlit[0]"),),
                    "A light from behind: where n·l <= 0 the specular term must be 0, although "
                    "v·r is large there (only the unlit pixels are compared).",
                    specular="phong"),
    ))

ALL_RASTER = ("edge_function", "owns_edge", "perspective_barycentrics", "depth_test")

RASTER = Assignment(
    name="raster", title="Rasterization: edge functions, the tie rule, perspective-correct "
                         "barycentrics, the depth test",
    stages=ALL_RASTER, starter="raster.py",
    tests=(
        GradingTest("2.1", "edge functions and the tie rule: a quad's shared diagonal", "quad",
                    ("edge_function", "owns_edge"),
                    (Check("coverage", 2.0), Check("face", 2.0)),
                    "Two triangles share a diagonal through pixel centres: each centre on it "
                    "must be covered exactly once, by the triangle that owns the edge "
                    "(top-left rule).", mode="zbuffer"),
        GradingTest("2.2", "the tie rule on a grid: horizontal, vertical and diagonal shared "
                    "edges", "grid-ortho", ("edge_function", "owns_edge"),
                    (Check("coverage", 2.0), Check("face", 2.0)),
                    "18 triangles whose shared edges run through pixel centres "
                    "(orthographic camera).", mode="zbuffer"),
        GradingTest("2.3", "perspective-correct barycentrics: a triangle at a grazing angle",
                    "tilted-triangle", ("perspective_barycentrics",),
                    (Check("bary", 3.0), Check("position", 1.0), Check("normal", 1.0),
                     Check("color", 1.0)),
                    "Barycentrics must be interpolated in eye space (lam_k / w_k, "
                    "renormalised), not in screen space.", mode="phong"),
        GradingTest("2.4", "the depth test: two interpenetrating cubes and a sphere", "overlap",
                    ("depth_test",),
                    (Check("coverage", 1.0), Check("mesh", 2.0), Check("depth", 2.0)),
                    "The nearest fragment wins (strictly nearer than what the pixel holds).",
                    mode="zbuffer"),
        GradingTest("2.5", "all four stages: a sphere, Phong shading", "sphere-phong",
                    ALL_RASTER,
                    (Check("coverage", 1.0), Check("face", 1.0), Check("depth", 1.0),
                     Check("bary", 1.0), Check("color", 1.0)),
                    "Everything together on a closed mesh (back faces too).",
                    visibility="after_due_date"),
        GradingTest("2.6", "all four stages: a torus (it hides parts of itself)", "torus-phong",
                    ALL_RASTER,
                    (Check("coverage", 1.0), Check("face", 1.0), Check("depth", 1.0),
                     Check("bary", 1.0), Check("color", 1.0)),
                    "Self-occlusion: the depth test decides which part of the ring is seen.",
                    size=(80, 64), visibility="after_due_date"),
        GradingTest("2.7", "the depth test is strict: two coplanar quads", "coplanar",
                    ("depth_test",), (Check("mesh", 2.0),),
                    "Where two fragments have exactly the same depth, the one drawn first stays: "
                    "a fragment passes only if it is STRICTLY nearer (`z_new < z_old`).",
                    mode="zbuffer"),
    ))

def _toon(n_lights: int, ambient=0.6, bands=2.4, rim=2.4, whole=0.6):
    """The shader homework's checks: each term of the specification read from the student's
    own function (shader_spec.probe), then the whole output: points of the ambient, of the
    bands (split equally over the lights), of the rim and of the sum."""
    return ((Check("ambient", ambient),)
            + tuple(Check(f"band[{i}]", round(bands / n_lights, 6)) for i in range(n_lights))
            + (Check("rim", rim), Check("sum", whole)))


#: The fragment-shader assignment: graded by ``shader_hw.grade_shader`` (the student's shader runs
#: in the sandbox at the engine's sites; its terms are read from it one by one, shader_spec.py).
SHADER = Assignment(
    name="shader", title="A fragment shader: toon bands plus a rim light, in all three lit modes",
    stages=("fragment",), starter="shader.py",
    tests=(
        GradingTest("3.1", "per pixel: two coloured lights and a coloured ambient light",
                    "sphere-two-lights", ("fragment",), _toon(2),
                    "The bands of both lights (a directional and a point light) added, and the "
                    "rim, at every pixel; I_a is not white here.", mode="phong"),
        GradingTest("3.2", "per vertex: the same scene, Gouraud", "sphere-two-lights",
                    ("fragment",), _toon(2), "Your shader at the vertices; the engine "
                    "interpolates its colours across each triangle.", mode="gouraud"),
        GradingTest("3.3", "per face: the same scene, flat", "sphere-two-lights", ("fragment",),
                    _toon(2), "Your shader once per face, at its centroid, with the face "
                    "normal.", mode="flat"),
        GradingTest("3.4", "one directional light, per pixel", "sphere-sun", ("fragment",),
                    _toon(1), "The bands of n·l and the rim with a single white-ish light.",
                    mode="phong"),
        GradingTest("3.5", "a point light, per vertex", "sphere-bulb", ("fragment",), _toon(1),
                    "l changes from vertex to vertex; I is the light's colour x intensity.",
                    mode="gouraud"),
        GradingTest("3.6", "a surface facing the light square on (n·l = 1), per pixel",
                    "quad-facing-light", ("fragment",),
                    _toon(1, ambient=0.25, bands=1.0, rim=0.5, whole=0.25),
                    "n·l is exactly 1 at every pixel: the top band, capped at 1.", mode="phong"),
        GradingTest("3.7", "the rim where the surface turns away from the eye (n·v < 0), per "
                    "vertex", "sphere-sun", ("fragment",), (Check("rim", 1.0, where="away"),),
                    "Silhouette vertices face away from the eye (n·v < 0); only the pixels they "
                    "colour are compared.", mode="gouraud"),
        GradingTest("3.8", "three lights (directional and point), per pixel",
                    "sphere-three-lights", ("fragment",), _toon(3),
                    "The bands summed over every light.", mode="phong",
                    visibility="after_due_date"),
        GradingTest("3.9", "four coloured lights, per vertex", "torus-four-lights",
                    ("fragment",), _toon(4), "Several lights at the vertices, interpolated.",
                    mode="gouraud", size=(80, 64), visibility="after_due_date"),
        GradingTest("3.10", "three objects, two lights, per face", "overlap-two-lights",
                    ("fragment",), _toon(2), "One call per mesh, each with its own material.",
                    mode="flat", visibility="after_due_date"),
    ))

ASSIGNMENTS = {a.name: a for a in (SHADING, RASTER, SHADER)}


def select(a: Assignment, visible_only: bool = False, only=None) -> list:
    """The tests of ``a`` to grade: all, the visible ones, or those numbered in ``only``
    (ValueError naming any number the assignment does not have)."""
    if only is not None:
        numbers = {t.number for t in a.tests}
        unknown = [n for n in only if n not in numbers]
        if unknown:
            raise ValueError(f"assignment {a.name!r} has no test {', '.join(unknown)}; its "
                             f"tests are {', '.join(t.number for t in a.tests)}")
    return [t for t in a.tests if (not visible_only or t.visibility == "visible")
            and (only is None or t.number in only)]


def get(name: str) -> Assignment:
    try:
        return ASSIGNMENTS[name]
    except KeyError:
        raise ValueError(f"unknown assignment {name!r}; choose one of "
                         f"{', '.join(ASSIGNMENTS)}") from None
