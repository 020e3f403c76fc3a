"""explorer.reference against hand computations and the independent NumPy model in vtk_model.py.

Every expected value here comes from arithmetic in this file or from vtk_model (ray casting + VTK's
light formula), never from the engine. Small images keep the file fast (VTK offscreen on llvmpipe).
"""
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))  # vtk_model, whatever pytest's import mode

from vtk_model import Model, quantize, snapped_coverage, uv_sphere  # noqa: E402

from pipeline.scene import (Camera, DirectionalLight, Material, Mesh, PointLight,  # noqa: E402
                            Scene)

pytest.importorskip("pyvista")
from explorer import reference  # noqa: E402
from explorer.reference import RefResult, reference_render  # noqa: E402

pytestmark = pytest.mark.reference


def quad(z=0.0, half=1.0, color=(0.8, 0.5, 0.25), material=None):
    """A square in the plane z = const, facing +z (counter-clockwise seen from +z)."""
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    mat = material or Material(color=color)
    return Mesh(v, [[0, 1, 2], [0, 2, 3]], material=mat)


CAM = Camera.look_at((0, 0, 5), (0, 0, 0), fov=30, near=1, far=10)


def test_result_layout_and_background():
    sc = Scene(meshes=[quad()], lights=[DirectionalLight((0, 0, -1))], background=(0.2, 0.4, 0.6))
    r = reference_render(sc, CAM, mode="phong", size=(40, 30))
    assert isinstance(r, RefResult)
    assert r.color.shape == (30, 40, 3) and r.color.dtype == np.uint8
    assert r.depth.shape == (30, 40) and r.depth.dtype == np.float64
    assert r.coverage.dtype == bool and r.coverage.shape == (30, 40)
    assert r.ms > 0 and r.mode == "phong"
    bg = ~r.coverage
    assert bg.any() and np.all(r.depth[bg] == 1.0)
    assert np.all(r.color[bg] == [51, 102, 153])  # 0.2, 0.4, 0.6 * 255, rounded
    assert reference.backend_name((40, 30)) in ("vtkEGLRenderWindow", "vtkOSOpenGLRenderWindow",
                                                "vtkXOpenGLRenderWindow")


def test_centre_pixel_equals_hand_computed_vtk_formula():
    # 65x65: the centre pixel's centre lies on the view axis, so P = (0,0,0), V = (0,0,1).
    mat = Material(color=(0.8, 0.5, 0.25), ka=0.2, kd=0.6, ks=0.5, n=4.0)
    light = DirectionalLight(direction=(0.0, -0.6, -0.8), intensity=0.9)
    sc = Scene(meshes=[quad(material=mat)], lights=[light], ambient=(1, 1, 1))
    r = reference_render(sc, CAM, mode="phong", size=(65, 65))
    # n = (0,0,1), l = -Ld = (0, .6, .8): n.l = 0.8, diffuse = 0.8 * 0.9 = 0.72.
    # reflect(Ld, n) = Ld - 2 (n.Ld) n = (0, -.6, .8); r.V = 0.8; specular = 0.8^4 * 0.9 = 0.36864.
    # C = ka Cd + 0.72 kd Cd + 0.36864 ks Cs = 0.632 Cd + 0.18432
    #   = (0.68992, 0.50032, 0.34232) -> * 255 = (175.9, 127.6, 87.3) -> (176, 128, 87)
    assert np.abs(r.color[32, 32].astype(int) - [176, 128, 87]).max() <= 1
    # flat lighting of the same pixel is the same (face normal = vertex normals here)
    assert np.abs(reference_render(sc, CAM, "flat", (65, 65)).color[32, 32].astype(int)
                  - [176, 128, 87]).max() <= 1


def test_ambient_is_ka_Ia_Cd_and_no_light_means_ambient_only():
    mat = Material(color=(0.8, 0.4, 0.2), ka=0.5, kd=0.7, ks=0.3)
    sc = Scene(meshes=[quad(material=mat)], lights=[], ambient=(1.0, 0.5, 2.0))
    for mode in ("phong", "flat", "gouraud"):
        r = reference_render(sc, CAM, mode=mode, size=(33, 33))
        # 0.5 * (1, .5, 2) * (.8, .4, .2) = (.4, .1, .2) -> (102, 26, 51); no kd*Cd term
        assert r.color[16, 16].tolist() == [102, 26, 51], mode


