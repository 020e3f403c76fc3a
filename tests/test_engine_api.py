"""The engine's contract: validation, the stage cache and its skips, buffers, the pixel story."""
import subprocess
import sys

import numpy as np
import pytest

from explorer.scenes import build_scene, cube_mesh, quad_mesh
from pipeline import (MAX_IMAGE_SIDE, Camera, DirectionalLight, Material, Mesh, PointLight,
                      Scene, StageError, render)


@pytest.mark.parametrize("make, message", [
    (lambda: Mesh([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]), "finite"),
    (lambda: Mesh([[0, 0, np.inf], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]), "finite"),
    (lambda: Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]]), "out of range"),
    (lambda: Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, -1, 2]]), "out of range"),
    (lambda: Mesh(np.zeros((0, 3)), np.zeros((0, 3), int)), "empty"),
    (lambda: Mesh([[0, 0, 0]], np.zeros((0, 3), int)), "empty"),
    (lambda: Material(ka=-0.1), "ka"),
    (lambda: Material(n=-1), "Material.n"),
    (lambda: Material(ks=float("nan")), "ks"),
    (lambda: Camera.look_at((1, 2, 3), (1, 2, 3)), "eye == target"),
    (lambda: Camera.look_at((0, 0, 5), (0, 0, 0), up=(0, 0, 1)), "parallel"),
    (lambda: Camera.look_at((0, 0, 5), (0, 0, 0), near=0), "near"),
    (lambda: Camera.look_at((0, 0, 5), (0, 0, 0), near=1, far=1), "far"),
    (lambda: Camera.look_at((0, 0, 5), (0, 0, 0), fov=180), "fov"),
    (lambda: Camera.look_at((0, 0, 5), (0, 0, 0), fov=0), "fov"),
    (lambda: DirectionalLight(direction=(0, 0, 0)), "zero vector"),
    (lambda: PointLight(intensity=-1), "intensity"),
])
def test_bad_input_is_named(make, message):
    with pytest.raises(ValueError, match=message):
        make()


@pytest.mark.parametrize("size, message", [((0, 10), "positive"), ((10, -1), "positive"),
                                           ((MAX_IMAGE_SIDE + 1, 10), "limit"),
                                           ("big", "size")])
def test_bad_image_size(size, message):
    scene = Scene([quad_mesh()], [])
    with pytest.raises(ValueError, match=message):
        render(scene, Camera.look_at((0, 0, 4), (0, 0, 0)), size=size)


def test_polygon_faces_are_triangulated():
    quad = Mesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2, 3]])
    assert quad.faces.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_mesh_arrays_are_read_only_and_assignment_bumps_the_version():
    m = cube_mesh()
    with pytest.raises(ValueError):
        m.vertices[0, 0] = 5.0
    v = m.version
    m.vertices = m.vertices * 2
    assert m.version == v + 1


def records(frame):
    return {r.name: r for r in frame.stages}


def test_a_material_change_reruns_shading_only():
    scene, cam = build_scene("sphere", tessellation=16)
    render(scene, cam, "phong", (64, 64))
    scene.meshes[0].material = Material(ks=0.9, n=64)
    f = records(render(scene, cam, "phong", (64, 64)))
    for name in ("vertex", "clip", "project", "rasterize", "depth", "interpolate", "lighting"):
        assert f[name].skipped and "cached" in f[name].skipped, name
    assert f["shade"].skipped is None


def test_a_light_change_reruns_lighting_and_shading():
    scene, cam = build_scene("sphere", tessellation=16)
    render(scene, cam, "phong", (64, 64))
    scene.lights[0] = PointLight((1, 2, 3))
    f = records(render(scene, cam, "phong", (64, 64)))
    assert f["interpolate"].skipped and f["lighting"].skipped is None and f["shade"].skipped is None
    scene.lights.append(DirectionalLight((0, 0, -1)))
    g = render(scene, cam, "phong", (64, 64))
    assert records(g)["lighting"].skipped is None and "diffuse[1]" in g.terms


def test_geometry_and_camera_changes_rerun_everything():
    scene, cam = build_scene("sphere", tessellation=16)
    render(scene, cam, "phong", (64, 64))
    scene.meshes[0].vertices = scene.meshes[0].vertices * 0.9
    assert records(render(scene, cam, "phong", (64, 64)))["vertex"].skipped is None
    cam2 = Camera.look_at((0, 1, 4), (0, 0, 0))
    assert records(render(scene, cam2, "phong", (64, 64)))["rasterize"].skipped is None


