"""The autograder: reference solutions get full marks, planted mistakes lose points exactly on
the tests that should catch them (with a message naming the symptom), results.json is valid."""
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from explorer.grader import assignments as A
from explorer.grader.grade import grade
from explorer.grader.sandbox import Limits

SUB = Path(__file__).parent / "submissions"
LIMITS = Limits(test_seconds=5.0, total_seconds=60.0)


def failing(report):
    return {t["number"] for t in report.results["tests"] if t["score"] < t["max_score"]}


def check_results_format(results, assignment):
    a = A.get(assignment)
    assert set(results) >= {"score", "max_score", "execution_time", "tests", "output"}
    json.dumps(results)  # serialisable
    assert results["max_score"] == a.max_score
    assert abs(results["score"] - sum(t["score"] for t in results["tests"])) < 1e-6
    for t, spec in zip(results["tests"], a.tests):
        assert set(t) >= {"number", "name", "score", "max_score", "status", "output",
                          "visibility"}
        assert t["number"] == spec.number and t["max_score"] == spec.max_score
        assert t["status"] in ("passed", "failed")
        assert t["visibility"] == spec.visibility
        assert 0 <= t["score"] <= t["max_score"]
    assert any(t["visibility"] == "after_due_date" for t in results["tests"])


@pytest.mark.parametrize("assignment", ["shading", "raster"])
def test_reference_solution_gets_full_marks(assignment, tmp_path):
    t0 = time.perf_counter()
    report = grade(SUB / f"{assignment}_reference.py", assignment, limits=LIMITS)
    assert time.perf_counter() - t0 < 10.0  # the speed budget (see docs/benchmarks/grader.md)
    check_results_format(report.results, assignment)
    assert report.results["score"] == report.results["max_score"], failing(report)
    assert all(t["status"] == "passed" for t in report.results["tests"])
    report.write(tmp_path / "results.json")
    assert json.loads((tmp_path / "results.json").read_text())["score"] == A.get(
        assignment).max_score
    for t in A.get(assignment).tests:  # the student's image, the expected one, the heatmap
        for name in ("student", "expected", "diff"):
            assert (tmp_path / "artifacts" / t.number / f"{name}.png").exists()


ALL_SHADING = {t.number for t in A.SHADING.tests}
PLANTED = [
    ("shading_unnormalized_h", "shading", {"1.4", "1.6", "1.8", "1.10"}, "h not normalised"),
    ("shading_no_clamp", "shading", {"1.2", "1.3", "1.8", "1.9", "1.10"}, "max(0, n·l)"),
    ("shading_l_away", "shading", ALL_SHADING - {"1.1"}, "l points away from the light"),
    ("shading_swapped", "shading", {"1.4", "1.5", "1.6", "1.7", "1.8", "1.9", "1.10"},
     "swapped"),
    ("raster_no_perspective", "raster", {"2.3", "2.5", "2.6"}, "no perspective correction"),
    ("raster_no_tie_rule", "raster", {"2.1", "2.2"}, "covered by both"),
    ("raster_depth_reversed", "raster", {"2.4", "2.5", "2.6", "2.7"}, "depth test reversed"),
    ("shading_h_half", "shading", {"1.4", "1.6", "1.8", "1.10"}, "h = (l + v) / 2"),
    ("shading_r_plus_l", "shading", {"1.5", "1.7", "1.9"}, "r = 2(n·l)n + l"),
    ("raster_bottom_right", "raster", {"2.1", "2.2"}, "bottom-right tie rule"),
]


@pytest.mark.parametrize("name,assignment,caught,words", PLANTED, ids=[p[0] for p in PLANTED])
def test_planted_mistake_loses_points_exactly_where_expected(name, assignment, caught, words,
                                                            tmp_path):
    report = grade(SUB / f"{name}.py", assignment, limits=LIMITS)
    check_results_format(report.results, assignment)
    assert failing(report) == caught
    for t in report.results["tests"]:
        if t["number"] in caught:
            out = t["output"]
            assert t["status"] == "failed" and "Credit:" in out  # partial credit, explained
            assert words in out, out
            assert "**First wrong buffer:" in out and "**Worst pixel:" in out
            assert "| expected | yours |" in out  # expected versus the student's at that pixel
    report.write(tmp_path / "results.json")
    first = sorted(caught)[0]
    assert any(p.name.endswith("-diff.png") or p.name == "diff.png"
               for p in (tmp_path / "artifacts" / first).iterdir())