def test_depth_of_a_plane_matches_analytic_window_depth():
    # Plane z = 0 at distance 5 from the eye, near 1, far 10:
    # z_ndc = (f+n)/(f-n) - 2fn / ((f-n) d) = 11/9 - 20/45 = 7/9, window z = (7/9 + 1)/2 = 8/9.
    sc = Scene(meshes=[quad()], lights=[DirectionalLight((0, 0, -1))])
    for mode in ("phong", "zbuffer"):
        r = reference_render(sc, CAM, mode=mode, size=(48, 40))
        assert r.coverage.sum() > 500
        assert np.abs(r.depth[r.coverage] - 8 / 9).max() <= 1e-6


def test_orthographic_depth_and_extent():
    cam = Camera.orthographic((0, 0, 5), (0, 0, 0), height=4, near=1, far=10)
    r = reference_render(Scene(meshes=[quad()]), cam, mode="zbuffer", size=(40, 40))
    # the 2x2 quad is half of the 4x4 view: exactly the centre 20x20 pixels
    assert r.coverage.sum() == 400 and r.coverage[10:30, 10:30].all()
    # parallel: z_ndc = -2/(f-n) * (-d) - (f+n)/(f-n) = 10/9 - 11/9 = -1/9 -> window 4/9
    assert np.abs(r.depth[r.coverage] - 4 / 9).max() <= 1e-6


def _window_triangle_scene(xy_window, size):
    """A triangle placed by its window coordinates (pixels, y up) under an orthographic camera
    whose 1 world unit is 1 pixel: world x = x_w - W/2, y = y_w - H/2."""
    w, h = size
    xy = np.asarray(xy_window, dtype=np.float64)
    v = np.c_[xy[:, 0] - w / 2, xy[:, 1] - h / 2, np.zeros(3)]
    cam = Camera.orthographic((0, 0, 5), (0, 0, 0), height=h, near=1, far=10)
    return Scene(meshes=[Mesh(v, [[0, 1, 2]], material=Material(color=(1, 1, 1)))]), cam


def test_coverage_of_a_tie_triangle_is_bottom_left():
    size = (16, 16)
    # Right triangle with its three edges through pixel centres: bottom edge y = 2.5 and left
    # edge x = 2.5 are owned (inside); the hypotenuse x + y = 15 is a top-right edge (outside).
    # Pixels i, j >= 2 with (i + .5) + (j + .5) < 15, i.e. a + b <= 9 for a = i-2, b = j-2:
    # 10 + 9 + ... + 1 = 55 pixels.
    tri = [(2.5, 2.5), (12.5, 2.5), (2.5, 12.5)]
    expected = np.zeros(size[::-1], dtype=bool)
    for j in range(16):
        for i in range(16):
            if i >= 2 and j >= 2 and i + j <= 13:
                expected[15 - j, i] = True   # GL row j is top-down row H-1-j
    assert expected.sum() == 55
    assert np.array_equal(snapped_coverage(tri, size, "bottom-left"), expected)
    assert not np.array_equal(snapped_coverage(tri, size, "top-left"), expected)
    for order in ([0, 1, 2], [0, 2, 1]):  # both windings
        sc, cam = _window_triangle_scene(np.asarray(tri)[order], size)
        r = reference_render(sc, cam, mode="zbuffer", size=size)
        assert np.array_equal(r.coverage, expected)


def test_coverage_matches_snapped_bottom_left_rule_on_random_and_tie_triangles():
    size = (40, 32)
    rng = np.random.default_rng(7)
    tris = [rng.uniform(-2, 42, (3, 2)) for _ in range(6)]
    tris += [np.round(rng.uniform(0, 40, (3, 2))) + 0.5 for _ in range(6)]  # vertices on centres
    tris += [rng.uniform(-30, 70, (3, 2)) for _ in range(6)]             # mostly off-screen
    tris += [np.array([[4.5, 3.5], [30.5, 3.5], [30.5, 20.5]]),    # bottom + right edges
             np.array([[4.5, 20.5], [30.5, 20.5], [4.5, 3.5]])]    # top + left edges
    for tri in tris:
        sc, cam = _window_triangle_scene(tri, size)
        r = reference_render(sc, cam, mode="zbuffer", size=size)
        expected = snapped_coverage(tri, size, "bottom-left")
        assert np.array_equal(r.coverage, expected), tri


