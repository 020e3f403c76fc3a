"""The shader contract: a user's fragment shader run at the mode's shading sites."""
import dataclasses
import pickle
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from pipeline import (Camera, DirectionalLight, Material, Mesh, PointLight, Scene, ShadingSites,
                      SiteLight, StageError, lecture_model, render)

LIT = ("flat", "gouraud", "phong")
SUN = (-0.4, -0.6, -0.7)


def sphere_and_box(lights=None):
    ico = trimesh.creation.icosphere(subdivisions=3)
    box = trimesh.creation.box()
    return Scene([Mesh(ico.vertices, ico.faces, normals=ico.vertices,
                       material=Material(color=(0.8, 0.5, 0.3), ka=0.1, kd=0.6, ks=0.5, n=40)),
                  Mesh(box.vertices + [0.9, 0, 0], box.faces, name="box",
                       material=Material(color=(0.2, 0.5, 0.9), ka=0.2, kd=0.5, ks=0.7, n=10,
                                         specular_color=(1, 0.8, 0.7)))],
                 lights if lights is not None else
                 [DirectionalLight(SUN), PointLight((2, 3, 2), attenuation=(0.5, 0.2, 0.1)),
                  DirectionalLight((0, 0, -1), intensity=0.0)], ambient=(0.3, 0.3, 0.4))


def inside_box():
    """The camera inside a box: its faces are seen from behind (two-sided lighting's case)."""
    big = trimesh.creation.box(extents=(4, 4, 4))
    ico = trimesh.creation.icosphere(subdivisions=2)
    scene = Scene([Mesh(big.vertices, big.faces),
                   Mesh(ico.vertices * 0.5, ico.faces, normals=ico.vertices)],
                  [PointLight((0.5, 0.5, 0.5)), DirectionalLight((0, -1, -1))])
    return scene, Camera.look_at((0.3, 0.2, 1.9), (0, 0, 0), fov=70, near=0.2)


CAMERAS = {"perspective": Camera.look_at((0.5, 0.3, 3), (0, 0, 0), fov=45),
           "orthographic": Camera.orthographic((0.5, 1, 3), (0, 0, 0), height=3)}


@pytest.mark.parametrize("mode", LIT)
@pytest.mark.parametrize("setup", ["perspective", "orthographic", "inside two-sided",
                                   "vtk blinn", "vtk inside"])
def test_the_lecture_model_as_a_shader_is_the_built_in_image(mode, setup):
    kw = {}
    if setup in CAMERAS:
        scene, cam = sphere_and_box(), CAMERAS[setup]
    elif setup == "vtk blinn":
        scene, cam, kw = sphere_and_box(), CAMERAS["orthographic"], dict(conventions="vtk",
                                                                          specular="blinn")
    else:
        (scene, cam), kw = inside_box(), dict(two_sided=True)
        if setup == "vtk inside":
            kw = dict(conventions="vtk", specular="blinn")
    built_in = render(scene, cam, mode, (96, 72), cache=False, **kw)
    mine = render(scene, cam, mode, (96, 72), cache=False, shader=lecture_model, **kw)
    if "inside" in setup:
        assert (~built_in.front & (built_in.face >= 0)).sum() > 1000   # back faces lit
    np.testing.assert_array_equal(mine.face, built_in.face)
    assert np.abs(mine.color - built_in.color).max() <= 1e-12
    unclamped = sum(built_in.terms[k] for k in ("ambient", "diffuse", "specular"))
    assert np.abs(mine.terms["shader"] - unclamped).max() <= 1e-12
    np.testing.assert_array_equal(mine.rgb8(), built_in.rgb8())


def toon(s):
    """Three bands of max(0, n·l) of the first light, times the material colour."""
    nl = np.maximum(np.einsum("ij,ij->i", s.n, s.lights[0].l), 0)
    return np.floor(nl * 3)[:, None] / 3 * np.asarray(s.material.color)