def test_feedback_names_first_wrong_stage_in_pipeline_order():
    report = grade(SUB / "raster_depth_reversed.py", "raster", limits=LIMITS, only=["2.4"])
    out = report.results["tests"][0]["output"]
    # coverage (before the depth test) is right, the visible object is the first wrong buffer
    assert out.index("`coverage`") < out.index("`mesh`") < out.index("`depth`")
    assert "**First wrong buffer: `mesh`**" in out
    assert "Nothing is visible" in out


def test_visible_only_runs_no_hidden_test():
    report = grade(SUB / "shading_reference.py", "shading", limits=LIMITS, visible_only=True)
    assert {t["visibility"] for t in report.results["tests"]} == {"visible"}


def test_homework_init_and_self_check(tmp_path):
    run = subprocess.run([sys.executable, "-m", "explorer.cli", "homework", "init",
                          str(tmp_path), "--assignment", "raster"],
                         capture_output=True, text=True, check=True)
    starter = tmp_path / "raster.py"
    text = starter.read_text()
    assert "raise NotImplementedError" in text and "def owns_edge(dx, dy):" in text
    assert "--visible-only" in run.stdout and "explorer grade" in run.stdout
    out = tmp_path / "results.json"
    subprocess.run([sys.executable, "-m", "explorer.cli", "grade", str(starter),
                    "--assignment", "raster", "--visible-only", "--out", str(out)],
                   capture_output=True, text=True, check=True)
    results = json.loads(out.read_text())
    visible = [t for t in A.RASTER.tests if t.visibility == "visible"]
    assert results["score"] == 0 and len(results["tests"]) == len(visible) == 5
    assert all("Not implemented yet" in t["output"] for t in results["tests"])
    assert (tmp_path / "results.md").exists()


def test_gradescope_mode_reads_and_writes_standard_locations(tmp_path):
    (tmp_path / "submission").mkdir()
    (tmp_path / "submission" / "shading.py").write_text(
        (SUB / "shading_no_clamp.py").read_text())
    subprocess.run([sys.executable, "-m", "explorer.cli", "grade", "--gradescope",
                    "--gradescope-root", str(tmp_path), "--assignment", "shading"],
                   capture_output=True, text=True, check=True)
    results = json.loads((tmp_path / "results" / "results.json").read_text())
    check_results_format(results, "shading")
    assert 0 < results["score"] < results["max_score"]
    # nothing submitted: still a valid results.json
    empty = tmp_path / "empty"
    (empty / "submission").mkdir(parents=True)
    subprocess.run([sys.executable, "-m", "explorer.cli", "grade", "--gradescope",
                    "--gradescope-root", str(empty), "--assignment", "shading"],
                   capture_output=True, text=True, check=True)
    results = json.loads((empty / "results" / "results.json").read_text())
    assert results["score"] == 0 and "No submission found" in results["output"]


def test_a_consistent_rule_that_owns_other_edges_is_not_double_coverage():
    report = grade(SUB / "raster_bottom_right.py", "raster", limits=LIMITS, only=["2.2"])
    out = report.results["tests"][0]["output"]
    symptom = out.split("**Symptom:** ", 1)[1].split("\n")[0]
    assert "TWO triangles" not in symptom and "covered by both" not in symptom
    assert "none is covered twice: your tie rule is consistent" in symptom


def test_a_misplaced_highlight_is_not_sent_to_the_gate():
    report = grade(SUB / "shading_r_plus_l.py", "shading", limits=LIMITS, only=["1.5"])
    out = report.results["tests"][0]["output"]
    assert "the highlight is in the wrong place" in out and "r = 2(n·l)n + l" in out
    assert "not gated" not in out


def test_the_pixel_story_never_shows_the_lectures_r_as_the_students():
    report = grade(SUB / "shading_r_plus_l.py", "shading", limits=LIMITS, only=["1.5"])
    rows = [line for line in report.results["tests"][0]["output"].splitlines()
            if line.startswith("| light 0") and (": r |" in line or ": h |" in line)]
    assert rows and all("(inside your specular function: not seen)" in r for r in rows)