def test_offscreen_triangles_are_clipped_to_the_viewport_then_snapped():
    # The left edge (4.5, 22.5) -> (20.5, 34.5) runs through the pixel centres (8.5, 25.5),
    # (12.5, 28.5), (16.5, 31.5): ties on a left edge, owned by the bottom-left rule. But the top
    # vertex is above the 32-pixel viewport: llvmpipe clips the triangle at y = 32, the new vertex
    # (17.1667, 32) is snapped to 1/256 and the edge tilts just enough to lose those 3 pixels.
    size = (40, 32)
    tri = np.array([[20.5, 34.5], [26.5, 30.5], [4.5, 22.5]])
    sc, cam = _window_triangle_scene(tri, size)
    r = reference_render(sc, cam, mode="zbuffer", size=size)
    unclipped = snapped_coverage(tri, size, clip=False)
    lost = unclipped & ~r.coverage
    assert sorted((int(c), int(size[1] - 1 - row)) for row, c in np.argwhere(lost)) == \
        [(8, 25), (12, 28), (16, 31)]
    assert np.array_equal(r.coverage, snapped_coverage(tri, size))


def _sphere_scene(lights, transform=None):
    v, f = uv_sphere(10, 7)
    mat = Material(color=(0.9, 0.6, 0.3), ka=0.15, kd=0.6, ks=0.6, n=20,
                   specular_color=(1.0, 0.9, 0.8))
    mesh = Mesh(v, f, material=mat, transform=transform)
    return Scene(meshes=[mesh], lights=lights, ambient=(0.8, 0.9, 1.0), background=(0, 0, 0))


SPHERE_CAM = Camera.look_at((0.5, 0.8, 5), (0, 0, 0), fov=35, near=1, far=20)
SPHERE_SIZE = (96, 80)
TRANSFORM = np.array([[1.2, 0, 0, 0.1], [0, 1.0, 0, -0.1], [0, 0, 0.9, 0], [0, 0, 0, 1]])


@pytest.fixture(scope="module")
def sphere():
    lights = [DirectionalLight(direction=(-0.4, -0.5, -1.0)),
              PointLight(position=(2, 2, 3), color=(0.6, 0.8, 1.0), intensity=0.8,
                         attenuation=(1.0, 0.05, 0.01))]
    sc = _sphere_scene(lights, TRANSFORM)
    model = Model(sc, SPHERE_CAM, SPHERE_SIZE)
    refs = {m: reference_render(sc, SPHERE_CAM, mode=m, size=SPHERE_SIZE)
            for m in ("phong", "flat", "gouraud")}
    return sc, model, refs


@pytest.mark.parametrize("mode", ["phong", "flat", "gouraud"])
def test_lit_modes_match_numpy_model(sphere, mode):
    _, model, refs = sphere
    r = refs[mode]
    # coverage: a ray caster is not a rasteriser, but on this mesh no pixel centre is that close
    assert (r.coverage != model.hit).sum() <= 2
    expected = model.colour(mode)
    err = np.abs(r.color.astype(int) - expected)[model.inner]
    assert model.inner.sum() > 1500
    assert err.max() <= 1, (mode, err.max())
    d = np.abs(r.depth - model.depth)[model.inner]
    assert d.max() <= 1e-5 and np.median(d) <= 1e-6


def test_gouraud_is_really_per_vertex(sphere):
    _, model, refs = sphere
    g, p = refs["gouraud"].color.astype(int), refs["phong"].color.astype(int)
    # Near the highlight the coarse sphere's per-vertex colours cannot show the peak.
    highlight = model.inner & (p.sum(-1) >= np.percentile(p[model.inner].sum(-1), 95))
    assert np.abs(g - p)[highlight].max() >= 20
    # and Gouraud is NOT what VTK's own per-pixel shading gives
    assert np.abs(g - model.colour("phong"))[model.inner].max() >= 20


def test_flat_is_lit_per_pixel_with_one_normal_per_face():
    # Point light close to a single quad: the face normal is constant, the colour is not.
    mat = Material(color=(0.7, 0.7, 0.7), ka=0.1, kd=0.8, ks=0.0)
    sc = Scene(meshes=[quad(material=mat)], lights=[PointLight(position=(0.5, 0.5, 0.6))])
    r = reference_render(sc, CAM, mode="flat", size=(64, 64))
    m = Model(sc, CAM, (64, 64))
    tri0 = m.inner & (m.face == 0)
    vals = r.color[tri0].astype(int)
    assert vals.max() - vals.min() > 40  # varies inside one facet
    assert np.abs(r.color.astype(int) - m.colour("flat"))[m.inner].max() <= 1
    assert "PER PIXEL" in r.label


