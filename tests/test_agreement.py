"""Engine (``conventions="vtk"``) against the VTK reference: issue 3's agreement bounds.

Bounds, on pixels covered in both images unless said otherwise:
- coverage identical except <= 0.01% of the pixels covered in either;
- colour: max error <= 1 level of 255;
- depth: max |diff| <= 1e-4 and median <= 1e-6.

Where the two disagree, the independent NumPy model in vtk_model.py (ray casting + VTK's light
formula) says which side is wrong. The one remaining strict xfail names a documented difference
(llvmpipe's viewport clipping of tie-prone triangles); it turns into a failure (XPASS) the moment
the engine changes and the mark must go.
"""
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))  # vtk_model, whatever pytest's import mode

from vtk_model import Model, snapped_coverage, uv_sphere  # noqa: E402

from pipeline import (Camera, DirectionalLight, Material, Mesh, PointLight,  # noqa: E402
                      Scene, render)

pytest.importorskip("pyvista")
from explorer.metrics import compare_depth, compare_images  # noqa: E402
from explorer.reference import reference_render  # noqa: E402

pytestmark = pytest.mark.reference

COVERAGE_SHARE = 1e-4   # 0.01 %
COLOUR_LEVELS = 1
DEPTH_MAX = 1e-4
DEPTH_MEDIAN = 1e-6


# -- scenes (built here, explicitly, so that the catalog can change freely) --------------------
def _translate(t, m=None):
    out = np.eye(4)
    out[:3, 3] = t
    return out if m is None else out @ m


def _rotate(axis, degrees):
    from explorer.scenes import rotation

    return rotation(axis, degrees)


def _cube(size, material, transform):
    """The catalog's 24-vertex cube (a flat normal per side) with a material and placement."""
    from explorer.scenes import cube_mesh

    m = cube_mesh(size)
    m.material, m.transform = material, transform
    return m


def _ground(n=8, half=6.0, y=-1.0, material=None):
    """A large n x n grid in the plane y = const facing +y; it runs off-screen and behind the
    camera's near plane (clipping)."""
    xs = np.linspace(-half, half, n + 1)
    X, Z = np.meshgrid(xs, xs)
    v = np.c_[X.ravel(), np.full(X.size, y), Z.ravel()]
    f = []
    for i in range(n):
        for j in range(n):
            a = i * (n + 1) + j
            f += [[a, a + n + 1, a + 1], [a + 1, a + n + 1, a + n + 2]]
    return Mesh(v, f, material=material)


def scene_sphere():
    """A coarse sphere under a non-uniform scale, one directional and one attenuated point light."""
    v, f = uv_sphere(10, 7)
    t = np.array([[1.2, 0, 0, 0.1], [0, 1.0, 0, -0.1], [0, 0, 0.9, 0], [0, 0, 0, 1]])
    mat = Material(color=(0.9, 0.6, 0.3), ka=0.15, kd=0.6, ks=0.6, n=20,
                   specular_color=(1, 0.9, 0.8))
    sc = Scene(meshes=[Mesh(v, f, material=mat, transform=t)],
               lights=[DirectionalLight((-0.4, -0.5, -1.0)),
                       PointLight((2, 2, 3), (0.6, 0.8, 1.0), 0.8, (1.0, 0.05, 0.01))],
               ambient=(0.8, 0.9, 1.0))
    return sc, Camera.look_at((0.5, 0.8, 5), (0, 0, 0), fov=35, near=1, far=20), (96, 80)


