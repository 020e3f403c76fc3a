"""examples/*.ipynb run top to bottom (nbclient, a fresh Python kernel each) and show their
pictures; they are committed with their outputs stripped.

Each notebook must finish within ``CELL_SECONDS`` per cell, with no error output, and its
pictures must really be there: every PNG output decodes, each notebook shows at least its
number of pictures, and named cells show a picture of an exact size (a Frame is its own size;
rows and figures as they are laid out).
"""
from __future__ import annotations

import base64
import io
import os
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
NOTEBOOKS = sorted(EXAMPLES.glob("*.ipynb"))
CELL_SECONDS = 60

#: notebook -> (fewest pictures, {the cell's first line: (width, height) of its PNG}).
EXPECT = {
    "01-pipeline-tour.ipynb": (7, {
        'frame = render(scene, cam, mode="phong", size=(320, 240))': (320, 240),
        'frame.show("depth")': (320, 240),
        'frame.show("coverage", "face", "normal")': (3 * 320 + 2 * 8, 240)}),
    "02-lecture-figures.ipynb": (10, {"lobe(n=8)": (760, 320)}),
    "03-writing-a-shader.ipynb": (5, {
        'row(*[render(scene, cam, mode=m, size=(200, 200), shader=fragment) for m in ('
        '"flat", "gouraud", "phong")],': (3 * 200 + 2 * 8, 200)}),
    "04-grading-submissions.ipynb": (1, {}),
}


def test_every_notebook_is_known_and_stripped():
    assert {p.name for p in NOTEBOOKS} == set(EXPECT)
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        nbformat.validate(nb)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert cell.outputs == [] and cell.execution_count is None, \
                    f"{path.name}: commit notebooks with their outputs stripped"


def pictures(cell):
    """(width, height) of every PNG the cell displays."""
    from PIL import Image

    out = []
    for o in cell.get("outputs", []):
        data = o.get("data", {})
        if "image/png" in data:
            img = Image.open(io.BytesIO(base64.b64decode(data["image/png"])))
            img.load()
            out.append(img.size)
    return out


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs_top_to_bottom_and_shows_its_pictures(path):
    nb = nbformat.read(path, as_version=4)
    env = dict(os.environ)  # (the notebooks' `!explorer ...` finds this environment's command)
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    client = nbclient.NotebookClient(nb, timeout=CELL_SECONDS, kernel_name="python3",
                                     resources={"metadata": {"path": str(EXAMPLES)}})
    client.execute(env=env)
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors, [f"{e.ename}: {e.evalue}" for e in errors]
    fewest, sizes = EXPECT[path.name]
    shown = [size for c in nb.cells if c.cell_type == "code" for size in pictures(c)]
    assert len(shown) >= fewest, f"{path.name} showed {len(shown)} pictures"
    assert all(w >= 32 and h >= 32 for w, h in shown)
    by_first_line = {c.source.splitlines()[0]: c for c in nb.cells
                     if c.cell_type == "code" and c.source}
    for first, size in sizes.items():
        assert first in by_first_line, f"{path.name}: no cell starts with {first!r}"
        assert size in pictures(by_first_line[first]), (first, pictures(by_first_line[first]))


def test_the_lesson_notebook_shows_the_live_page():
    """The figures notebook's last cell is a lesson page: Panel's page (its JavaScript inline)
    and the comms it talks to the kernel with."""
    nb = nbformat.read(EXAMPLES / "02-lecture-figures.ipynb", as_version=4)
    nb.cells = [c for c in nb.cells if c.cell_type == "code"][:1] + [nb.cells[-1]]
    assert nb.cells[-1].source.startswith("lesson(")
    nbclient.NotebookClient(nb, timeout=CELL_SECONDS, kernel_name="python3",
                            resources={"metadata": {"path": str(EXAMPLES)}}).execute()
    kinds = {k for o in nb.cells[-1].outputs for k in o.get("data", {})}
    assert {"application/vnd.holoviews_load.v0+json", "application/vnd.holoviews_exec.v0+json",
            "text/html"} <= kinds