def test_cached_results_equal_fresh_ones():
    scene, cam = build_scene("overlap")
    render(scene, cam, "phong", (64, 64))
    scene.meshes[1].material = Material(color=(0.2, 0.9, 0.2), ks=0.8, n=8)
    cached = render(scene, cam, "phong", (64, 64))
    fresh = render(scene, cam, "phong", (64, 64), cache=False)
    np.testing.assert_array_equal(cached.color, fresh.color)


@pytest.mark.parametrize("conventions, precision", [("textbook", "float64"), ("vtk", "float32")])
def test_gouraud_after_phong_reuses_the_gbuffer_and_is_the_gouraud_frame(conventions, precision):
    """Only Gouraud keeps the barycentric weights the interpolation finds on its way; a Phong
    frame's cached G-buffer computes them when Gouraud first reads them — the same numbers
    (clipped faces included: the camera is inside the sphere's near-plane reach)."""
    for clipped, cam in ((False, build_scene("sphere", tessellation=24)[1]),
                         (True, Camera.look_at((0.0, 0.3, 1.02), (0.0, -0.5, 0.0), fov=70,
                                               near=0.1, far=10))):
        scene, _ = build_scene("sphere", tessellation=24)
        kw = dict(conventions=conventions, precision=precision)
        phong = render(scene, cam, "phong", (72, 60), **kw)
        assert phong.triangles["clipped"].any() == clipped
        assert phong.gbuffer._weights is None             # not kept: Phong does not read them
        cached = render(scene, cam, "gouraud", (72, 60), **kw)
        assert "cached" in str(records(cached)["interpolate"].skipped)
        fresh = render(scene, cam, "gouraud", (72, 60), cache=False, **kw)
        assert fresh.gbuffer._weights is not None
        np.testing.assert_array_equal(cached.gbuffer.weights, fresh.gbuffer.weights)
        np.testing.assert_array_equal(cached.color, fresh.color)
        np.testing.assert_array_equal(cached.rgb8(), fresh.rgb8())


def test_interpolation_follows_new_vertices_in_either_precision():
    """The float copies of a static mesh's positions and normals are kept between frames: new
    vertices (a new array) are seen at once, and float32 and float64 frames keep their own."""
    scene, cam = build_scene("sphere", tessellation=24)
    frames = {}
    for step in range(2):
        if step:
            scene.meshes[0].vertices = scene.meshes[0].vertices * 1.1
        for precision in ("float32", "float64", "float32"):
            frames[step, precision] = render(scene, cam, "phong", (64, 64), cache=False,
                                             precision=precision)
    fresh, _ = build_scene("sphere", tessellation=24)
    fresh.meshes[0].vertices = np.array(fresh.meshes[0].vertices) * 1.1
    from pipeline.fast import interpolate as R
    for precision in ("float32", "float64"):
        R._LAST_SURFACE = (None, None, {})          # (computed afresh: nothing kept)
        expect = render(fresh, cam, "phong", (64, 64), cache=False, precision=precision)
        np.testing.assert_array_equal(frames[1, precision].position, expect.position)
        np.testing.assert_array_equal(frames[1, precision].normal, expect.normal)
        assert not np.array_equal(frames[0, precision].position, expect.position)


def test_the_copies_kept_of_a_mesh_go_with_it():
    """The per-frame copies kept for a static mesh (its positions component-major, its float
    positions and normals) are dropped when the mesh's arrays are: a discarded big scene holds
    no memory."""
    import gc
    from pipeline import vertex as V
    from pipeline.fast import interpolate as R
    scene, cam = build_scene("sphere", tessellation=24)
    # (the NumPy fast path's copies: the compiled kernels read the float64 arrays themselves)
    render(scene, cam, "phong", (48, 48), cache=False, precision="float32", backend="numpy")
    assert R._LAST_SURFACE[2] and V._LAST_CM[1] is not None
    del scene
    gc.collect()
    assert R._LAST_SURFACE == (None, None, {}) and V._LAST_CM == (None, None)


