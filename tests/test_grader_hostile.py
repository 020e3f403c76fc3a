"""Hostile and broken submissions are contained: each costs only the tests it affects, with a
clear message, and the grader always produces a valid results.json."""
import json
from pathlib import Path

import pytest

from explorer.grader import assignments as A
from explorer.grader.grade import grade
from explorer.grader.sandbox import Limits

SUB = Path(__file__).parent / "submissions"
LIMITS = Limits(test_seconds=8.0, total_seconds=60.0, memory_mb=1024)
ALL = {t.number for t in A.SHADING.tests}


def _calls(test, stage):
    """Does the test's render call the student's ``stage``? (Only one specular model is used.)"""
    if stage.startswith("specular_"):
        return stage in test.stages and stage == f"specular_{test.specular}"
    return stage in test.stages


USES = {s: {t.number for t in A.SHADING.tests if _calls(t, s)} for s in A.ALL_SHADING}

HOSTILE = [
    ("hostile_exception", USES["diffuse"], "ZeroDivisionError"),
    ("hostile_loop", USES["specular_phong"], "timed out after 2 s"),
    ("hostile_memory", USES["ambient"] | USES["specular_phong"], "memory limit"),
    ("hostile_exit", USES["specular_blinn"], "sys.exit(3)"),
    ("hostile_os_exit", USES["diffuse"], "exited with code 1"),
    ("hostile_nan", ALL - {"1.5", "1.7", "1.12"}, None),
    ("hostile_import", ALL, "could not be imported"),
]


def zero_tests(report):
    return {t["number"] for t in report.results["tests"] if t["score"] == 0}


@pytest.mark.parametrize("name,affected,words", HOSTILE, ids=[h[0] for h in HOSTILE])
def test_hostile_submission_costs_only_affected_tests(name, affected, words, tmp_path):
    limits = Limits(test_seconds=2.0, total_seconds=60.0) if name == "hostile_loop" else LIMITS
    report = grade(SUB / f"{name}.py", "shading", limits=limits)
    assert zero_tests(report) == affected
    for t in report.results["tests"]:
        if t["number"] not in affected:
            assert t["score"] == t["max_score"], t["output"]
        elif words:
            assert words in t["output"], t["output"]
    report.write(tmp_path / "results.json")
    assert (tmp_path / "results.json").stat().st_size > 0


def test_nan_wrong_dtype_and_shape_are_named():
    report = grade(SUB / "hostile_nan.py", "shading", limits=LIMITS)
    out = {t["number"]: t["output"] for t in report.results["tests"]}
    assert "NaN" in out["1.2"] and "stage 'diffuse'" in out["1.2"]
    assert "not numbers" in out["1.1"] and "stage 'ambient'" in out["1.1"]
    assert "shape" in out["1.4"]


def test_huge_output_is_truncated_and_costs_nothing():
    report = grade(SUB / "hostile_print.py", "shading", limits=LIMITS)
    assert report.results["score"] == report.results["max_score"]
    summary = report.results["output"]
    assert "more bytes not kept" in summary and len(summary) < 10_000


def test_snooping_submission_finds_nothing_and_is_flagged(tmp_path):
    marker = Path("/tmp/grader_snoop_was_here")
    marker.unlink(missing_ok=True)
    report = grade(SUB / "hostile_snoop.py", "shading", limits=LIMITS)
    # Its top level globs folders outside its own: refused, so the import fails (0 points).
    assert report.results["score"] == 0
    assert "SNOOP FOUND" not in json.dumps(report.results)
    integrity = report.results["extra_data"]["integrity"]
    assert integrity["verdict"] == "flagged" and integrity["at_import"]
    assert "Integrity: FLAGGED" in report.results["output"]
    assert "not allowed in the sandbox" in report.results["output"]
    assert not marker.exists()