def test_toon_at_each_pixel_equals_an_independent_computation():
    scene = sphere_and_box([DirectionalLight(SUN)])
    cam = CAMERAS["perspective"]
    f = render(scene, cam, "phong", (120, 90), shader=toon)
    l = -np.asarray(SUN) / np.linalg.norm(SUN)
    nl = np.clip(f.normal @ l, 0, None)
    colors = np.array([m.material.color for m in scene.meshes])
    want = np.floor(nl * 3)[..., None] / 3 * colors[np.maximum(f.mesh, 0)]
    want[f.face < 0] = 0
    band_edge = np.abs(nl * 3 - np.round(nl * 3)) < 1e-9      # rounding may pick either band
    assert np.abs(f.terms["shader"] - want)[~band_edge].max() <= 1e-12
    assert len(np.unique(f.rgb8().reshape(-1, 3), axis=0)) <= 2 * 4 + 1   # bands and background


def test_where_the_shader_runs_shows():
    """Flat: one colour per face; Gouraud: the vertex bands blend across faces, so it takes
    many more colours than the three bands; Phong: the bands themselves, sharp."""
    scene = sphere_and_box([DirectionalLight(SUN)])
    cam = CAMERAS["perspective"]
    frames = {m: render(scene, cam, m, (120, 90), shader=toon) for m in LIT}
    flat = frames["flat"]
    for face in np.unique(flat.face[flat.face >= 0])[:200]:
        assert len(np.unique(flat.color[flat.face == face], axis=0)) == 1
    n_colors = {m: len(np.unique(f.rgb8().reshape(-1, 3), axis=0)) for m, f in frames.items()}
    assert n_colors["phong"] <= 9 < n_colors["gouraud"]
    differ = np.abs(frames["gouraud"].color - frames["phong"].color).max(axis=2) > 1e-9
    # ... exactly where interpolation shows: on the sphere, a pixel whose face's three vertices
    # and itself fall in one band has that band's colour in both; the others differ (most).
    l = -np.asarray(SUN) / np.linalg.norm(SUN)
    sphere = scene.meshes[0]
    band_v = np.floor(np.clip(sphere.vertex_normals @ l, 0, None) * 3)
    ph = frames["phong"]
    on = ph.mesh == 0
    fv = band_v[sphere.faces[ph.face[on]]]                  # (N, 3) the vertices' bands
    band_px = np.floor(np.clip(ph.normal[on] @ l, 0, None) * 3)
    same = (fv == band_px[:, None]).all(axis=1)
    assert same.sum() > 1000 and (~same).sum() > 300
    assert not differ[on][same].any()
    assert differ[on][~same].mean() > 0.5


def test_the_sites_are_what_the_contract_says():
    seen = {}

    def spy(s):
        seen.setdefault(s.kind, []).append(s)
        return lecture_model(s)

    scene, cam = sphere_and_box(), CAMERAS["perspective"]
    frames = {m: render(scene, cam, m, (96, 72), cache=False, shader=spy) for m in LIT}
    assert set(seen) == {"face", "vertex", "pixel"}
    for kind, sites in seen.items():
        assert len(sites) == 2                                  # one call per mesh on screen
        for s in sites:
            assert isinstance(s, ShadingSites) and dataclasses.is_dataclass(s)
            K = len(s.P)
            for a in (s.P, s.n, s.v):
                assert a.shape == (K, 3) and a.dtype == np.float64
            np.testing.assert_allclose(np.linalg.norm(s.n, axis=1), 1, atol=1e-12)
            np.testing.assert_allclose(s.v, (np.asarray(cam.eye) - s.P) /
                                       np.linalg.norm(np.asarray(cam.eye) - s.P, axis=1)[:, None],
                                       atol=1e-12)
            assert len(s.lights) == 2                           # the light of intensity 0: off
            for light in s.lights:
                assert isinstance(light, SiteLight)
                np.testing.assert_allclose(np.linalg.norm(light.l, axis=1), 1, atol=1e-12)
                np.testing.assert_allclose(light.h, (light.l + s.v) / np.linalg.norm(
                    light.l + s.v, axis=1)[:, None], atol=1e-12)
                nl = np.einsum("ij,ij->i", s.n, light.l)[:, None]
                np.testing.assert_allclose(light.r, 2 * nl * s.n - light.l, atol=1e-12)
            assert s.lights[0].I.shape == (3,) and s.lights[1].I.shape == (K, 3)
            np.testing.assert_array_equal(s.ambient, [0.3, 0.3, 0.4])
            assert isinstance(s.material, Material)
    # Phong's sites are the visible pixels, at the G-buffer's positions and normals.
    f = frames["phong"]
    P = np.concatenate([s.P for s in seen["pixel"]])
    assert len(P) == (f.face >= 0).sum()
    # Flat's sites are the visible faces' centroids.
    fl = frames["flat"]
    assert sum(len(s.P) for s in seen["face"]) == len(np.unique(fl.face[fl.face >= 0]))
    with pytest.raises(dataclasses.FrozenInstanceError):
        seen["face"][0].kind = "pixel"


