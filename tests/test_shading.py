"""Shading: the lecture's laws, exact values, convergence, and never a NaN."""
import numpy as np
import pytest

from explorer.scenes import build_scene, quad_mesh
from pipeline import Camera, DirectionalLight, Material, Mesh, PointLight, Scene, render, shade
from pipeline.fast import lighting as fast_lighting
from pipeline.stages import DEFAULTS


def test_lambert_cosine_law_on_the_rotated_cube():
    # cube-60: light travels along -z, the front face is turned 60° away: it receives cos 60°.
    scene, cam = build_scene("cube-60")
    mat = scene.meshes[0].material
    f = render(scene, cam, "phong", (160, 160))
    n = f.normal
    front = (f.face >= 0) & np.isclose(n[..., 2], 0.5, atol=1e-9)    # the turned front face
    side = (f.face >= 0) & np.isclose(n[..., 2], np.cos(np.radians(30)), atol=1e-9)
    assert front.sum() > 500 and side.sum() > 500
    full = mat.kd * np.asarray(mat.color)
    np.testing.assert_allclose(f.terms["diffuse"][front],
                               np.broadcast_to(0.5 * full, (front.sum(), 3)), rtol=1e-12)
    np.testing.assert_allclose(f.terms["diffuse"][side],
                               np.broadcast_to(np.cos(np.radians(30)) * full, (side.sum(), 3)),
                               rtol=1e-12)
    # The unrotated cube's front face receives all of it: exactly twice as much.
    straight, cam = build_scene("cube", lights=[DirectionalLight((0, 0, -1))])
    g = render(straight, cam, "phong", (160, 160))
    face_on = (g.face >= 0) & np.isclose(g.normal[..., 2], 1.0)
    np.testing.assert_allclose(g.terms["diffuse"][face_on],
                               np.broadcast_to(full, (face_on.sum(), 3)), rtol=1e-12)


def ray_cast_sphere(scene, cam, size, specular):
    """Exact per-pixel shading of the TRUE unit sphere: (color (H, W, 3), hit mask, cos of the
    angle between normal and view ray)."""
    W, H = size
    rows, cols = np.mgrid[0:H, 0:W]
    t = np.tan(np.radians(cam.fov / 2))
    view = cam.view_matrix()
    d_view = np.stack([((cols + 0.5) / W * 2 - 1) * t * W / H, (1 - (rows + 0.5) / H * 2) * t,
                       -np.ones(rows.shape)], -1)
    d = d_view @ view[:3, :3]                     # view -> world (rotation part, transposed)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    e = np.asarray(cam.eye)
    b = d @ e
    disc = b ** 2 - (e @ e - 1)
    hit = disc > 0
    s = -b - np.sqrt(np.where(hit, disc, 0))
    P = e + s[..., None] * d
    n = P.reshape(-1, 3)
    v = -d.reshape(-1, 3)
    mat = scene.meshes[0].material
    fns = dict(DEFAULTS)
    out = shade.shade_points(n, n, v, scene.lights, mat, scene.ambient, fns,
                             specular="specular_" + specular)
    L = out["ambient"] + sum(x for x in out["diffuse"] + out["specular"] if x is not None)
    grazing = np.einsum("ij,ij->i", n, v).reshape(H, W)
    return np.clip(L, 0, 1).reshape(H, W, 3), hit, grazing


@pytest.mark.parametrize("specular", ["blinn", "phong"])
def test_phong_shading_of_a_fine_sphere_converges_to_the_true_sphere(specular):
    size = (96, 96)
    errors = []
    for tess in (8, 16, 32, 64):
        scene, cam = build_scene("sphere", tessellation=tess,
                                 lights=[PointLight((3, 4, 6)), DirectionalLight((1, -1, -1), intensity=0.4)])
        f = render(scene, cam, "phong", size, specular=specular)
        truth, hit, cosv = ray_cast_sphere(scene, cam, size, specular)
        inner = hit & (f.face >= 0) & (cosv > 0.3)         # away from the silhouette
        errors.append(np.abs(f.color[inner] - truth[inner]).max())
    assert errors[-1] < 0.01, errors
    assert all(b < a for a, b in zip(errors, errors[1:])), errors   # monotone convergence
    assert errors[-1] < errors[0] / 8, errors