def test_backfaces_are_lit_two_sided_and_can_be_culled():
    # The quad seen from behind (clockwise on screen): lit with -n.
    mat = Material(color=(0.5, 0.5, 0.5), ka=0.0, kd=1.0, ks=0.0)
    back = Mesh(quad().vertices, [[0, 2, 1], [0, 3, 2]], material=mat)
    sc = Scene(meshes=[back], lights=[DirectionalLight(direction=(0, 0, -1))])
    r = reference_render(sc, CAM, mode="phong", size=(33, 33))
    assert r.color[16, 16].tolist() == [128, 128, 128]  # n.l = 1 after the flip: 0.5 -> 128
    assert not reference_render(sc, CAM, mode="phong", size=(33, 33),
                                cull_backfaces=True).coverage.any()


def test_zbuffer_nearest_wins_minimal_last_drawn_wins():
    near = quad(z=0.5, half=1.0, color=(1, 0, 0))    # drawn first, nearer
    far = quad(z=0.0, half=1.3, color=(0, 1, 0))     # drawn second, farther
    sc = Scene(meshes=[near, far])
    z = reference_render(sc, CAM, mode="zbuffer", size=(33, 33))
    m = reference_render(sc, CAM, mode="minimal", size=(33, 33))
    assert z.color[16, 16].tolist() == [255, 0, 0]
    assert m.color[16, 16].tolist() == [0, 255, 0]
    # minimal keeps the depth of the fragment it kept (the far quad, 8/9)
    assert abs(m.depth[16, 16] - 8 / 9) <= 1e-6 and z.depth[16, 16] < 8 / 9
    # the z-buffer again in later frames: the GL_ALWAYS switch does not leak
    assert reference_render(sc, CAM, mode="zbuffer", size=(33, 33)).color[16, 16].tolist() == \
        [255, 0, 0]
    # exactly equal depth: VTK's GL_LEQUAL lets the later one win
    tie = Scene(meshes=[quad(color=(1, 0, 0)), quad(color=(0, 1, 0))])
    assert reference_render(tie, CAM, "zbuffer", (33, 33)).color[16, 16].tolist() == [0, 255, 0]


def test_labels_are_honest():
    assert "per-vertex" in reference.LABELS["gouraud"]
    for mode in ("phong", "flat"):
        assert "gouraud" not in reference.LABELS[mode].lower()
        assert "per pixel" in reference.LABELS[mode].lower().replace("-", " ")
    assert "NO depth test" in reference.LABELS["minimal"]


def test_bad_arguments_and_shader_failure(monkeypatch):
    sc = Scene(meshes=[quad()], lights=[DirectionalLight((0, 0, -1))])
    with pytest.raises(ValueError, match="mode"):
        reference_render(sc, CAM, mode="blinn", size=(8, 8))
    with pytest.raises(ValueError, match="size"):
        reference_render(sc, CAM, size=(0, 8))
    from explorer.reference import vtk_scene

    good = vtk_scene.gouraud_shaders
    monkeypatch.setattr(vtk_scene, "gouraud_shaders",
                        lambda lights: (*good(lights)[:3], "this is not GLSL;"))
    with pytest.raises(RuntimeError, match="VTK failed"):
        reference_render(sc, CAM, mode="gouraud", size=(8, 8))
    monkeypatch.undo()
    assert reference_render(sc, CAM, mode="gouraud", size=(8, 8)).coverage.any()


def test_quantize_helper():
    assert quantize([0.5 / 255, 1.5 / 255, 2.0]).tolist() == [1, 2, 255]


def test_window_cache_is_bounded_and_reused():
    from explorer.reference.windows import WINDOWS

    sc = Scene(meshes=[quad()], lights=[DirectionalLight((0, 0, -1))])
    first = reference_render(sc, CAM, "phong", (20, 20)).color
    win = WINDOWS[(20, 20)]
    for k in range(reference.MAX_WINDOWS + 1):
        reference_render(sc, CAM, "zbuffer", (21 + k, 20))
    assert len(WINDOWS) == reference.MAX_WINDOWS
    assert (20, 20) not in WINDOWS          # least recently used went first
    assert np.array_equal(reference_render(sc, CAM, "phong", (20, 20)).color, first)
    assert WINDOWS[(20, 20)] is not win     # a fresh one, same picture
    again = WINDOWS[(20, 20)]
    reference_render(sc, CAM, "flat", (20, 20))
    assert WINDOWS[(20, 20)] is again       # reused while cached
