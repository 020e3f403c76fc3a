"""The preset shaders (explorer/shaders/*.py) against independent computations.

- every preset is a real file that imports only NumPy and renders in the three lit modes;
- the lecture's Blinn-Phong preset gives the built-in image (<= 1e-12) in flat, Gouraud, Phong,
  with a directional and an attenuated point light;
- the toon preset per pixel equals the toon formula evaluated here from the frame's own
  ``normal`` and ``position`` buffers and the light; per vertex it equals the barycentric blend of
  the formula at the triangle's three vertices; and the two differ exactly on the pixels whose
  triangle's vertices do not all have the Phong pixel's toon colour;
- normals-as-colours equals (normal + 1) / 2 of the frame's normal buffer.
"""
from __future__ import annotations

import ast
from dataclasses import replace

import numpy as np
import pytest

from explorer.scenes import build_scene
from explorer.shaders import PRESETS, load_preset, preset_path, preset_source
from pipeline import DirectionalLight, Material, PointLight, render

SIZE = (96, 96)


def sphere(lights=None, tessellation=8):
    scene, cam = build_scene("sphere", tessellation=tessellation, lights=lights)
    scene.meshes[0].material = Material(color=(0.8, 0.5, 0.3), ka=0.15, kd=0.7, ks=0.5, n=24.0,
                                        specular_color=(1.0, 0.9, 0.8))
    scene.ambient = (0.6, 0.7, 0.8)
    return scene, cam


@pytest.mark.parametrize("name", list(PRESETS))
def test_preset_is_a_numpy_only_file_that_renders_in_every_lit_mode(name):
    tree = ast.parse(preset_source(name))
    imported = {a.name.split(".")[0] for node in ast.walk(tree)
                if isinstance(node, (ast.Import, ast.ImportFrom))
                for a in (node.names if isinstance(node, ast.Import) else [node])
                if hasattr(a, "name")} | {node.module.split(".")[0] for node in ast.walk(tree)
                                          if isinstance(node, ast.ImportFrom)}
    assert imported == {"numpy"}, f"{name} imports {imported}"
    assert ast.get_docstring(tree), f"{name} has no docstring"
    assert preset_path(name).is_file()
    scene, cam = sphere([DirectionalLight(direction=(1, -1, -1)),
                         PointLight(position=(-2, 1, 3), color=(0.5, 0.6, 1.0))])
    builtin = render(scene, cam, mode="phong", size=SIZE)
    for mode in ("flat", "gouraud", "phong"):
        frame = render(scene, cam, mode=mode, size=SIZE, shader=load_preset(name))
        covered = frame.face >= 0
        assert np.array_equal(covered, builtin.face >= 0)   # geometry untouched
        assert np.isfinite(frame.color).all()
        assert frame.color[covered].max() > 0.05, f"{name} {mode} is black"


@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong"])
def test_blinn_phong_preset_is_the_builtin_model(mode):
    scene, cam = sphere([DirectionalLight(direction=(1, -1, -1), color=(1, 0.9, 0.8)),
                         PointLight(position=(-2, 1.5, 2.5), color=(0.4, 0.5, 1.0),
                                    intensity=2.0, attenuation=(1.0, 0.1, 0.05))])
    for material in (scene.meshes[0].material, Material(color=(0.2, 0.9, 0.4), ka=0.0, kd=1.0,
                                                        ks=1.0, n=1.0)):
        scene.meshes[0].material = material
        builtin = render(scene, cam, mode=mode, size=SIZE)
        mine = render(scene, cam, mode=mode, size=SIZE, shader=load_preset("blinn_phong"))
        assert np.abs(mine.color - builtin.color).max() <= 1e-12
        assert np.array_equal(mine.rgb8(), builtin.rgb8())


# -- toon, independently -------------------------------------------------------------------------
def toon_formula(P, n, eye, light_dir, m, Ia, I=np.ones(3), bands=4, highlight=0.5):
    """The toon preset's model from first principles: (N, 3) colour, unclamped, plus the
    distances of n·l to its band edges and of (n·h)^n to the highlight threshold."""
    l = -np.asarray(light_dir, float) / np.linalg.norm(light_dir)
    v = np.asarray(eye, float) - P
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    h = l + v
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    raw = n @ l
    nl = np.clip(raw, 0, None)
    band = np.minimum(np.floor(bands * nl) / (bands - 1), 1.0)
    nh = np.clip(np.sum(n * h, axis=1), 0, 1)
    spot = (nl > 0) & (nh ** m.n > highlight)
    C, Cs = np.array(m.color), np.array(m.specular_color)
    rgb = m.ka * np.asarray(Ia) * C + m.kd * band[:, None] * C * I + m.ks * spot[:, None] * Cs * I
    to_band_edge = np.where(raw < -1e-9, np.inf, np.abs(bands * raw - np.round(bands * raw)))
    edge = np.minimum(to_band_edge, np.abs(nh ** m.n - highlight))
    return rgb, edge