def test_gouraud_misses_the_highlight_that_phong_catches():
    # A coarse sphere with a tight highlight between vertices: per-vertex lighting loses it.
    scene, cam = build_scene("sphere", tessellation=8, lights=[DirectionalLight((0.3, 0.2, -1))])
    scene.meshes[0].material = Material(ka=0.0, kd=0.3, ks=1.0, n=200)
    phong = render(scene, cam, "phong", (96, 96))
    gouraud = render(scene, cam, "gouraud", (96, 96))
    assert phong.terms["specular"].max() > 0.9
    assert gouraud.terms["specular"].max() < 0.5 * phong.terms["specular"].max()


def test_flat_shading_is_one_colour_per_face():
    scene, cam = build_scene("icosphere", tessellation=2, lights=[PointLight((2, 2, 3))])
    f = render(scene, cam, "flat", (96, 96))
    cov = f.face >= 0
    for fid in np.unique(f.face[cov])[:40]:
        c = f.color[f.face == fid]
        assert np.ptp(c, axis=0).max() == 0.0


def test_phong_and_blinn_reflect_the_lecture_formulas():
    rng = np.random.default_rng(3)
    n = shade.normalize(rng.normal(size=(200, 3)))
    l = shade.normalize(rng.normal(size=(200, 3)))
    v = shade.normalize(rng.normal(size=(200, 3)))
    r = shade.reflect(n, l)
    np.testing.assert_allclose(r, 2 * np.sum(n * l, 1)[:, None] * n - l)
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), 1.0)
    # The angle of reflection equals the angle of incidence, in the plane of n and l.
    np.testing.assert_allclose(np.sum(r * n, 1), np.sum(l * n, 1))
    h = shade.half_vector(l, v)
    np.testing.assert_allclose(np.sum(h * l, 1), np.sum(h * v, 1))
    I = np.array([1.0, 0.5, 0.25])
    sb = shade.specular_blinn(n, l, v, 0.7, (1, 1, 1), I, 16)
    nl, nh = np.sum(n * l, 1), np.sum(n * h, 1)
    expect = np.where(nl > 0, np.clip(nh, 0, 1) ** 16, 0)[:, None] * 0.7 * I
    np.testing.assert_allclose(sb, expect, atol=1e-15)


@pytest.mark.parametrize("specular", ["blinn", "phong", "vtk"])
def test_factored_fast_path_equals_the_term_functions(specular):
    rng = np.random.default_rng(5)
    P = rng.normal(size=(500, 3))
    n = shade.normalize(rng.normal(size=(500, 3)))
    n[:5] = 0                                   # vanished normals: no light, no NaN
    eye = np.array([0.3, -0.2, 5.0])
    forward = shade.normalize(np.array([[0.2, 0.1, -1.0]]))[0]
    lights = [PointLight((1, 2, 3), color=(1, 0.5, 0.2), attenuation=(1, 0.1, 0.05)),
              DirectionalLight((0, -1, 0), intensity=0.7), PointLight((0, 0, 0), intensity=0)]
    fns = dict(DEFAULTS)
    fns["specular_vtk"] = shade.specular_vtk
    cases = [(Material(ka=0.2, kd=0.5, ks=0.8, n=20), None), (Material(ks=0.5, n=0), None),
             (Material(kd=0, ks=0, n=1e6), None), (Material(ka=0.1, kd=0.6, ks=0.9, n=7), forward)]
    for mat, fwd in cases:
        v = shade.view_vector(P, eye, fwd)
        slow = shade.shade_points(P, n, v, lights, mat, (0.3, 0.3, 0.3), fns,
                                  specular="specular_" + specular)
        # (component-major input, as the engine passes it: transposed views of (3, N) arrays)
        fast = fast_lighting.combine(fast_lighting.light_factors(np.ascontiguousarray(P.T).T, n, eye, fwd,
                                                 lights, specular, block=128), mat,
                             (0.3, 0.3, 0.3), len(P))
        assert not any(np.isnan(np.asarray(t)).any() for t in fast["diffuse"] + fast["specular"]
                       if t is not None)
        np.testing.assert_allclose(fast["ambient"], slow["ambient"])
        for key in ("diffuse", "specular"):
            for a, b in zip(fast[key], slow[key]):
                # the fast path skips a zero term (None); the stage functions compute it
                a = np.zeros((len(P), 3)) if a is None else a
                b = np.zeros((len(P), 3)) if b is None else b
                np.testing.assert_allclose(a, b, atol=1e-12)


