"""The grader's own failure is never a student's score: when the sandbox cannot run on this
machine (``SandboxUnavailable``) or the grader itself fails, ``explorer grade`` says which and
why, writes no score and exits 75; with --gradescope it writes a results.json without points
that asks the student to tell the TA; ``grade-batch`` refuses before grading or marks the
submission NOT GRADED (never a 0); run_autograder keeps no score either.

The end-to-end case is real: TMPDIR in a folder only root may enter (0700, as per-user temporary
folders are on many systems). On the fallback walls (``EXPLORER_SANDBOX=fallback``: no namespaces)
the box's folder lives there and its own uid cannot reach it: a refusal, not a zero. Inside
bubblewrap's namespaces the box's folder is a tmpfs of its own, so the same TMPDIR grades as
usual (full marks for a correct file)."""
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from explorer.grader import assignments as A
from explorer.grader.grade import grade
from explorer.grader.sandbox import Limits
from explorer.sandbox import SandboxUnavailable, current_walls

SUB = Path(__file__).parent / "submissions"
ROOT_ONLY = pytest.mark.skipif(os.geteuid() != 0, reason="the box has a uid of its own only "
                                                         "as root")


def explorer(*args, env=None, **kw):
    return subprocess.run([sys.executable, "-m", "explorer.cli", *map(str, args)],
                          capture_output=True, text=True, env={**os.environ, **(env or {})},
                          timeout=300, **kw)


def private_tmpdir(tmp_path) -> str:
    d = tmp_path / "private-tmp"
    d.mkdir(mode=0o700)
    os.chmod(d, 0o700)
    return str(d)


@pytest.fixture
def private_tmp(tmp_path):
    """A 0700 TMPDIR, on the fallback walls (where the box's folder is made in TMPDIR)."""
    return {"TMPDIR": private_tmpdir(tmp_path), "EXPLORER_SANDBOX": "fallback"}


@ROOT_ONLY
@pytest.mark.skipif(not current_walls().namespaces, reason="bubblewrap's namespaces are not "
                    "available here (explorer sandbox check)")
def test_inside_namespaces_a_private_tmpdir_grades_as_usual(tmp_path):
    out = tmp_path / "results.json"
    run = explorer("grade", SUB / "shading_reference.py", "--assignment", "shading", "--out",
                   out, env={"TMPDIR": private_tmpdir(tmp_path), "EXPLORER_SANDBOX": "namespaces"})
    assert run.returncode == 0, run.stdout + run.stderr
    results = json.loads(out.read_text())
    assert results["score"] == results["max_score"] == 49


def no_score(results: dict) -> bool:
    return "score" not in results and all("score" not in t for t in results["tests"])


@ROOT_ONLY
@pytest.mark.parametrize("assignment", ["shading", "shader"])
def test_a_private_tmpdir_is_a_refusal_not_a_zero(tmp_path, private_tmp, assignment):
    out = tmp_path / "results.json"
    run = explorer("grade", SUB / f"{assignment}_reference.py", "--assignment", assignment,
                   "--out", out, env=private_tmp)
    assert run.returncode == 75, run.stdout + run.stderr
    assert "NOT GRADED" in run.stderr and "sandbox cannot run on this machine" in run.stderr
    assert not out.exists() and not out.with_suffix(".md").exists()


@ROOT_ONLY
def test_gradescope_gets_results_without_points(tmp_path, private_tmp):
    root = tmp_path / "autograder"
    (root / "submission").mkdir(parents=True)
    (root / "submission" / "shading.py").write_text((SUB / "shading_reference.py").read_text())
    run = explorer("grade", "--gradescope", "--gradescope-root", root, "--assignment",
                   "shading", env=private_tmp)
    assert run.returncode == 75, run.stderr
    results = json.loads((root / "results" / "results.json").read_text())
    assert no_score(results)
    assert "tell your TA" in results["output"] and "not graded" in results["output"]
    assert results["tests"][0]["status"] == "failed"


@ROOT_ONLY
def test_grade_batch_refuses_before_grading(tmp_path, private_tmp):
    subs, out = tmp_path / "subs", tmp_path / "graded"
    subs.mkdir()
    out.mkdir()
    (subs / "alice.py").write_text((SUB / "shading_reference.py").read_text())
    run = explorer("grade-batch", subs, "--assignment", "shading", "--out", out,
                   env=private_tmp)
    assert run.returncode == 75 and "NOT GRADED" in run.stderr, run.stderr
    assert list(out.iterdir()) == []