def test_the_sites_rebuilt_elsewhere_as_a_namespace_shade_the_same():
    """What a sandbox gets: the sites pickled, rebuilt as plain namespaces (no methods)."""
    got = []
    scene, cam = sphere_and_box(), CAMERAS["perspective"]
    render(scene, cam, "phong", (64, 48), shader=lambda s: got.append(s) or lecture_model(s))
    s = pickle.loads(pickle.dumps(got[0]))
    ns = SimpleNamespace(**{k: getattr(s, k) for k in ("kind", "P", "n", "v", "ambient")},
                         material=SimpleNamespace(**dataclasses.asdict(s.material)),
                         lights=[SimpleNamespace(**dataclasses.asdict(li)) for li in s.lights])
    np.testing.assert_array_equal(lecture_model(ns), lecture_model(got[0]))


@pytest.mark.parametrize("bad, message", [
    (lambda s: np.zeros((len(s.P), 4)), "returned shape"),
    (lambda s: np.zeros((3,)), "returned shape"),
    (lambda s: np.full((len(s.P), 3), np.nan), "NaN"),
    (lambda s: np.full((len(s.P), 3), np.inf), "NaN/inf"),
    (lambda s: "red", "not real numbers"),
    (lambda s: np.zeros((len(s.P), 3), dtype=complex), "not real numbers"),
    (lambda s: 1 / 0, "raised ZeroDivisionError"),
    (lambda s: s.no_such_field, "raised AttributeError"),
])
def test_a_bad_shader_is_a_stage_error_naming_the_shader(bad, message):
    scene, cam = sphere_and_box(), CAMERAS["perspective"]
    for mode in LIT:
        with pytest.raises(StageError, match=message) as err:
            render(scene, cam, mode, (48, 36), shader=bad)
        assert err.value.stage == "shader" and "<lambda>" in str(err.value)
    # ... and nothing else breaks: the next render of the same scene is right.
    good = render(scene, cam, "phong", (48, 36), shader=lecture_model)
    assert np.abs(good.color - render(scene, cam, "phong", (48, 36), cache=False).color
                  ).max() <= 1e-12


def test_unlit_modes_and_non_functions_are_refused():
    scene, cam = sphere_and_box(), CAMERAS["perspective"]
    for mode in ("minimal", "zbuffer"):
        with pytest.raises(ValueError, match="lit mode"):
            render(scene, cam, mode, (32, 32), shader=lecture_model)
    with pytest.raises(ValueError, match="shader must be a function"):
        render(scene, cam, "phong", (32, 32), shader="lecture_model")


def test_changing_only_the_shader_reruns_only_shading():
    scene, cam = sphere_and_box(), CAMERAS["perspective"]
    render(scene, cam, "gouraud", (64, 48), shader=lecture_model)
    f = render(scene, cam, "gouraud", (64, 48), shader=toon)
    ran = [r.name for r in f.stages if r.skipped is None]
    assert ran == ["shade", "output"]
    again = render(scene, cam, "gouraud", (64, 48), shader=toon)
    assert again.stage("shade").skipped and "cached" in again.stage("shade").skipped
    # the built-in model after a shader: lighting runs (its factors), then shade
    back = render(scene, cam, "gouraud", (64, 48))
    assert [r.name for r in back.stages if r.skipped is None] == ["lighting", "shade", "output"]
    scene.meshes[0].material = Material(color=(0.1, 0.9, 0.1))        # material: shade only
    m = render(scene, cam, "gouraud", (64, 48), shader=toon)
    assert [r.name for r in m.stages if r.skipped is None] == ["shade", "output"]