# ---------------------------------------------------------------------------------------------
# Hidden means hidden: before the due date a student sees the top-level output and the
# visible tests' entries only.
PRINTING = "import itertools\n_CALLS = itertools.count(1)\n" + (
    SUB / "shading_reference.py").read_text().replace(
    "def ambient(ka, color, Ia):\n",
    "def ambient(ka, color, Ia):\n    print('CALL', next(_CALLS), 'I_a', list(Ia))\n")


@pytest.mark.parametrize("assignment", ["shading", "shader"])
def test_hidden_tests_are_hidden_before_the_due_date(assignment, tmp_path):
    sub = tmp_path / f"{assignment}.py"
    sub.write_text(PRINTING if assignment == "shading" else
                   (SUB / "shader_rim_from_nl.py").read_text())
    report = grade(sub, assignment, limits=LIMITS)
    results = report.results
    top = results["output"]
    hidden = [t for t in results["tests"] if t["visibility"] != "visible"]
    visible = [t for t in results["tests"] if t["visibility"] == "visible"]
    assert hidden and visible
    for t in hidden:
        assert t["name"] not in top and f"| {t['number']} " not in top
    got = sum(t["score"] for t in visible)
    out_of = sum(t["max_score"] for t in visible)
    assert f"**{got:g} / {out_of:g}**" in top
    assert f"{len(hidden)} more test(s) ({sum(t['max_score'] for t in hidden):g} points)" in top
    if assignment == "shading":   # it prints in every test that calls its ambient
        assert all("Printed by your code during this test:" in t["output"] for t in hidden)
    for t in hidden:  # what the code printed in a hidden test: only in that test's entry
        printed = t["output"].split("Printed by your code during this test:", 1)
        if len(printed) == 2:
            text = printed[1].split("```text\n", 1)[1].split("\n```", 1)[0]
            assert text.strip() and text.strip() not in top


def test_feedback_points_to_no_file_a_gradescope_student_cannot_open():
    report = grade(SUB / "shading_unnormalized_h.py", "shading", limits=LIMITS)
    for t in report.results["tests"]:
        assert "artifacts/" not in t["output"]
        if t["status"] == "failed":
            assert "](data:image/png;base64," in t["output"]      # a small inline picture
            assert "It differs at" in t["output"]                  # ... and in words
    assert len(json.dumps(report.results).encode()) < 1 << 20


# ---------------------------------------------------------------------------------------------
def cli(*args):
    return subprocess.run([sys.executable, "-m", "explorer.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("args, words", [
    (["--out", "{missing}/results.json"], "does not exist"),
    (["--out", "{tmp}/r.json", "--only", "1.2,9.9"], "has no test 9.9"),
    (["--out", "{tmp}/r.json", "--test-seconds", "-1"], "must be more than 0"),
    (["--out", "{tmp}/r.json", "--memory-mb", "0"], "must be more than 0"),
])
def test_grade_refuses_bad_input_in_one_line(tmp_path, args, words):
    args = [a.format(missing=tmp_path / "nope", tmp=tmp_path) for a in args]
    run = cli("grade", SUB / "shading_reference.py", "--assignment", "shading", *args)
    assert run.returncode == 2 and words in run.stderr, run.stderr
    assert len(run.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "nope").exists() and not (tmp_path / "r.json").exists()


def test_grade_batch_checks_its_folders_before_grading(tmp_path):
    subs = tmp_path / "subs"
    subs.mkdir()
    (subs / "alice.py").write_text((SUB / "shading_reference.py").read_text())
    t0 = time.monotonic()
    for out, words in ((tmp_path / "no" / "graded", "does not exist"),
                       (subs / "graded", "inside the submissions folder")):
        run = cli("grade-batch", subs, "--assignment", "shading", "--out", out)
        assert run.returncode == 2 and words in run.stderr, run.stderr
        assert not out.exists()
    assert time.monotonic() - t0 < 30          # refused at once: nothing was graded


def test_what_a_failing_import_printed_is_in_the_feedback(tmp_path):
    sub = tmp_path / "shading.py"
    sub.write_text("print('reading my notes', 7)\nraise RuntimeError('half done')\n")
    results = grade(sub, "shading", only=["1.1"]).results
    assert "half done" in results["output"]
    assert "reading my notes 7" in results["output"]
