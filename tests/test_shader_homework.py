"""The ``shader`` homework: fair grading in the three lit modes, named mistakes, feedback
pictures, and the submission contained like any other (it runs in the sandbox, never sees the
specification, cannot write a grade)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from explorer.grader import assignments as A
from explorer.grader.grade import grade
from explorer.grader.sandbox import Limits
from explorer.grader.shader_hw import build, edge_fragment, spec_fragment

SUBS = Path(__file__).parent / "submissions"
STARTER = Path(__file__).parents[1] / "explorer" / "grader" / "starters" / "shader.py"


def scores(report):
    return {t["number"]: t["score"] for t in report.results["tests"]}


def test_assignment_covers_every_lit_mode():
    a = A.get("shader")
    assert {t.mode for t in a.tests} == {"flat", "gouraud", "phong"}
    assert {t.visibility for t in a.tests} == {"visible", "after_due_date"}


def test_reference_solution_gets_full_marks_and_pictures(tmp_path):
    report = grade(SUBS / "shader_reference.py", "shader")
    assert report.results["score"] == report.results["max_score"] == 21.0
    out = tmp_path / "results.json"
    report.write(out)
    results = json.loads(out.read_text())
    assert all(t["status"] == "passed" for t in results["tests"])
    for t in results["tests"]:
        for pic in ("student", "expected", "diff"):
            assert (tmp_path / "artifacts" / t["number"] / f"{pic}.png").is_file()
    assert "21 / 21" in (tmp_path / "results.md").read_text()


def test_starter_scores_zero_with_a_clear_message():
    report = grade(STARTER, "shader", visible_only=True)
    assert report.results["score"] == 0
    for t in report.results["tests"]:
        assert "Not implemented yet" in t["output"] and "Line 41 of your file" in t["output"]


@pytest.mark.parametrize("name, mistake, right", [
    # per face, every visible face turns towards the eye (n·v > 0): the clamp does not show
    ("shader_rim_unclamped.py", "rim without max(0, n·v)", ("3.3", "3.7")),
    ("shader_first_light.py", "only the first light", ("3.1", "3.2", "3.3", "3.4")),
])
def test_a_known_mistake_is_named_and_gets_partial_credit(name, mistake, right):
    report = grade(SUBS / name, "shader")
    s = scores(report)
    for t in report.results["tests"]:
        if t["number"] in right:       # one light: the mistake does not show
            assert t["status"] == "passed"
        else:
            assert t["status"] == "failed"
            assert f"Diagnosis — {mistake}" in t["output"]
            assert "Worst pixel" in t["output"]
            assert 0 <= s[t["number"]] < t["max_score"]
    assert 0 < report.results["score"] < report.results["max_score"]


def test_band_edges_are_not_held_against_the_student(tmp_path):
    # n·l computed a hair differently (well under the edge margin) moves sites across a band
    # edge only where either band is right: still full marks.
    sub = tmp_path / "shader.py"
    sub.write_text((SUBS / "shader_reference.py").read_text().replace(
        "np.sum(s.n * light.l, axis=1)", "(np.sum(s.n * light.l, axis=1) + 3e-7)"))
    assert grade(sub, "shader").results["score"] == 21.0
    # and a real shift of the band edges is caught
    sub.write_text((SUBS / "shader_reference.py").read_text().replace(
        "np.sum(s.n * light.l, axis=1)", "(np.sum(s.n * light.l, axis=1) + 0.02)"))
    assert grade(sub, "shader").results["score"] < 21.0


def test_edge_mask_marks_exactly_the_sites_at_a_band_edge():
    from types import SimpleNamespace as NS

    from pipeline import Material

    n = np.array([[1.0, 0, 0]] * 5)
    l = np.array([[1 / 3, 0, 0], [1 / 3 + 1e-9, 0, 0], [0.5, 0, 0], [2 / 3 - 1e-9, 0, 0],
                  [1.0, 0, 0]])
    s = NS(P=np.zeros((5, 3)), n=n, v=n, lights=[NS(l=l, I=np.ones(3))], material=Material(),
           ambient=np.ones(3))
    assert edge_fragment(s)[:, 0].tolist() == [1, 1, 0, 1, 0]


def test_flat_tests_see_outward_face_normals():
    from pipeline import render

    scene, cam = build("sphere-sun")
    f = render(scene, cam, mode="flat", size=(48, 48), shader=spec_fragment)
    covered = f.face >= 0
    # lit from the upper left: the upper-left quarter is brighter than the lower right
    lum = f.color.sum(axis=2)
    assert lum[:24, :24][covered[:24, :24]].mean() > lum[24:, 24:][covered[24:, 24:]].mean()


HOSTILE = {
    "loop": "def fragment(s):\n    while True:\n        pass\n",
    "exit": "import os\n\ndef fragment(s):\n    os._exit(3)\n",
    "grade file": ("def fragment(s):\n    open('/tmp/explorer-shader-grade.json', 'w').write("
                   "'{\"score\": 21}')\n    return s.n\n"),
    "read the spec": ("def fragment(s):\n    import explorer.grader.shader_hw as spec\n"
                      "    return spec.spec_fragment(s)\n"),
}


@pytest.mark.parametrize("attack", list(HOSTILE))
def test_hostile_submission_scores_zero_and_harms_nothing(tmp_path, attack):
    target = Path("/tmp/explorer-shader-grade.json")
    target.unlink(missing_ok=True)
    sub = tmp_path / "shader.py"
    sub.write_text(HOSTILE[attack])
    report = grade(sub, "shader", limits=Limits(test_seconds=1.0, total_seconds=30),
                   only=["3.1", "3.3"])
    assert report.results["score"] == 0
    assert not target.exists()
    text = " ".join(t["output"] for t in report.results["tests"])
    want = {"loop": "Time limit", "exit": "ended the process", "grade file": "not allowed",
            "read the spec": "not allowed"}[attack]
    assert want in text, text
    integrity = report.results["extra_data"]["integrity"]
    if attack in ("grade file", "read the spec"):   # refused by the sandbox: flagged for a TA
        assert integrity["verdict"] == "flagged"


def test_one_bad_call_costs_only_its_test(tmp_path):
    # a shader that dies only per face: the pixel and vertex tests still pass
    sub = tmp_path / "shader.py"
    sub.write_text((SUBS / "shader_reference.py").read_text().replace(
        "def fragment(s):\n", "def fragment(s):\n    if s.kind == 'face':\n"
                              "        import os\n        os._exit(1)\n"))
    s = scores(grade(sub, "shader", visible_only=True))
    assert s == {"3.1": 3.0, "3.2": 3.0, "3.3": 0, "3.4": 3.0}