def test_unavailable_at_the_box_start_propagates(monkeypatch, tmp_path):
    """Whatever the cause (#20's box raises it for every machine failure), grading stops."""
    import explorer.grader.sandbox as S

    def refuse(*args, **kwargs):
        raise SandboxUnavailable("forced in this test")

    monkeypatch.setattr(S, "Sandbox", refuse)
    for assignment in ("shading", "shader"):
        with pytest.raises(SandboxUnavailable, match="forced in this test"):
            grade(SUB / f"{assignment}_reference.py", assignment, limits=Limits())


def test_a_box_that_dies_before_any_user_code_is_the_machines(monkeypatch):
    """The machine check: the student's box "crashed" at import, and so does a box running an
    EMPTY module — then no crash can be blamed on the submission."""
    import explorer.grader.student as ST
    from explorer.sandbox import SandboxCrashed

    class Dying:
        def __init__(self, *args, **kwargs):
            raise SandboxCrashed("the process exited with code 1", 1, "import")

    monkeypatch.setattr(ST, "Sandbox", Dying)
    monkeypatch.setattr("explorer.grader.sandbox.Sandbox", Dying)
    with pytest.raises(SandboxUnavailable, match="EMPTY module"):
        grade(SUB / "shading_reference.py", "shading", limits=Limits())


def test_a_submission_that_kills_its_own_import_is_still_its_own():
    report = grade(SUB / "hostile_os_exit.py", "shading", limits=Limits(test_seconds=3))
    assert report.results["score"] > 0          # the machine check passed: graded as usual


def test_batch_marks_a_submission_not_graded_never_zero(tmp_path, monkeypatch):
    from explorer.grader import batch as B

    folder = tmp_path / "subs"
    folder.mkdir()
    (folder / "alice.py").write_text((SUB / "shading_reference.py").read_text())
    (folder / "victim.py").write_text((SUB / "shading_reference.py").read_text())
    real = B._grade_command

    def command(snapshot, *args):
        if "victim" in str(snapshot):   # this grader process cannot run its sandbox
            return [sys.executable, "-c", "import sys; sys.stderr.write('explorer grade: "
                    "error: NOT GRADED: the sandbox cannot run here\\n'); sys.exit(75)"]
        return real(snapshot, *args)

    monkeypatch.setattr(B, "_grade_command", command)
    out = tmp_path / "out"
    rows = {r["student"]: r for r in B.grade_folder(folder, "shading", out, jobs=2,
                                                    limits=Limits(), progress=None)}
    assert rows["alice"]["score"] == A.SHADING.max_score
    assert rows["victim"]["score"] == "" and "NOT GRADED" in rows["victim"]["problems"]
    table = {r["student"]: r for r in csv.DictReader(open(out / "summary.csv"))}
    assert table["victim"]["score"] == "" and table["victim"]["test 1.1"] == ""
    assert table["victim"]["integrity"] == "not graded"
    assert no_score(json.loads((out / "victim" / "results.json").read_text()))


def test_run_autograder_keeps_no_score_for_not_graded(tmp_path):
    root = tmp_path / "autograder"
    (root / "submission").mkdir(parents=True)
    script = (Path(__file__).resolve().parents[1] / "explorer" / "grader" / "gradescope"
              / "run_autograder").read_text()
    fake = tmp_path / "fake_explorer"
    # a grader that could not run, after something wrote a score: that score never counts
    fake.write_text(f"#!/bin/sh\necho '{{\"score\": 999}}' > {root}/results/results.json\n"
                    f"exit 75\n")
    fake.chmod(0o755)
    path = tmp_path / "run_autograder"
    path.write_text(script.replace("/autograder", str(root)).replace(
        "/opt/grader/bin/explorer", str(fake)))
    run = subprocess.run(["bash", str(path)], capture_output=True, text=True, timeout=60)
    results = json.loads((root / "results" / "results.json").read_text())
    assert no_score(results) and "tell your TA" in results["output"], run.stderr
