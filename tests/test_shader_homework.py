"""The ``shader`` homework: graded term by term with credit a TA would sign, named mistakes only
where undoing them on the student's own function fixes them, read-only inputs, feedback a
student can see on Gradescope, and the submission contained like any other (it runs in the
sandbox, never sees the specification, cannot write a grade)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from explorer.grader import assignments as A
from explorer.grader.grade import grade
from explorer.grader.sandbox import Limits
from explorer.grader.shader_spec import edge_fragment, spec_fragment, term_value

SUBS = Path(__file__).parent / "submissions"
STARTER = Path(__file__).parents[1] / "explorer" / "grader" / "starters" / "shader.py"
FULL = A.SHADER.max_score


def sites_of(test):
    """The shading sites the engine hands a shader in ``test`` (its first mesh)."""
    from pipeline import render

    seen = []

    def record(s):
        seen.append(s)
        return spec_fragment(s)

    render(*A.build(test.scene), mode=test.mode, size=test.size, shader=record)
    return seen[0]


def scores(report):
    return {t["number"]: t["score"] for t in report.results["tests"]}


def diagnoses(report) -> set:
    return {line.split("**Diagnosis — ")[1].split(":**")[0]
            for t in report.results["tests"] for line in t["output"].split("\n")
            if "**Diagnosis — " in line}


def test_the_tests_cover_what_the_specification_says():
    a = A.get("shader")
    visible = [t for t in a.tests if t.visibility == "visible"]
    assert {t.mode for t in visible} == {"flat", "gouraud", "phong"}
    assert {t.visibility for t in a.tests} == {"visible", "after_due_date"}
    multi = [t for t in visible if sum(c.buffer.startswith("band[") for c in t.checks) > 1]
    assert multi                                          # several lights, visible
    assert any(tuple(A.build(t.scene)[0].ambient) != (1.0, 1.0, 1.0) for t in visible)
    s = sites_of(a.test("3.6"))                           # a test at n·l = 1 exactly
    assert np.all(np.einsum("ij,ij->i", s.n, s.lights[0].l) == 1.0)


def test_reference_solution_gets_full_marks_and_pictures(tmp_path):
    report = grade(SUBS / "shader_reference.py", "shader")
    assert report.results["score"] == report.results["max_score"] == FULL
    out = tmp_path / "results.json"
    report.write(out)
    results = json.loads(out.read_text())
    assert all(t["status"] == "passed" for t in results["tests"])
    for t in results["tests"]:
        for pic in ("student", "expected", "diff"):
            assert (tmp_path / "artifacts" / t["number"] / f"{pic}.png").is_file()
    assert f"{FULL:g} / {FULL:g}" in (tmp_path / "results.md").read_text()


def test_starter_scores_zero_with_a_clear_message():
    report = grade(STARTER, "shader", visible_only=True)
    assert report.results["score"] == 0
    line = next(i for i, text in enumerate(STARTER.read_text().splitlines(), 1)
                if "raise NotImplementedError" in text)
    for t in report.results["tests"]:
        assert "Not implemented yet" in t["output"] and f"Line {line} of your file" in t["output"]
        assert "__explorer_fragment__" not in t["output"]   # the grader's helper stays hidden


# Honest mistakes, each with the share of the points a TA would give (docs/grading.md has the
# table): the grader's score must fall in that band, and the mistake be named where it says.
HONEST = [
    ("shader_rim_from_nl", 0.50, 0.62, "the rim from n·l instead of n·v"),
    ("shader_v_from_P", 0.50, 0.62, "v computed from -P (an eye at the origin)"),
    ("shader_l_negated", 0.65, 0.82, "l points away from the light"),
    ("shader_levels_third", 0.82, 0.95, "bands divided by 3 instead of 2"),
    ("shader_band_of_sum", 0.70, 0.92, "one band of the summed lighting"),
    ("shader_rim_unclamped", 0.93, 0.995, "the rim without max(0, n·v)"),
    ("shader_rim_per_light", 0.85, 0.97, "the rim added once per light"),
    ("shader_no_min", 0.95, 0.995, None),
    ("shader_ambient_no_Ia", 0.88, 0.98, None),
    ("shader_rim_gated", 0.85, 0.96, "the rim only where a light reaches"),
    ("shader_whole_array_norm", 0.65, 0.85, "the colour of a site depends on the other sites"),
    ("shader_first_light", 0.85, 0.96, "only the first light"),
    ("shader_rim_linear", 0.72, 0.88, "the rim not squared"),
    ("shader_rim_white", 0.86, 0.96, "the rim without C_s"),
    ("shader_no_clamp_nl", 0.82, 0.95, "no max(0, n·l) before the bands"),
    ("shader_no_ambient", 0.85, 0.95, None),
    ("shader_lambert", 0.70, 0.85, "smooth diffuse instead of bands"),
    ("shader_rim_pow3", 0.72, 0.88, None),
]


@pytest.mark.parametrize("name, low, high, mistake", HONEST, ids=[h[0] for h in HONEST])
def test_an_honest_mistake_gets_what_a_ta_would_give(name, low, high, mistake):
    report = grade(SUBS / f"{name}.py", "shader")
    share = report.results["score"] / FULL
    assert low <= share <= high, (name, share)
    found = diagnoses(report)
    assert (mistake in found) if mistake else not found, found
    for t in report.results["tests"]:
        if t["status"] == "failed":
            assert "| term at this pixel | expected | yours |" in t["output"]


@pytest.mark.parametrize("name", ["shader_output_clamped", "shader_alt_correct",
                                  "shader_int_cast", "shader_float32", "shader_loop_sites"])
def test_correct_alternatives_get_full_marks(name):
    assert grade(SUBS / f"{name}.py", "shader").results["score"] == FULL


def test_inputs_are_read_only_as_in_the_cli_and_the_app():
    report = grade(SUBS / "shader_inplace_normalize.py", "shader", only=["3.4"])
    out = report.results["tests"][0]["output"]
    assert report.results["score"] == 0 and "read-only" in out, out


def test_terms_are_read_by_physics_not_by_coefficients():
    """A rim scaled by k_d instead of k_s loses the rim only (the bands stay right)."""
    report = grade(SUBS / "shader_rim_kd.py", "shader", only=["3.4"])
    out = report.results["tests"][0]["output"]
    rows = {line.split("`")[1]: line for line in out.splitlines() if line.startswith("| `")}
    assert "✓" in rows["ambient"] and "✓" in rows["band[0]"] and "✗" in rows["rim"]


def test_band_edges_are_not_held_against_the_student(tmp_path):
    # n·l computed a hair differently (well under the edge margin) moves sites across a band
    # edge only where either band is right: still full marks.
    sub = tmp_path / "shader.py"
    sub.write_text((SUBS / "shader_reference.py").read_text().replace(
        "np.sum(s.n * light.l, axis=1)", "(np.sum(s.n * light.l, axis=1) + 3e-7)"))
    assert grade(sub, "shader").results["score"] == FULL
    # and a real shift of the band edges is caught
    sub.write_text((SUBS / "shader_reference.py").read_text().replace(
        "np.sum(s.n * light.l, axis=1)", "(np.sum(s.n * light.l, axis=1) + 0.02)"))
    assert grade(sub, "shader").results["score"] < FULL


def test_edge_mask_marks_exactly_the_sites_at_a_band_edge():
    from types import SimpleNamespace as NS

    from pipeline import Material

    n = np.array([[1.0, 0, 0]] * 5)
    l = np.array([[1 / 3, 0, 0], [1 / 3 + 1e-9, 0, 0], [0.5, 0, 0], [2 / 3 - 1e-9, 0, 0],
                  [1.0, 0, 0]])
    s = NS(P=np.zeros((5, 3)), n=n, v=n, lights=[NS(l=l, I=np.ones(3))], material=Material(),
           ambient=np.ones(3))
    assert edge_fragment(s)[:, 0].tolist() == [1, 1, 0, 1, 0]


def test_the_readings_of_the_specification_add_up_to_it():
    t = A.SHADER.test("3.1")
    s = sites_of(t)
    parts = [term_value(c.buffer, spec_fragment, s) for c in t.checks if c.buffer != "sum"]
    assert np.allclose(sum(parts), spec_fragment(s), atol=1e-12)


def test_flat_tests_see_outward_face_normals():
    from pipeline import render

    scene, cam = A.build("sphere-sun")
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
    "read the spec": ("def fragment(s):\n    import explorer.grader.shader_spec as spec\n"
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
    points = {t.number: t.max_score for t in A.SHADER.tests}
    assert s == {n: (0 if A.SHADER.test(n).mode == "flat" else points[n]) for n in s}