LIGHT = (1.0, -1.0, -1.0)


def test_toon_per_pixel_equals_the_formula_on_the_frames_normal_buffer():
    scene, cam = sphere([DirectionalLight(direction=LIGHT)])
    frame = render(scene, cam, mode="phong", size=SIZE, shader=load_preset("toon"))
    cov = frame.face >= 0
    rgb, edge = toon_formula(frame.position[cov], frame.normal[cov], cam.eye, LIGHT,
                             scene.meshes[0].material, scene.ambient)
    safe = edge > 1e-9            # pixels on a band edge may round either way
    assert safe.mean() > 0.99
    got = frame.color[cov]
    assert np.abs(got[safe] - np.clip(rgb[safe], 0, 1)).max() <= 1e-9
    # and it is a toon image: few distinct colours
    assert len(np.unique(frame.rgb8()[cov], axis=0)) <= 8


def test_gouraud_toon_is_the_blend_of_vertex_toon_and_differs_where_vertices_disagree():
    scene, cam = sphere([DirectionalLight(direction=LIGHT)], tessellation=6)
    mesh, m = scene.meshes[0], scene.meshes[0].material
    toon = load_preset("toon")
    g = render(scene, cam, mode="gouraud", size=SIZE, shader=toon)
    p = render(scene, cam, mode="phong", size=SIZE, shader=toon)
    cov = g.face >= 0
    assert np.array_equal(cov, p.face >= 0)
    # the vertices (model = world: the catalog sphere has no transform)
    assert np.array_equal(mesh.transform, np.eye(4))
    Pv = mesh.vertices
    nv = mesh.vertex_normals
    vert_rgb, vert_edge = toon_formula(Pv, nv, cam.eye, LIGHT, m, scene.ambient)
    tri = mesh.faces[g.face[cov]]                                     # (N, 3) vertex ids
    blend = np.einsum("nk,nkc->nc", g.bary[cov], vert_rgb[tri])
    safe_v = (vert_edge[tri] > 1e-9).all(axis=1)
    assert safe_v.mean() > 0.99
    assert np.abs(g.color[cov][safe_v] - np.clip(blend[safe_v], 0, 1)).max() <= 1e-9

    # Phong's toon colour at the pixel vs the colours of the triangle's vertices.
    pix_rgb, pix_edge = toon_formula(p.position[cov], p.normal[cov], cam.eye, LIGHT, m,
                                     scene.ambient)
    safe = safe_v & (pix_edge > 1e-9)
    same = np.all(np.abs(vert_rgb[tri] - pix_rgb[:, None, :]) <= 1e-12, axis=(1, 2))
    differs = np.abs(g.color[cov] - p.color[cov]).max(axis=1) > 1e-9
    # where all three vertices have the pixel's own toon colour, interpolation changes nothing;
    # everywhere else Gouraud shows a blend (or the vertices' colour) that Phong does not.
    assert not differs[safe & same].any()
    assert differs[safe & ~same].mean() > 0.99
    assert (safe & ~same).sum() > 0.2 * cov.sum()        # the ramps are a real part of the image


def test_normals_preset_is_the_normal_buffer_as_colour():
    scene, cam = sphere()
    frame = render(scene, cam, mode="phong", size=SIZE, shader=load_preset("normals"))
    cov = frame.face >= 0
    assert np.abs(frame.color[cov] - (frame.normal[cov] + 1) / 2).max() <= 1e-12
    flat = render(scene, cam, mode="flat", size=SIZE, shader=load_preset("normals"))
    # per face: one colour per triangle
    ids, colours = flat.face[cov], flat.color[cov]
    _, first, inverse = np.unique(ids, return_index=True, return_inverse=True)
    assert np.array_equal(colours, colours[first][inverse.ravel()])
    assert len(first) > 20


def test_lambert_preset_is_the_builtin_with_no_specular():
    scene, cam = sphere([DirectionalLight(direction=LIGHT)])
    mine = render(scene, cam, mode="phong", size=SIZE, shader=load_preset("lambert"))
    scene.meshes[0].material = replace(scene.meshes[0].material, ks=0.0)
    builtin = render(scene, cam, mode="phong", size=SIZE)
    assert np.abs(mine.color - builtin.color).max() <= 1e-12