def test_zero_terms_and_dark_lights_are_not_computed():
    scene, cam = build_scene("sphere", tessellation=16,
                             lights=[DirectionalLight((0, 0, -1)), PointLight((1, 1, 3), intensity=0)])
    scene.meshes[0].material = Material(ka=0.1, kd=0.6, ks=0.0)
    f = render(scene, cam, "phong", (48, 48))
    notes = " ".join(records(f)["shade"].notes)
    assert "k_s = 0" in notes and "light 1 not computed" in notes
    assert f.terms["specular"].max() == 0 and f.terms["diffuse[1]"].max() == 0


def test_unlit_modes_say_so():
    scene, cam = build_scene("cube")
    f = render(scene, cam, "zbuffer", (32, 32))
    assert "unlit" in records(f)["lighting"].skipped


def test_buffers_are_documented_shapes_dtypes_and_backgrounds():
    scene, cam = build_scene("cube")
    f = render(scene, cam, "phong", (40, 30))
    bg = f.face < 0
    assert bg.any() and (~bg).any()
    assert f.color.shape == (30, 40, 3) and f.color.dtype == np.float64
    assert f.rgb8().dtype == np.uint8
    assert f.depth.shape == (30, 40) and (f.depth[bg] == 1.0).all()
    assert f.face.dtype == np.int64 and (f.face[bg] == -1).all()
    assert (f.coverage[bg] == 0).all() and (f.bary[bg] == 0).all()
    assert (f.normal[bg] == 0).all() and (f.position[bg] == 0).all()
    assert set(f.terms) >= {"ambient", "diffuse", "specular", "diffuse[0]", "specular[0]"}
    assert f.vertices["clip"].shape == (24, 4) and f.vertices["window"].shape == (24, 3)
    assert set(f.triangles) >= {"culled", "clipped", "degenerate", "offscreen"}
    assert [r.name for r in f.stages] == ["vertex", "clip", "project", "rasterize", "depth",
                                          "interpolate", "lighting", "shade", "output"]


def test_rgb8_rounds_half_up():
    scene = Scene([quad_mesh(4)], [], ambient=(1, 1, 1))
    scene.meshes[0].material = Material(color=(0.5 / 255, 1.5 / 255, 1.0), ka=1.0)
    f = render(scene, Camera.look_at((0, 0, 3), (0, 0, 0)), "phong", (8, 8))
    assert f.rgb8()[4, 4].tolist() == [1, 2, 255]


