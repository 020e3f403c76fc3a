"""Catalog scenes (explorer.scenes) under the report's cameras and light setups
(explorer.reference.agreement): engine with conventions="vtk" against the VTK reference, issue
3's bounds.

A sample of `explorer agreement`'s cases at 96x96, chosen to cover every catalog scene, every camera
(default, oblique, orthographic, near plane cutting the object), every light setup and the three lit
modes. docs/reference.md has the full table at 256x256. The bounds are the ones of
tests/test_agreement.py and are not relaxed here.

Two strict xfails pin the two known reference-side differences measured at 256x256 (see
docs/reference.md): VTK transforms vertices in float32 on the GPU, so a vertex within ~1e-5 px
of a 1/256 px snapping boundary snaps to the other side and a pixel centre exactly on its edge
changes owner; and llvmpipe clips a triangle that leaves the viewport to the viewport and snaps the
new vertices. Either XPASS means the engine or VTK changed and the mark must go.
"""
import pytest

pytest.importorskip("pyvista")

from explorer.reference.agreement import (COLOUR_LEVELS, COVERAGE_SHARE, DEPTH_MAX,  # noqa: E402
                                DEPTH_MEDIAN, Case, run_case)

pytestmark = pytest.mark.reference

SIZE = (96, 96)

CASES = [
    Case("sphere", "oblique", "mixed", "phong"),
    Case("cube", "ortho", "point", "flat"),
    Case("cube-60", "default", "directional", "flat"),
    Case("torus", "default", "mixed", "gouraud"),
    Case("overlap", "near-clip", "directional", "phong"),
    Case("ant", "oblique", "point", "gouraud"),
    Case("airplane", "ortho", "mixed", "phong"),
    Case("nut", "near-clip", "point", "flat"),
]


def _check(res):
    assert res.covered > 500, res
    assert res.coverage_mismatch <= COVERAGE_SHARE * res.covered, res
    assert res.colour_max <= COLOUR_LEVELS, res
    assert res.depth_max <= DEPTH_MAX and res.depth_median <= DEPTH_MEDIAN, res
    assert not res.violations


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_catalog_case_within_bounds(case):
    _check(run_case(case, SIZE, repeats=1))


@pytest.mark.xfail(strict=True, reason=(
    "reference: VTK/llvmpipe transforms vertices in float32; vertex 476 of the ant lands at "
    "y_w*256 = 40369.4977 (float64), which float32 rounds to the other side of the .5 snapping "
    "boundary, so the snapped vertex moves 1/256 px and pixel (149, 92), exactly on its edge, "
    "is covered by VTK only (1 of 6988 px = 0.014 % > 0.01 %)"))
def test_ant_float32_snapping():
    _check(run_case(Case("ant", "default", "directional", "phong"), (256, 256), repeats=1))


@pytest.mark.xfail(strict=True, reason=(
    "reference: llvmpipe clips triangles that leave the viewport to the viewport rectangle and "
    "snaps the new vertices, tilting their edges; at pixels (158, 35) and (158, 220) on the cube "
    "edge VTK shows the top face (ambient only) where the engine, rasterizing the unclipped "
    "triangle, shows the side face (122 levels); vtk_model.snapped_coverage(clip=True) predicts "
    "VTK's pixels"))
def test_cube60_near_clip_viewport_clipping():
    _check(run_case(Case("cube-60", "near-clip", "directional", "phong"), (256, 256), repeats=1))


# -- arbitration: the independent model (tests/vtk_model.py) says which side each pixel follows --
def _window_xy(case, size, dtype):
    """Window positions of the first mesh's vertices, the transform done in ``dtype``."""
    import numpy as np

    scene, cam = case.build()
    mesh = scene.meshes[0]
    t = np.asarray(mesh.transform)
    v = mesh.vertices @ t[:3, :3].T + t[:3, 3]
    m = cam.projection_matrix(size[0] / size[1]) @ cam.view_matrix()
    c = np.c_[v, np.ones(len(v))].astype(dtype) @ m.astype(dtype).T
    ndc = c[:, :3] / c[:, 3:4]
    w, h = (dtype(s / 2) for s in size)
    return mesh.faces, np.c_[(ndc[:, 0] + 1) * w, (ndc[:, 1] + 1) * h].astype(np.float64)


def test_ant_pixel_follows_float32_vertices():
    import os
    import sys

    import numpy as np

    sys.path.insert(0, os.path.dirname(__file__))
    from vtk_model import snapped_coverage

    from explorer.reference import reference_render
    from pipeline import render

    case, size, (x, y) = Case("ant", "default", "directional", "zbuffer"), (256, 256), (149, 92)
    scene, cam = case.build()
    ref = reference_render(scene, cam, "zbuffer", size)
    frame = render(scene, cam, "zbuffer", size, conventions="vtk")
    assert ref.coverage[y, x] and frame.face[y, x] == -1
    covers = {}
    for dtype in (np.float64, np.float32):
        faces, xy = _window_xy(case, size, dtype)
        covers[dtype] = any(snapped_coverage(xy[f], size, clip=False)[y, x] for f in faces[885:915])
    assert covers == {np.float64: False, np.float32: True}  # engine = exact, VTK = float32