def scene_ground():
    """Four meshes (ground grid, finer sphere, cube, second sphere behind), three coloured lights,
    saturating materials (kd = 1, strong specular); overlaps for the minimal pipeline."""
    g = _ground(material=Material(color=(0.4, 0.7, 0.4), ka=0.2, kd=0.8, ks=0.2, n=8))
    s = Mesh(*uv_sphere(16, 12), material=Material(color=(0.9, 0.2, 0.2), ka=0.1, kd=0.9,
                                                   ks=0.8, n=50), transform=_translate((0.8, 0, 0)))
    c = _cube(1.0, Material(color=(0.2, 0.4, 0.95), ka=0.3, kd=1.0, ks=0.5, n=5),
              _translate((-1.0, -0.5, 0.5), _rotate("y", 30) @ _rotate("x", 20)))
    s2 = Mesh(*uv_sphere(12, 8), material=Material(color=(0.9, 0.8, 0.2), ka=0.1, kd=0.7,
                                                   ks=0.6, n=64),
              transform=_translate((0, 0.2, -2), np.diag([1.6, 0.8, 1.0, 1.0])))
    sc = Scene(meshes=[g, s, c, s2],
               lights=[DirectionalLight((0.3, -1, -0.5), (1, 0.95, 0.9), 0.9),
                       PointLight((-2, 2, 2), (1, 0.5, 0.3), 1.5, (1, 0.1, 0.05)),
                       PointLight((2, 0.5, 3), (0.3, 0.5, 1), 0.7)],
               ambient=(0.5, 0.5, 0.6), background=(0.05, 0.05, 0.1))
    return sc, Camera.look_at((0, 0.3, 4.5), (0, -0.2, 0), fov=45, near=0.5, far=30), (160, 120)


def scene_ortho():
    """An orthographic camera on a sphere and a rotated cube, directional + point light."""
    s = Mesh(*uv_sphere(12, 8), material=Material(color=(0.7, 0.7, 0.9), ka=0.1, kd=0.7, ks=0.5,
                                                  n=16), transform=_translate((0.7, 0.3, 0)))
    c = _cube(1.2, Material(color=(0.95, 0.5, 0.2), ka=0.1, kd=0.8, ks=0.3, n=10),
              _translate((-0.8, -0.3, -0.5), _rotate("y", 40) @ _rotate("x", 25)))
    sc = Scene(meshes=[s, c], lights=[DirectionalLight((0.5, -0.6, -1)),
                                      PointLight((0, 3, 3), (1, 1, 1), 0.6)])
    cam = Camera.orthographic((1, 1.5, 5), (0, 0, 0), height=3.5, near=1, far=12)
    return sc, cam, (120, 90)


SCENES = {"sphere": scene_sphere, "ground": scene_ground, "ortho": scene_ortho}
MODES = ("phong", "flat", "gouraud", "zbuffer", "minimal")

_memo: dict = {}


def pair(name, mode):
    """(reference RefResult, engine Frame) of one scene and mode, computed once per session."""
    key = (name, mode)
    if key not in _memo:
        sc, cam, size = SCENES[name]()
        ref = reference_render(sc, cam, mode=mode, size=size)
        frame = render(sc, cam, mode=mode, size=size, conventions="vtk", specular="phong")
        _memo[key] = (ref, frame)
    return _memo[key]


def model(name):
    key = (name, "model")
    if key not in _memo:
        _memo[key] = Model(*SCENES[name]())
    return _memo[key]


def _metrics(name, mode):
    ref, frame = pair(name, mode)
    return compare_images(frame.rgb8(), ref.color, frame.depth < 1.0, ref.coverage)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", list(SCENES))
def test_coverage_agrees(name, mode):
    m = _metrics(name, mode)
    assert m.covered_either > 1000
    assert m.coverage_mismatch <= COVERAGE_SHARE * m.covered_either, m.summary()


@pytest.mark.parametrize("name,mode", [(n, m) for n in SCENES for m in MODES])
def test_colour_agrees(name, mode):
    m = _metrics(name, mode)
    assert m.max_abs <= COLOUR_LEVELS, m.summary()


@pytest.mark.parametrize("name", ["sphere", "ground", "ortho"])
def test_depth_agrees(name):
    ref, frame = pair(name, "zbuffer")
    d = compare_depth(frame.depth, ref.depth)
    assert d.compared > 1000
    assert d.max_abs <= DEPTH_MAX and d.median_abs <= DEPTH_MEDIAN, d.summary()