def test_the_frame_records_the_shader():
    scene, cam = sphere_and_box(), CAMERAS["perspective"]
    f = render(scene, cam, "flat", (80, 60), shader=toon)
    sh = f.terms["shader"]
    assert sh.shape == (60, 80, 3) and (sh[f.face < 0] == 0).all()
    np.testing.assert_allclose(f.color[f.face >= 0], np.clip(sh, 0, 1)[f.face >= 0], atol=0)
    for k in ("ambient", "diffuse", "specular", "diffuse[0]"):
        assert (f.terms[k] == 0).all()                      # the built-in terms: not computed
    assert "not computed" in " ".join(f.stage("shade").notes)
    assert f.options["shader"] == "toon"
    assert [e["sites"].kind for e in f.shader_sites] == ["face", "face"]
    for e in f.shader_sites:
        assert e["rgb"].shape == (len(e["sites"].P), 3)


@pytest.mark.parametrize("mode", LIT)
def test_explain_shows_the_shaders_inputs_and_output(mode):
    scene, cam = sphere_and_box(), CAMERAS["perspective"]
    f = render(scene, cam, mode, (80, 60), shader=lecture_model)
    y, x = np.argwhere(f.mesh == 0)[len(np.argwhere(f.mesh == 0)) // 2]
    story = f.explain(x, y).to_dict()
    sites = story["sites"]
    assert len(sites) == (3 if mode == "gouraud" else 1)
    for s in sites:
        assert {"P", "n", "v", "lights", "shader_rgb"} <= set(s)
        assert [set(li) >= {"l", "h", "r", "I"} for li in s["lights"]] == [True, True]
    np.testing.assert_allclose(story["terms"]["shader"], f.terms["shader"][y, x], atol=1e-15)
    if mode == "phong":
        np.testing.assert_allclose(sites[0]["P"], f.position[y, x], atol=1e-15)
    if mode == "gouraud":     # the pixel's output = its vertices' outputs weighted by bary
        mix = sum(s["weight"] * np.asarray(s["shader_rgb"]) for s in sites)
        np.testing.assert_allclose(mix, story["terms"]["shader"], atol=1e-12)
    if mode == "flat":
        assert "face" in sites[0]["site"]
    assert "shader output" in str(f.explain(x, y))


def test_a_vertex_shader_displaces_the_geometry():
    """Pushing every vertex out along its normal by 0.25: the same as rendering the bigger
    sphere, with its own buffers; the vertex shader's errors are StageErrors too."""
    ico = trimesh.creation.icosphere(subdivisions=3)
    mat = Material(color=(0.8, 0.5, 0.3), ka=0.1, kd=0.6, ks=0.5, n=40)
    cam = Camera.look_at((0.5, 0.3, 4), (0, 0, 0), fov=45)
    lights = [DirectionalLight(SUN), PointLight((2, 3, 2))]
    small = Scene([Mesh(ico.vertices, ico.faces, normals=ico.vertices, material=mat)], lights)
    big = Scene([Mesh(ico.vertices * 1.25, ico.faces, normals=ico.vertices, material=mat)],
                lights)

    def inflate(P, N):
        return P + 0.25 * N, N

    for mode in ("zbuffer",) + LIT:
        f = render(small, cam, mode, (80, 60), vertex_shader=inflate)
        want = render(big, cam, mode, (80, 60))
        np.testing.assert_array_equal(f.face, want.face)
        np.testing.assert_allclose(f.color, want.color, atol=1e-12)
        np.testing.assert_array_equal(f.vertices["world_in"], small.meshes[0].vertices)
        np.testing.assert_allclose(f.vertices["world"], big.meshes[0].vertices, atol=1e-15)
    assert "world_in" not in render(small, cam, "phong", (80, 60)).vertices
    # a new vertex shader re-runs the geometry: the vertex stage is not cached
    g = render(small, cam, "phong", (80, 60), vertex_shader=lambda P, N: (P * 0.5, N))
    assert g.stage("vertex").skipped is None and (g.face >= 0).sum() < (f.face >= 0).sum()
    for bad, message in ((lambda P, N: P, "must return"), (lambda P, N: (P[:3], N), "shape"),
                         (lambda P, N: (P * np.nan, N), "NaN"), (lambda P, N: 1 / 0, "raised")):
        with pytest.raises(StageError, match=message) as err:
            render(small, cam, "phong", (40, 30), vertex_shader=bad)
        assert err.value.stage == "vertex_shader"
