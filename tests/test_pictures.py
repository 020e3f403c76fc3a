"""explorer.pictures: each command writes a PNG whose panels really are the renders they claim."""
import json

import numpy as np
import pytest
from PIL import Image

from explorer import cli, pictures
from explorer.metrics import error_heatmap, heat_colors
from explorer.scenes import build_scene
from pipeline import render

SIZE = (64, 48)


def _crop(img, box):
    x0, y0, x1, y1 = box
    return np.asarray(img.convert("RGB"))[y0:y1, x0:x1]


def _scene(name="overlap"):
    return build_scene(name, tessellation=8 if name == "sphere" else None)


@pytest.fixture(scope="module")
def pyvista():
    return pytest.importorskip("pyvista")


# -- compare ------------------------------------------------------------------------------------
@pytest.mark.reference
def test_compare_cli_writes_three_exact_panels(tmp_path, pyvista):
    out = tmp_path / "cmp.png"
    assert cli.main(["compare", "overlap", "--mode", "phong", "--size", "64x48",
                     "--out", str(out)]) == 0
    img = Image.open(out)
    boxes = pictures.panels_of(img)
    assert {"engine", "reference", "heatmap", "colour_bar"} <= set(boxes)
    for name in ("engine", "reference", "heatmap"):
        x0, y0, x1, y1 = boxes[name]
        assert (x1 - x0, y1 - y0) == SIZE
        assert 0 <= x0 and x1 <= img.width and 0 <= y0 and y1 <= img.height
    # side by side, same row, left to right, not overlapping
    e, r, h = boxes["engine"], boxes["reference"], boxes["heatmap"]
    assert e[1] == r[1] == h[1] and e[2] < r[0] and r[2] < h[0]
    # the left panel IS the engine's vtk-conventions frame, pixel for pixel
    scene, cam = _scene()
    frame = render(scene, cam, "phong", SIZE, conventions="vtk")
    np.testing.assert_array_equal(_crop(img, e), frame.rgb8())
    # the middle one is the reference, the right one the heatmap of the two
    from explorer.reference import reference_render

    ref = reference_render(scene, cam, "phong", SIZE)
    np.testing.assert_array_equal(_crop(img, r), ref.color)
    heat = error_heatmap(frame.rgb8(), ref.color, pictures.default_amplify("vtk"),
                         frame.depth < 1, ref.coverage)
    np.testing.assert_array_equal(_crop(img, h), heat)
    # the colour bar runs from "equal" (black) to saturated (white) at the heatmap's gain
    bar = _crop(img, boxes["colour_bar"])
    assert bar.shape[1] == SIZE[0]
    assert bar[0, 0].tolist() == [0, 0, 0] and bar[0, -1].tolist() == [255, 255, 255]
    np.testing.assert_array_equal(bar[0, SIZE[0] // 2],
                                  heat_colors(255 / 32 * (SIZE[0] // 2) / (SIZE[0] - 1), 32))
    # a white sheet around the panels
    assert np.asarray(img.convert("RGB"))[2, 2].tolist() == list(pictures.BACKGROUND)


@pytest.mark.reference
def test_compare_picture_library_scale_and_textbook(pyvista):
    scene, cam = _scene("cube")
    img = pictures.compare_picture(scene, cam, "flat", SIZE, conventions="textbook", scale=2)
    c = img.info["comparison"]
    assert c.conventions == "textbook" and c.specular == "blinn"
    x0, y0, x1, y1 = img.info["panels"]["engine"]
    assert (x1 - x0, y1 - y0) == (2 * SIZE[0], 2 * SIZE[1])
    frame = render(scene, cam, "flat", SIZE, conventions="textbook")
    big = np.repeat(np.repeat(frame.rgb8(), 2, axis=0), 2, axis=1)
    np.testing.assert_array_equal(_crop(img, (x0, y0, x1, y1)), big)
    # metrics are those of the engine frame against the reference frame
    assert c.metrics.shape == (SIZE[1], SIZE[0])
    assert c.metrics.covered_a == int((frame.depth < 1).sum())


@pytest.mark.reference
def test_compare_vtk_conventions_agree_on_the_cube(pyvista):
    scene, cam = _scene("cube")
    c = pictures.compare(scene, cam, "phong", SIZE)
    assert c.metrics.max_abs <= 1 and c.metrics.coverage_mismatch == 0
    assert c.depth.max_abs <= 1e-4


# -- strip --------------------------------------------------------------------------------------
def test_strip_cli_five_panels_in_lecture_order(tmp_path):
    out = tmp_path / "strip.png"
    assert cli.main(["strip", "overlap", "--size", "64x48", "--out", str(out)]) == 0
    img = Image.open(out)
    boxes = pictures.panels_of(img)
    assert list(boxes) == list(pictures.STRIP_MODES)
    xs = [boxes[m][0] for m in pictures.STRIP_MODES]
    assert xs == sorted(xs) and len({boxes[m][1] for m in boxes}) == 1
    scene, cam = _scene()
    for mode in pictures.STRIP_MODES:
        frame = render(scene, cam, mode, SIZE, conventions="textbook", unlit="face")
        np.testing.assert_array_equal(_crop(img, boxes[mode]), frame.rgb8(), err_msg=mode)
    # the minimal and z-buffer panels really differ (draw order vs depth test)
    assert not np.array_equal(_crop(img, boxes["minimal"]), _crop(img, boxes["zbuffer"]))


# -- grid ---------------------------------------------------------------------------------------
def test_grid_cli_rows_ks_columns_n(tmp_path):
    out = tmp_path / "grid.png"
    assert cli.main(["grid", "sphere", "--tessellation", "8", "--size", "40x40",
                     "--ks", "0.1,0.8", "--n", "4", "64", "256", "--out", str(out)]) == 0
    img = Image.open(out)
    boxes = pictures.panels_of(img)
    names = [f"ks={k:g},n={e:g}" for k in (0.1, 0.8) for e in (4, 64, 256)]
    assert list(boxes) == names
    # rows share y, columns share x
    assert boxes["ks=0.1,n=4"][1] == boxes["ks=0.1,n=256"][1] < boxes["ks=0.8,n=4"][1]
    assert boxes["ks=0.1,n=64"][0] == boxes["ks=0.8,n=64"][0]
    scene, cam = build_scene("sphere", tessellation=8)
    from dataclasses import replace

    base = scene.meshes[0].material
    for k in (0.1, 0.8):
        for e in (4, 64, 256):
            scene.meshes[0].material = replace(base, ks=k, n=e)
            frame = render(scene, cam, "phong", (40, 40))
            np.testing.assert_array_equal(_crop(img, boxes[f"ks={k:g},n={e:g}"]), frame.rgb8())
    # more k_s: a brighter highlight
    assert _crop(img, boxes["ks=0.8,n=64"]).max() > _crop(img, boxes["ks=0.1,n=64"]).max()


def test_grid_picture_restores_materials():
    scene, cam = build_scene("cube")
    before = [m.material for m in scene.meshes]
    pictures.grid_picture(scene, cam, (24, 24), ks=(0.5,), n=(8,))
    assert [m.material for m in scene.meshes] == before


def test_panels_chunk_is_json(tmp_path):
    scene, cam = build_scene("cube")
    img = pictures.strip_picture(scene, cam, (24, 24))
    path = tmp_path / "s.png"
    pictures.save_picture(img, path)
    raw = Image.open(path).info["panels"]
    assert json.loads(raw)["phong"] == list(img.info["panels"]["phong"])


def test_wrap_keeps_lines_within_width():
    from explorer.pictures.sheet import text_width

    f = pictures.font(14)
    text = "the quick brown fox jumps over the lazy dog " * 6
    lines = pictures.wrap(text, f, 150)
    assert len(lines) > 3 and all(text_width(ln, f) <= 150 for ln in lines)
    assert " ".join(lines).split() == text.split()