def test_minimal_depth_agrees_where_the_same_fragment_won():
    # minimal: last drawn wins; both keep the kept fragment's depth
    ref, frame = pair("ground", "minimal")
    same = (frame.depth < 1) & ref.coverage
    assert compare_depth(frame.depth, ref.depth, same).max_abs <= DEPTH_MAX


# -- arbitration: each side against the independent NumPy model ------------------------------
@pytest.mark.parametrize("name", list(SCENES))
def test_reference_depth_vs_analytic(name):
    md = model(name)
    ref, _ = pair(name, "zbuffer")
    assert np.abs(ref.depth - md.depth)[md.inner].max() <= 1e-6


@pytest.mark.parametrize("name", list(SCENES))
def test_engine_depth_vs_analytic(name):
    md = model(name)
    _, frame = pair(name, "zbuffer")
    assert np.abs(frame.depth - md.depth)[md.inner].max() <= 1e-6


@pytest.mark.parametrize("mode", ("phong", "flat", "gouraud"))
def test_reference_colour_matches_model_ortho(mode):
    md = model("ortho")
    ref, _ = pair("ortho", mode)
    assert np.abs(ref.color.astype(int) - md.colour(mode))[md.inner].max() <= 1


@pytest.mark.parametrize("mode", ("phong", "flat", "gouraud"))
def test_engine_colour_matches_model(mode):
    md = model("ortho")
    _, frame = pair("ortho", mode)
    assert np.abs(frame.rgb8().astype(int) - md.colour(mode))[md.inner].max() <= 1


def _window_triangle(xy, size):
    w, h = size
    xy = np.asarray(xy, dtype=np.float64)
    v = np.c_[xy[:, 0] - w / 2, xy[:, 1] - h / 2, np.zeros(3)]
    cam = Camera.orthographic((0, 0, 5), (0, 0, 0), height=h, near=1, far=10)
    return Scene(meshes=[Mesh(v, [[0, 1, 2]], material=Material(color=(1, 1, 1)))]), cam


@pytest.mark.xfail(strict=True, reason=(
    "engine: llvmpipe clips a triangle that leaves the viewport to the viewport rectangle and "
    "snaps the new vertices to 1/256 px, which tilts its edges; the engine rasterizes the "
    "unclipped triangle, so pixel centres exactly on such an edge differ (tie-prone triangles "
    "only; vtk_model.snapped_coverage with clip=True matches VTK exactly)"))
def test_offscreen_tie_triangles_agree():
    size = (40, 32)
    tri = [[20.5, 34.5], [26.5, 30.5], [4.5, 22.5]]   # left edge through 3 pixel centres
    sc, cam = _window_triangle(tri, size)
    ref = reference_render(sc, cam, mode="zbuffer", size=size)
    assert np.array_equal(ref.coverage, snapped_coverage(tri, size))   # the model explains VTK
    frame = render(sc, cam, mode="zbuffer", size=size, conventions="vtk")
    assert np.array_equal(frame.depth < 1, ref.coverage)


# VTK's depth test is GL_LEQUAL: of two fragments at exactly equal depth the LATER wins;
# conventions="vtk" does the same.
def test_equal_depth_tie_agrees():
    def quad(color):
        v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=float)
        return Mesh(v, [[0, 1, 2], [0, 2, 3]], material=Material(color=color))

    sc = Scene(meshes=[quad((1, 0, 0)), quad((0, 1, 0))])
    cam = Camera.look_at((0, 0, 5), (0, 0, 0), fov=30, near=1, far=10)
    ref = reference_render(sc, cam, mode="zbuffer", size=(33, 33))
    frame = render(sc, cam, mode="zbuffer", size=(33, 33), conventions="vtk")
    assert ref.color[16, 16].tolist() == [0, 255, 0]
    assert frame.rgb8()[16, 16].tolist() == [0, 255, 0]
