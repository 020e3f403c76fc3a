"""``explorer render/compare --shader FILE.py``: the image, the comparison picture, and one clear
line for every way a shader file can fail (through ``explorer.cli.main``, as a user runs it)."""
from __future__ import annotations

import re

import numpy as np
import pytest
from PIL import Image

from explorer.cli import main
from explorer.scenes import build_scene
from explorer.shaders import load_preset, preset_path, preset_source
from pipeline import render

ARGS = ["sphere", "--size", "64x64", "--tessellation", "8"]


def run(capsys, *argv):
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_render_with_a_preset_file_writes_the_shaders_image(tmp_path, capsys):
    out = tmp_path / "toon.png"
    rc, text, err = run(capsys, "render", *ARGS, "--mode", "gouraud", "--shader",
                        str(preset_path("toon")), "--out", str(out))
    assert rc == 0, err
    scene, cam = build_scene("sphere", tessellation=8)
    expected = render(scene, cam, mode="gouraud", size=(64, 64), shader=load_preset("toon"))
    assert np.array_equal(np.asarray(Image.open(out).convert("RGB")), expected.rgb8())
    builtin = render(scene, cam, mode="gouraud", size=(64, 64))
    assert not np.array_equal(expected.rgb8(), builtin.rgb8())


def test_compare_shader_against_the_builtin_model(tmp_path, capsys):
    from explorer.shaders.compare import compare_shader, draw_shader_comparison

    out = tmp_path / "cmp.png"
    rc, text, err = run(capsys, "compare", *ARGS, "--shader", str(preset_path("rim")),
                        "--out", str(out))
    assert rc == 0, err
    assert "vs the built-in model" in text
    scene, cam = build_scene("sphere", tessellation=8)
    mine = render(scene, cam, mode="phong", size=(64, 64), shader=load_preset("rim")).rgb8()
    builtin = render(scene, cam, mode="phong", size=(64, 64)).rgb8()
    c = compare_shader(scene, cam, load_preset("rim"), "phong", (64, 64))
    pic = draw_shader_comparison(c, "rim.py")
    arr = np.asarray(Image.open(out).convert("RGB"))
    assert np.array_equal(arr, np.asarray(pic))          # the file is that picture
    boxes = pic.info["panels"]
    for name, want in (("shader", mine), ("builtin", builtin)):
        x0, y0, x1, y1 = boxes[name]
        assert np.array_equal(arr[y0:y1, x0:x1], want)
    x0, y0, x1, y1 = boxes["heatmap"]
    heat = arr[y0:y1, x0:x1]
    rim_shows = np.abs(mine.astype(int) - builtin).max(axis=2) > 0
    assert (heat[rim_shows].max(axis=1) > 0).all()      # every differing pixel is lit
    assert c.metrics.max_abs > 20


def test_compare_of_the_lecture_preset_shows_no_difference(tmp_path, capsys):
    rc, text, err = run(capsys, "compare", *ARGS, "--mode", "flat", "--shader",
                        str(preset_path("blinn_phong")), "--out", str(tmp_path / "c.png"))
    assert rc == 0, err
    assert "max 0" in text or "max |error| 0" in text or " 0 levels" in text, text


@pytest.mark.parametrize("source, expected", [
    (None, "not found"),
    ("import numpy as np\n\ndef shade(s):\n    return s.n\n", "defines no function fragment(s)"),
    ("import numpy as np\n\ndef fragment(s):\n    return np.sum(s.n * s.v, axis=1\n",
     "line 4"),
    ("import numpy as np\n\ndef fragment(s):\n    x = 1\n    return s.n / undefined_name\n",
     "line 5"),
    ("import numpy as np\n\ndef fragment(s):\n    return s.n[:, :2]\n", "shape"),
    ("import numpy as np\n\ndef fragment(s):\n    return s.n * np.nan\n", "NaN"),
    ("import sys\n\ndef fragment(s):\n    sys.exit(3)\n", "sys.exit(3)"),
    ("raise RuntimeError('at import')\n", "line 1"),
])
def test_a_bad_shader_file_is_one_clear_line(tmp_path, capsys, source, expected):
    path = tmp_path / "bad.py"
    if source is not None:
        path.write_text(source)
    rc, text, err = run(capsys, "render", *ARGS, "--shader", str(path),
                        "--out", str(tmp_path / "x.png"))
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and re.match(r"explorer( \w+)?: error: ", lines[0]), err
    assert expected in lines[0], lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "x.png").exists()


def test_shader_in_an_unlit_mode_is_refused(tmp_path, capsys):
    rc, text, err = run(capsys, "render", *ARGS, "--mode", "zbuffer", "--shader",
                        str(preset_path("toon")), "--out", str(tmp_path / "x.png"))
    assert rc == 2 and "unlit" in err


def test_preset_source_is_the_file():
    assert preset_source("gooch") == preset_path("gooch").read_text()
    with pytest.raises(ValueError, match="presets: blinn_phong"):
        preset_path("phong-ish")