def test_several_coloured_lights_add_up():
    scene, cam = build_scene("sphere", tessellation=24,
                             lights=[PointLight((3, 0, 3), color=(1, 0, 0)),
                                     DirectionalLight((1, 0, -1), color=(0, 0, 1), intensity=0.5)])
    f = render(scene, cam, "phong", (64, 64))
    total = f.terms["ambient"] + f.terms["diffuse"] + f.terms["specular"]
    np.testing.assert_allclose(f.terms["diffuse"], f.terms["diffuse[0]"] + f.terms["diffuse[1]"])
    cov = f.face >= 0
    np.testing.assert_allclose(f.color[cov], np.clip(total[cov], 0, 1))
    assert f.terms["diffuse[0]"][..., 1:].max() == 0        # the red light adds only red
    assert f.terms["diffuse[1]"][..., :2].max() == 0


def test_directional_versus_point_light():
    # A plane facing +z: under a directional light n·l is the same everywhere; under a nearby
    # point light it peaks under the light and falls off with the angle.
    plane = quad_mesh(4.0)
    cam = Camera.look_at((0, 0, 6), (0, 0, 0))
    d = render(Scene([plane], [DirectionalLight((0, 0, -1))]), cam, "phong", (64, 64))
    p = render(Scene([plane], [PointLight((0, 0, 1))]), cam, "phong", (64, 64))
    cov = d.face >= 0
    assert np.ptp(d.terms["diffuse"][cov][:, 0]) < 1e-12
    centre, corner = p.terms["diffuse"][32, 32, 0], p.terms["diffuse"][1, 1, 0]
    assert centre > 0.99 * 0.7 * 0.8 and corner < 0.5 * centre
    # Exactly the cosine: at a point (x, y, 0) the light at height 1 gives n·l = 1/sqrt(1 + r^2).
    P = p.position[cov]
    expect = 0.7 * 0.8 / np.sqrt(1 + P[:, 0] ** 2 + P[:, 1] ** 2)
    np.testing.assert_allclose(p.terms["diffuse"][cov][:, 0], expect, rtol=1e-12)


@pytest.mark.parametrize("n", [0.0, 1e-3, 1.0, 32.0, 1e6])
def test_no_nan_for_any_exponent_and_degenerate_inputs(n):
    # Zero-length normals, a light exactly at a vertex, n from 0 to 1e6.
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]])
    mesh = Mesh(v, [[0, 1, 2], [1, 3, 2]], normals=[[0, 0, 0], [0, 0, 1], [0, 0, 1], [0, 0, 0]],
                material=Material(ks=1.0, n=n))
    scene = Scene([mesh], [PointLight((0, 0, 0)), PointLight((0.5, 0.5, 0)),
                           DirectionalLight((0, 0, -1))])
    cam = Camera.look_at((0.5, 0.5, 2), (0.5, 0.5, 0))
    for mode in ("flat", "gouraud", "phong"):
        for spec in ("blinn", "phong"):
            f = render(scene, cam, mode, (48, 48), specular=spec, precision="float32")
            for name, buf in [("color", f.color), ("normal", f.normal)] + list(f.terms.items()):
                assert np.isfinite(buf).all(), (mode, spec, name)
            assert f.color.min() >= 0 and f.color.max() <= 1


def test_exponent_narrows_the_lobe():
    scene, cam = build_scene("sphere", tessellation=48, lights=[DirectionalLight((0, 0, -1))])
    widths = []
    for n in (4, 16, 64, 256):
        scene.meshes[0].material = Material(ks=1.0, n=n)
        f = render(scene, cam, "phong", (96, 96))
        widths.append(int((f.terms["specular"][..., 0] > 0.5).sum()))
    assert all(b < a for a, b in zip(widths, widths[1:])), widths
    # cos^n α > 1/2 ⇔ α < acos(2^(-1/n)): the area of the lobe shrinks roughly like 1/n.
    assert 2.5 < widths[1] / widths[2] < 6


def test_orthographic_camera_uses_a_constant_view_vector():
    scene, _ = build_scene("sphere", tessellation=24)
    cam = Camera.orthographic((0, 0, 5), (0, 0, 0), height=2.5)
    f = render(scene, cam, "phong", (64, 64))
    story = f.explain(32, 20)
    np.testing.assert_allclose(story.sites[0]["v"], [0, 0, 1], atol=1e-12)