def test_pixel_story_agrees_with_the_buffers():
    scene, cam = build_scene("overlap", lights=[PointLight((2, 3, 4)), DirectionalLight((0, -1, -1))])
    for mode in ("flat", "gouraud", "phong"):
        f = render(scene, cam, mode, (96, 96))
        y, x = np.argwhere(f.coverage >= 2)[len(np.argwhere(f.coverage >= 2)) // 2]
        s = f.explain(x, y)
        visible = [fr for fr in s.fragments if "VISIBLE" in fr["verdict"]]
        assert len(visible) == 1 and visible[0]["face"] == f.face[y, x] == s.visible["face"]
        assert len(s.fragments) == f.coverage[y, x]
        np.testing.assert_allclose(s.terms["diffuse[0]"], f.terms["diffuse[0]"][y, x])
        assert len(s.sites) == (3 if mode == "gouraud" else 1)
        site = s.sites[0]
        assert set(site["lights"][0]) >= {"l", "h", "r", "n.l", "n.h", "v.r", "diffuse", "specular"}
        if mode == "phong":
            np.testing.assert_allclose(site["lights"][0]["diffuse"], f.terms["diffuse[0]"][y, x])
            np.testing.assert_allclose(s.color, f.color[y, x])
        assert "VISIBLE" in str(s)
    with pytest.raises(ValueError, match="outside"):
        f.explain(96, 0)


def test_substituted_stage_errors_name_the_stage():
    scene, cam = build_scene("cube")

    def broken(n, l, kd, color, I):
        raise ZeroDivisionError("oops")

    with pytest.raises(StageError, match="stage 'diffuse'.*ZeroDivisionError"):
        render(scene, cam, "phong", (16, 16), overrides={"diffuse": broken})
    with pytest.raises(StageError, match="NaN"):
        render(scene, cam, "phong", (16, 16),
               overrides={"diffuse": lambda n, l, kd, c, I: np.full(n.shape, np.nan)})
    with pytest.raises(ValueError, match="unknown stage"):
        render(scene, cam, "phong", (16, 16), overrides={"difuse": broken})


def test_substituting_the_engine_own_functions_changes_nothing():
    from pipeline import depth, rasterize, shade

    scene, cam = build_scene("overlap")
    own = {"edge_function": rasterize.edge_function, "depth_test": depth.depth_test_less,
           "perspective_barycentrics": rasterize.perspective_barycentrics,
           "diffuse": shade.diffuse, "specular_blinn": shade.specular_blinn,
           "ambient": shade.ambient, "light_vector": shade.light_vector}
    a = render(scene, cam, "phong", (64, 64), cache=False)
    b = render(scene, cam, "phong", (64, 64), overrides=own, cache=False)
    assert b.stage("rasterize").counts["readable_path"]
    np.testing.assert_array_equal(a.face, b.face)
    np.testing.assert_array_equal(a.coverage, b.coverage)
    np.testing.assert_allclose(a.color, b.color, atol=1e-12)


def test_reversed_depth_test_shows_the_farthest():
    scene, cam = build_scene("overlap")
    a = render(scene, cam, "zbuffer", (64, 64))
    b = render(scene, cam, "zbuffer", (64, 64), overrides={"depth_test": lambda zn, zo: zn > zo})
    # Where several fragments meet, the farthest now wins: its depth is the maximum.
    many = a.coverage >= 2
    assert (b.depth[many] >= a.depth[many]).all() and (b.depth[many] > a.depth[many]).mean() > 0.9


def test_cli_render_writes_pngs_and_reports_bad_input(tmp_path):
    from PIL import Image

    for buf in ("color", "depth", "normal", "face", "coverage", "specular[0]"):
        out = tmp_path / f"{buf}.png"
        r = subprocess.run([sys.executable, "-m", "explorer.cli", "render", "cube-60", "--size",
                            "40x30", "--buffer", buf, "--out", str(out)],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert Image.open(out).size == (40, 30)
    out = tmp_path / "ortho.png"
    r = subprocess.run([sys.executable, "-m", "explorer.cli", "render", "sphere", "--ortho", "3",
                        "--size", "32x32", "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    img = np.asarray(Image.open(out))
    assert (img[16, 16] > 0).any() and (img[0, 0] == 0).all()   # sphere centred, background
    r = subprocess.run([sys.executable, "-m", "explorer.cli", "render", "no-such-scene",
                        "--out", str(tmp_path / "x.png")], capture_output=True, text=True)
    assert r.returncode == 2 and "unknown scene" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "bad.obj"
    bad.write_text("this is not a mesh\n")
    r = subprocess.run([sys.executable, "-m", "explorer.cli", "render", str(bad),
                        "--out", str(tmp_path / "x.png")], capture_output=True, text=True)
    assert r.returncode == 2 and "bad.obj" in r.stderr and "Traceback" not in r.stderr


def test_rgb8_from_visible_pixels_equals_quantised_colour():
    from pipeline.output import to_rgb8

    scene, cam = build_scene("overlap")
    scene.background = (0.2, 0.5, 1.0)
    for mode in ("minimal", "gouraud", "phong"):
        f = render(scene, cam, mode, (64, 48))
        np.testing.assert_array_equal(f.rgb8(), to_rgb8(f.color))
        assert not f.rgb8().flags.writeable and not f.color.flags.writeable


def test_switching_back_and_forth_finds_both_in_the_cache():
    scene, cam = build_scene("sphere", tessellation=12)
    render(scene, cam, "minimal", (48, 48))
    render(scene, cam, "zbuffer", (48, 48))
    again = records(render(scene, cam, "minimal", (48, 48)))
    assert again["rasterize"].skipped and "cached" in again["rasterize"].skipped
    scene, cam = build_scene("sphere", tessellation=12)     # two keys per stage: a fresh scene
    render(scene, cam, "phong", (48, 48))
    render(scene, cam, "phong", (48, 48), conventions="vtk")
    back = records(render(scene, cam, "phong", (48, 48)))
    assert back["rasterize"].skipped and back["interpolate"].skipped
