"""The ``explorer`` command line as a user meets it: bad input gives one line naming the problem
and a non-zero exit (never a traceback, never a success), long renders say so, ``--help`` is
complete, and the default strip shows what the lecture's steps change."""
import argparse
import json
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from explorer import cli, pictures
from explorer.cli import common

ROOT = Path(__file__).resolve().parents[1]


def run(*args, timeout=120):
    """``explorer ARGS`` in a fresh interpreter (this worktree first on the path)."""
    return subprocess.run([sys.executable, "-m", "explorer.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def one_line_error(r, *words, code=None):
    """Exit code non-zero (or ``code``), stderr is one line mentioning ``words``, no traceback."""
    assert r.returncode != 0 if code is None else r.returncode == code, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr and "error" in lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


# -- --out -------------------------------------------------------------------------------------
@pytest.mark.parametrize("command", ["render", "compare", "strip", "grid"])
def test_out_into_a_missing_folder_is_one_line_before_any_work(tmp_path, command):
    missing = tmp_path / "nonexistent" / "dir" / "x.png"
    r = run(command, "cube", "--size", "16x16", "--out", missing)
    one_line_error(r, "does not exist", str(missing.parent), code=2)
    assert not missing.parent.exists()


def test_out_that_is_a_folder_is_refused(tmp_path):
    one_line_error(run("render", "cube", "--size", "8x8", "--out", tmp_path), "folder", code=2)


# -- --tessellation ----------------------------------------------------------------------------
@pytest.mark.parametrize("value", ["0", "-3", "100000"])
def test_tessellation_out_of_range_is_one_line(tmp_path, value):
    out = tmp_path / "x.png"
    r = run("render", "sphere", "--size", "8x8", "--tessellation", value, "--out", out)
    line = one_line_error(r, f"--tessellation {value}", "3..512", code=2)
    assert "Number of samples" not in line and "allocate" not in line  # no leaked internals
    assert not out.exists()


def test_tessellation_of_a_scene_without_one_is_refused_and_a_valid_one_used(tmp_path):
    one_line_error(run("render", "cube", "--tessellation", "8", "--out", tmp_path / "c.png"),
                   "'cube' has none", code=2)
    # a valid value changes the mesh (8 bands: 8 * 16 quads -> 224 triangles drawn)
    out = tmp_path / "s.png"
    assert cli.main(["render", "sphere", "--size", "24x24", "--tessellation", "8",
                     "--out", str(out)]) == 0
    coarse = np.asarray(Image.open(out))
    assert cli.main(["render", "sphere", "--size", "24x24", "--out", str(out)]) == 0
    assert (coarse != np.asarray(Image.open(out))).any()


# -- --size: the limit, its cost, progress ----------------------------------------------------
def test_size_beyond_the_limit_is_one_line():
    one_line_error(run("render", "sphere", "--size", "9000x10"), "1..8192", code=2)
    one_line_error(run("render", "sphere", "--size", "0x10"), "1..8192", code=2)


def test_size_help_states_the_cost_of_the_largest_size():
    parser = cli.build_parser()
    for command in ("render", "compare", "strip", "grid"):
        (size,) = [a for a in _subparsers(parser)[command]._actions if "--size" in a.option_strings]
        need, seconds = common.estimate((8192, 8192), command)
        assert f"about {need / 1e9:.1f} GB of memory and {seconds:.0f} s" in size.help
    # render's figure is the measured one (docs/deploy.md): ~8.7 GB and ~25 s at 8192x8192
    need, seconds = common.estimate((8192, 8192), "render")
    assert 8.0e9 < need < 9.0e9 and 20 < seconds < 30


def test_a_render_this_machine_cannot_hold_is_refused_up_front(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(common, "available_memory", lambda: 2 * 2**30)
    out = tmp_path / "big.png"
    assert cli.main(["render", "sphere", "--size", "8192x8192", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "8.7 GB" in err[0] and "2.1 GB available" in err[0]
    assert not out.exists()


def test_the_memory_guard_counts_scale_and_triangles(monkeypatch, capsys, tmp_path):
    """``strip --scale 99`` once ran the kernel out of memory: the guard counted only --size.
    It counts the picture a --scale makes and the triangles of the scene, and refuses in one
    line that names what to make smaller, before any work."""
    small = common.estimate((320, 320), "strip")[0]
    assert common.estimate((320, 320), "strip", scale=99)[0] > 25e9 > 100 * small
    assert common.estimate((64, 64), "render", triangles=2_000_000)[0] > \
        common.estimate((64, 64), "render")[0] + 0.3e9
    monkeypatch.setattr(common, "available_memory", lambda: 4 * 2**30)
    out = tmp_path / "s.png"
    assert cli.main(["strip", "cube", "--scale", "99", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "enlarged 99 times" in err[0] and "--scale" in err[0], err
    assert not out.exists()
    monkeypatch.setattr(common, "available_memory", lambda: 0.3 * 2**30)
    assert cli.main(["render", "sphere", "--size", "64x64", "--tessellation", "512",
                     "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "triangles" in err[0] and "--tessellation" in err[0], err
    assert not out.exists()


def test_render_of_a_folder_says_it_is_a_folder(tmp_path):
    one_line_error(run("render", tmp_path, "--out", tmp_path / "x.png"), "is a folder", code=2)


def test_explain_outside_the_image_is_refused_before_anything_is_written(tmp_path):
    out = tmp_path / "x.png"
    assert cli.main(["render", "cube", "--size", "32x24", "--explain", "40", "3",
                     "--out", str(out)]) == 2
    assert not out.exists()
    one_line_error(run("render", "cube", "--size", "32x24", "--explain", "3", "24",
                       "--out", out), "--explain 3 24", "32x24", code=2)
    assert not out.exists()


def test_a_shader_frame_has_no_term_buffers_to_write(tmp_path):
    out = tmp_path / "x.png"
    shader = ROOT / "explorer" / "shaders" / "toon.py"
    for buffer in ("diffuse", "specular[0]", "ambient"):
        one_line_error(run("render", "sphere", "--size", "16x16", "--shader", shader,
                           "--buffer", buffer, "--out", out), "no per-term buffers", code=2)
        assert not out.exists()
    one_line_error(run("render", "sphere", "--size", "16x16", "--buffer", "diffuse[3]",
                       "--out", out), "diffuse[3]", "diffuse[0]", code=2)
    assert cli.main(["render", "sphere", "--size", "16x16", "--shader", str(shader),
                     "--buffer", "normal", "--out", str(out)]) == 0 and out.exists()


def test_a_long_render_prints_progress_on_stderr(monkeypatch, capsys, tmp_path):
    # Pretend every render is long (threshold 0) and tick every 10 ms: the estimate is printed
    # before the render, elapsed time while it runs, the total after; stdout is untouched.
    # (0.5M triangles: several ticks long even for the compiled backend)
    monkeypatch.setattr(common, "PROGRESS_AFTER", 0.0)
    monkeypatch.setattr(common, "PROGRESS_EVERY", 0.01)
    out = tmp_path / "p.png"
    assert cli.main(["render", "sphere", "--size", "256x256", "--tessellation", "256",
                     "--out", str(out)]) == 0
    cap = capsys.readouterr()
    err = cap.err.splitlines()
    assert err[0].startswith("explorer: render 256x256: about") and "GB" in err[0]
    assert any(ln.startswith("explorer: ... ") for ln in err[1:-1])
    assert err[-1].startswith("explorer: render took ")
    assert cap.out.startswith("wrote ") and "explorer:" not in cap.out
    # and a small render says nothing
    monkeypatch.setattr(common, "PROGRESS_AFTER", 3.0)
    assert cli.main(["render", "cube", "--size", "32x32", "--out", str(out)]) == 0
    assert capsys.readouterr().err == ""


# -- grade, homework ----------------------------------------------------------------------------
def test_grade_of_a_missing_file_fails(tmp_path):
    out = tmp_path / "results.json"
    r = run("grade", tmp_path / "nosuch.py", "--assignment", "shading", "--out", out)
    one_line_error(r, "no submission found", "nosuch.py", code=1)
    # the results.json is still written (a batch or Gradescope reads it)
    assert json.loads(out.read_text())["score"] == 0


def test_homework_init_points_only_at_what_grading_writes(tmp_path):
    r = run("homework", "init", tmp_path, "--assignment", "raster")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "results.json"
    cmd = [ln.strip() for ln in r.stdout.splitlines() if ln.strip().startswith("explorer grade")]
    assert len(cmd) == 1 and f"--out {out}" in cmd[0]
    g = run(*cmd[0].split()[1:], timeout=300)
    assert g.returncode == 0, g.stderr
    # "then read X": every file it says to read exists; artifacts/ is promised only for tests
    # whose picture differs, and the starter (every stage raises) has none
    read = r.stdout.split("then read ", 1)[1].split()[0]
    assert Path(read).is_file()
    assert "leaves images in" in r.stdout and not (tmp_path / "artifacts").exists()


# -- serve ----------------------------------------------------------------------------------
def test_serve_on_a_busy_port_says_so_and_nothing_else():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        r = run("serve", "--port", port, "--address", "127.0.0.1", timeout=60)
    one_line_error(r, f"port {port} is already in use", code=2)
    assert "open http" not in r.stdout


def test_serve_rejects_a_negative_process_count():
    one_line_error(run("serve", "--num-procs", "-1"), "--num-procs", code=2)


# -- compare's caption ---------------------------------------------------------------------------
def test_compare_caption_names_the_bounds_not_an_issue_number():
    from types import SimpleNamespace as NS

    from explorer.pictures.comparison import comparison_caption

    # a Comparison's caption only reads these fields (vtk conventions, within every bound)
    c = NS(conventions="vtk", metrics=NS(coverage_mismatch=0, covered_either=100, max_abs=0),
           depth=NS(compared=0, max_abs=0.0, median_abs=0.0))
    text = comparison_caption(c)
    assert "issue" not in text.lower() and "docs/reference.md" in text


# -- --help -----------------------------------------------------------------------------------
def _subparsers(parser):
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return action.choices


def _all_parsers(parser, path=("explorer",)):
    yield path, parser
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sub in a.choices.items():
                yield from _all_parsers(sub, path + (name,))


def test_help_of_every_command_is_complete_and_clean():
    seen = []
    for path, parser in _all_parsers(cli.build_parser()):
        seen.append(" ".join(path))
        text = parser.format_help()
        assert "`" not in text, (path, text)            # no raw reST/Markdown markup
        assert parser.description, path                  # says what the command does
        for a in parser._actions:
            if a.help == argparse.SUPPRESS or isinstance(a, argparse._HelpAction):
                continue
            if isinstance(a, argparse._SubParsersAction):  # the list of subcommands
                for choice in a._choices_actions:
                    assert choice.help, f"{' '.join(path)} {choice.dest} has no help line"
                continue
            name = "/".join(a.option_strings) or a.dest
            assert a.help and a.help.strip(), f"{' '.join(path)} {name} has no help text"
    for cmd in ("render", "compare", "strip", "grid", "agreement", "serve", "homework",
                "homework init", "grade", "grade-batch", "bench"):
        assert f"explorer {cmd}" in seen
    r = run("--help")
    assert r.returncode == 0 and "`" not in r.stdout and "render" in r.stdout


# -- strip ------------------------------------------------------------------------------------
def test_default_strip_shows_what_each_step_changes(tmp_path):
    out = tmp_path / "strip.png"
    assert cli.main(["strip", "--size", "160x160", "--out", str(out)]) == 0
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    boxes = pictures.panels_of(out)

    def panel(mode):
        x0, y0, x1, y1 = boxes[mode]
        return img[y0:y1, x0:x1]

    covered = (panel("zbuffer") > 0).any(-1)
    assert covered.mean() > 0.2
    # minimal vs z-buffer: without the depth test hidden triangles show on a large share
    mz = (panel("minimal") != panel("zbuffer")).any(-1)
    assert mz[covered].mean() > 0.1
    # Gouraud vs Phong: the per-pixel highlight differs visibly (> 16 of 255 levels)
    gp = np.abs(panel("gouraud") - panel("phong")).max(-1)
    assert (gp[covered] > 16).mean() > 0.05 and gp.max() > 40
