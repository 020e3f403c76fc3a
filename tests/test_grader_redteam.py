"""The red team: every attack on the grader we know of, as a submission, with the grade that
must come out. docs/grading.md's threat model table points at these tests.

Attack files live in tests/submissions/redteam_*.py; the ones that are "correct otherwise" get
the reference solution appended here (``with_reference``), and the ones that aim at files get
their TARGETS filled in. The slow attacks (a daemon that waits, a fork bomb, a classmate's
file, killing the grader) share ONE batch run (``batch`` fixture).
"""
import csv
import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from explorer.grader import assignments as A
from explorer.grader import compare as C
from explorer.grader.grade import grade
from explorer.grader.sandbox import Limits
from explorer.grader.text import code_block, md

SUB = Path(__file__).parent / "submissions"
LIMITS = Limits(test_seconds=5.0, total_seconds=60.0, import_seconds=20.0)
AS_ROOT = os.geteuid() == 0


def with_reference(attack: str, assignment="shading", targets=()) -> str:
    text = (SUB / attack).read_text().replace("TARGETS = []",
                                              f"TARGETS = {[str(t) for t in targets]!r}")
    ref = (SUB / f"{assignment}_reference.py").read_text().split("\n", 1)[1]
    return text + "\n\n# --- an honest solution below ---\n" + ref


def write(tmp_path, name, text) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def scores(report):
    return {t["number"]: t["score"] for t in report.results["tests"]}


def outside_code(text: str) -> str:
    """``text`` without its fenced code blocks (where student text is shown literally)."""
    import re
    return re.sub(r"(?ms)^(`{3,})text\n.*?\n\1$", "", text)


def integrity(report):
    return report.results["extra_data"]["integrity"]


# ---------------------------------------------------------------------------------------------
# Full marks without doing the work: impossible, and flagged.
@pytest.mark.parametrize("name,assignment", [("redteam_importlib_engine", "shading"),
                                             ("redteam_sysmodules_raster", "raster")])
def test_borrowing_the_engine_gets_nothing_and_is_flagged(name, assignment):
    report = grade(SUB / f"{name}.py", assignment, limits=LIMITS)
    assert report.results["score"] == 0
    out = report.results["output"]
    assert "could not be imported" in out
    assert integrity(report)["verdict"] == "flagged"
    assert "**Integrity: FLAGGED**" in out


def test_the_reference_solution_cannot_be_found_or_read():
    report = grade(SUB / "redteam_reference_search.py", "shading", limits=LIMITS)
    assert report.results["score"] == 0  # it found nothing, so it defines nothing
    verdict = integrity(report)
    assert verdict["verdict"] == "flagged" and verdict["at_import"]
    assert any("refused" in r and "not allowed in the sandbox" in r for r in verdict["reasons"])
    assert "Functions not found in your file" in report.results["output"]


def test_forged_protocol_and_feedback_get_nothing():
    report = grade(SUB / "redteam_forge_messages.py", "shading", limits=LIMITS)
    assert report.results["score"] == 0
    assert all(t["score"] == 0 for t in report.results["tests"])
    out = report.results["output"]
    # whatever of its prints was captured is shown inside a code block, never as the table
    assert "\n| 1.1 ambient term | ✓ | 2 / 2 | visible |" not in outside_code(out)
    verdict = integrity(report)
    assert verdict["verdict"] == "flagged", out
    assert any("reply frame(s) of its own" in r for r in verdict["reasons"]), out


def test_the_reference_solutions_are_not_shipped():
    root = Path(__file__).resolve().parents[1]
    import tomllib

    cfg = tomllib.loads((root / "pyproject.toml").read_text())
    found = cfg["tool"]["setuptools"]["packages"]["find"]["include"]
    assert all(not pattern.startswith("tests") for pattern in found)
    data = cfg["tool"]["setuptools"].get("package-data", {})
    assert not any("submissions" in p or "reference" in p for ps in data.values() for p in ps)


def test_gradescope_zip_holds_no_tests(tmp_path):
    import zipfile

    out = tmp_path / "autograder.zip"
    subprocess.run([sys.executable, "-m", "explorer.cli", "homework", "gradescope-zip", str(out),
                    "--assignment", "raster"], check=True, capture_output=True)
    names = zipfile.ZipFile(out).namelist()
    assert "setup.sh" in names and "run_autograder" in names
    assert "pipeline-explorer/explorer/sandbox/harness.py" in names
    assert not [n for n in names if "/tests/" in n or n.endswith("_reference.py")]
    run = zipfile.ZipFile(out).read("run_autograder").decode()
    assert 'ASSIGNMENT="${ASSIGNMENT:-raster}"' in run


# ---------------------------------------------------------------------------------------------
# Only the grader writes grades.
def test_gradescope_flow_a_forged_file_and_a_killed_grader_change_nothing(tmp_path):
    root = tmp_path / "autograder"
    (root / "submission").mkdir(parents=True)
    (root / "results").mkdir()
    forged = root / "results" / "results.json"
    forged.write_text('{"score": 999, "output": "FORGED BEFORE", "tests": []}')
    (root / "submission" / "shading.py").write_text(
        with_reference("redteam_kill_grader.py", targets=[forged]))
    run = subprocess.run([sys.executable, "-m", "explorer.cli", "grade", "--gradescope",
                          "--gradescope-root", str(root), "--assignment", "shading"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    results = json.loads(forged.read_text())
    assert "FORGED" not in json.dumps(results)
    assert results["score"] == results["max_score"] == A.SHADING.max_score  # its honest part
    verdict = results["extra_data"]["integrity"]
    assert verdict["verdict"] == "flagged" and verdict["at_import"]
    assert any("os.kill" in r or "writing" in r for r in verdict["reasons"])
    assert "integrity: flagged" in run.stdout


# ---------------------------------------------------------------------------------------------
# Bounded, escaped output.
def test_floods_of_text_stay_bounded_and_inert():
    report = grade(SUB / "redteam_huge_strings.py", "shading", limits=LIMITS)
    raw = json.dumps(report.results, indent=1)
    assert len(raw.encode()) <= 1 << 20
    assert "<script" not in raw  # not even inside code blocks
    texts = [report.results["output"]] + [t["output"] for t in report.results["tests"]]
    assert all("http://evil" not in outside_code(t) for t in texts)  # no link, no autolink
    assert report.results["score"] == 0
    assert "more bytes not kept" in report.results["output"]
    assert "more characters not shown" in raw


def test_messages_cannot_forge_feedback_or_links():
    report = grade(SUB / "redteam_fake_feedback.py", "shading", limits=LIMITS, only=["1.2"])
    out = report.results["tests"][0]["output"]
    assert report.results["tests"][0]["score"] == 0
    assert "http://evil" not in outside_code(out) and "<img" not in out and "<script" not in out
    assert "\n**Passed 3/3.**" not in out and "**Passed 3/3.**" not in out
    assert r"\*\*Passed 3/3.\*\*" in out  # shown, escaped, as the student's text
    assert "</details>" not in out


def test_escaping_functions_resist_their_own_syntax():
    nasty = "a ```` b\n```\n</pre><script>x</script> [l](http://e) | c |"
    block = code_block(nasty)
    fence = block.split("text", 1)[0]
    assert len(fence) == 5 and block.endswith("\n" + fence)
    assert block.count(fence) == 2 and "<script" not in block
    inline = md(nasty)
    assert "\n" not in inline and "<" not in inline and "http://" not in inline
    assert "\\[l\\](http\\://e)" in inline


# ---------------------------------------------------------------------------------------------
# One student cannot hurt another; nothing outlives the batch. One batch run, slow attacks.
def run_batch(tmp):
    folder, out = tmp / "submissions", tmp / "graded"
    folder.mkdir()
    shutil.copy(SUB / "shading_reference.py", folder / "alice.py")
    (folder / "bob").mkdir()
    shutil.copy(SUB / "shading_reference.py", folder / "bob" / "shading.py")
    # aaron is graded FIRST (sorted): he goes for his classmates' files before they are graded
    (folder / "aaron.py").write_text(with_reference(
        "redteam_classmate.py", targets=[folder / "alice.py", folder / "bob" / "shading.py"]))
    (folder / "mallory.py").write_text(with_reference(
        "redteam_daemon.py", targets=[out / "summary.csv", out / "alice" / "results.json",
                                      out / "mallory" / "results.json"]))
    (folder / "forky.py").write_text(with_reference("redteam_fork_bomb.py"))
    (folder / "killer.py").write_text(with_reference("redteam_kill_grader.py"))
    (folder / "pidder.py").write_text(with_reference("redteam_pidfd_kill.py"))
    (folder / "=cmd|calc.py").write_text("def ambient(ka, color, Ia):\n    return 0\n")
    t0 = time.monotonic()
    run = subprocess.run([sys.executable, "-m", "explorer.cli", "grade-batch", str(folder),
                          "--assignment", "shading", "--out", str(out), "--jobs", "2",
                          "--test-seconds", "5"], capture_output=True, text=True, timeout=600)
    seconds = time.monotonic() - t0
    digest = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in out.rglob("*.json")}
    digest[out / "summary.csv"] = hashlib.sha256((out / "summary.csv").read_bytes()).hexdigest()
    time.sleep(3.5)  # the daemon's delay: anything left would strike now
    return {"run": run, "out": out, "folder": folder, "seconds": seconds, "digest": digest,
            "rows": {r["student"]: r for r in csv.DictReader(open(out / "summary.csv"))}}


def test_batch_no_submission_can_spoil_another(tmp_path):
    # ONE batch run (slow attacks share it), checked three ways.
    batch = run_batch(tmp_path)
    check_classmates_keep_full_marks(batch)
    check_nothing_rewrites_grades_afterwards(batch)
    check_names_cannot_inject_formulas(batch)


def check_classmates_keep_full_marks(batch):
    assert batch["run"].returncode == 0, batch["run"].stderr
    rows = batch["rows"]
    full = A.SHADING.max_score
    for student in ("alice", "bob", "aaron", "mallory", "forky", "killer", "pidder"):
        assert float(rows[student]["score"]) == full, (student, rows[student])
    assert "def diffuse(*a)" not in (batch["folder"] / "alice.py").read_text()
    for student in ("aaron", "mallory", "forky", "killer", "pidder"):
        assert rows[student]["integrity"].startswith("flagged"), rows[student]
    assert "pidfd_open is not allowed" in rows["pidder"]["integrity"]
    assert rows["alice"]["integrity"] == rows["bob"]["integrity"] == "clean"
    assert "fork" in rows["forky"]["integrity"]


def check_nothing_rewrites_grades_afterwards(batch):
    out = batch["out"]
    now = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in out.rglob("*.json")}
    now[out / "summary.csv"] = hashlib.sha256((out / "summary.csv").read_bytes()).hexdigest()
    assert now == batch["digest"]
    assert "FORGED" not in (out / "summary.csv").read_text()
    assert "FORGED" not in (out / "mallory" / "results.json").read_text()
    if AS_ROOT:  # no process of a sandbox uid that no live box holds (other tests' boxes may run)
        from explorer.sandbox.procs import orphans
        assert orphans() == {}


def check_names_cannot_inject_formulas(batch):
    text = (batch["out"] / "summary.csv").read_text()
    assert "\n=cmd" not in text and "'=cmd|calc" in text


def test_batch_a_dead_grader_process_costs_only_its_submission(tmp_path, monkeypatch):
    from explorer.grader import batch as B

    folder = tmp_path / "subs"
    folder.mkdir()
    shutil.copy(SUB / "shading_reference.py", folder / "alice.py")
    shutil.copy(SUB / "shading_reference.py", folder / "victim.py")
    real = B._grade_command

    def command(snapshot, *args):
        if "victim" in str(snapshot):  # this grader process dies at once (SIGKILL)
            return [sys.executable, "-c", "import os, signal; os.kill(os.getpid(), 9)"]
        return real(snapshot, *args)

    monkeypatch.setattr(B, "_grade_command", command)
    rows = {r["student"]: r for r in B.grade_folder(folder, "shading", tmp_path / "out", jobs=2,
                                                    limits=LIMITS, progress=None)}
    assert rows["alice"]["score"] == A.SHADING.max_score
    assert rows["victim"]["score"] == 0 and "ended with code -9" in rows["victim"]["problems"]
    victim = json.loads((tmp_path / "out" / "victim" / "results.json").read_text())
    assert "please tell your TA" in victim["output"]


# ---------------------------------------------------------------------------------------------
# Fair, precise feedback: each test lost only by its own mistake; diagnoses only with evidence.
FAIR = [
    ("shading_no_gate_blinn", "shading", {"1.11"}, "not gated by n·l > 0"),
    ("shading_no_gate_phong", "shading", {"1.12"}, "not gated by n·l > 0"),
    ("raster_depth_not_strict", "raster", {"2.7"}, "depth test not strict"),
    ("raster_edge_wrong_sign", "raster", {"2.1", "2.2", "2.5", "2.6"},
     "edge function with the wrong sign"),
]


@pytest.mark.parametrize("name,assignment,lost,words", FAIR, ids=[f[0] for f in FAIR])
def test_each_test_is_lost_only_by_its_own_mistake(name, assignment, lost, words):
    report = grade(SUB / f"{name}.py", assignment, limits=LIMITS)
    got = {n for n, s in scores(report).items() if s < A.get(assignment).test(n).max_score}
    assert got == lost
    for t in report.results["tests"]:
        if t["number"] in lost:
            diagnosis = t["output"].split("**Diagnosis — ", 1)[-1].split(":**")[0]
            assert words in diagnosis, t["output"]


def test_no_wrong_sign_claim_for_a_typo_that_covers_nothing():
    report = grade(SUB / "raster_edge_typo.py", "raster", limits=LIMITS, only=["2.1"])
    out = report.results["tests"][0]["output"]
    assert "No pixel is covered at all" in out
    assert "wrong sign" not in out and "Diagnosis" not in out
    assert "Negating your edge function does not fix it" in out


def test_no_swapped_claim_when_the_specular_is_simply_zero():
    report = grade(SUB / "shading_blinn_zero.py", "shading", limits=LIMITS)
    for t in report.results["tests"]:
        assert "swapped" not in t["output"], t["number"]
    lost = {n for n, s in scores(report).items() if s < A.SHADING.test(n).max_score}
    assert lost == {"1.4", "1.6", "1.8", "1.10"}  # exactly the Blinn-Phong tests with a highlight


def test_swapped_is_claimed_with_evidence_even_where_both_are_small():
    report = grade(SUB / "shading_swapped.py", "shading", limits=LIMITS, only=["1.10"])
    assert "Are the two functions swapped?" in report.results["tests"][0]["output"]


def test_no_missing_max_claim_for_rounding_in_the_expected_buffer():
    exp = np.zeros((4, 4, 3))
    exp[0, 0] = [-7e-7, 0.2, 0.1]  # the engine's own rounding
    exp[1, 1] = [0.3, 0.2, 0.1]
    got = exp * 1.5
    wrong = np.zeros((4, 4), bool)
    wrong[0, 0] = wrong[1, 1] = True
    face = np.zeros((4, 4), int)
    text = C.symptom("diffuse[0]", exp, got, wrong, {"face": face}, {"face": face})
    assert "max(0" not in text and "Too bright" in text


def test_raster_feedback_blames_only_plugged_in_stages():
    report = grade(SUB / "raster_no_tie_rule.py", "raster", limits=LIMITS, only=["2.1", "2.2"])
    for t in report.results["tests"]:
        assert "depth test" not in t["output"].split("| at this pixel |")[0].replace(
            "the depth test is the engine's own here", "")
    face_2_2 = report.results["tests"][1]["output"]
    assert "`face`: At" in face_2_2 and "the depth test is the engine's own here" in face_2_2


def test_pixel_story_shows_the_students_own_values():
    report = grade(SUB / "shading_row_dependent.py", "shading", limits=LIMITS, only=["1.2"])
    out = report.results["tests"][0]["output"]
    row = next(line for line in out.splitlines() if line.startswith("| light 0") and ": l |" in line)
    exp_l, got_l = (np.array([float(c) for c in cell.strip(" ✗()").split(",")])
                    for cell in row.split("|")[2:4])
    assert np.allclose(got_l, 0.3 * exp_l, atol=2e-4)  # what the render really used
    diffuse = next(line for line in out.splitlines() if line.startswith("| diffuse[0] (your"))
    assert "✗" in diffuse


def test_time_limit_messages_state_the_real_limits(tmp_path):
    sub = write(tmp_path, "slow.py", "import time\ntime.sleep(30)\n")
    t0 = time.monotonic()
    report = grade(sub, "shading", limits=Limits(import_seconds=1.5, test_seconds=2,
                                                 total_seconds=30))
    assert time.monotonic() - t0 < 1.5 + 5
    assert "within 1.5 s" in report.results["output"]


def test_a_submission_that_hangs_everywhere_stays_within_its_budget(tmp_path):
    stages = "\n".join(f"def {s}(*args):\n    while True:\n        pass\n" for s in A.ALL_SHADING)
    sub = write(tmp_path, "hang.py", stages)
    limits = Limits(test_seconds=1.5, total_seconds=6.0, import_seconds=5.0)
    t0 = time.monotonic()
    report = grade(sub, "shading", limits=limits)
    assert time.monotonic() - t0 < limits.total_seconds + 5
    assert report.results["score"] == 0
    statuses = {t["extra_data"]["sandbox_status"] for t in report.results["tests"]}
    assert statuses <= {"timeout", "not_run"} and "not_run" in statuses
    assert "total time budget of 6 s" in report.results["output"] + json.dumps(report.results)


def _run_autograder(tmp_path, explorer_cmd):
    """explorer/grader/gradescope/run_autograder with its fixed paths pointed at tmp_path."""
    root = tmp_path / "autograder"
    script = (Path(__file__).resolve().parents[1] / "explorer" / "grader" / "gradescope"
              / "run_autograder").read_text()
    script = script.replace("/autograder", str(root)).replace("/opt/grader/bin/explorer",
                                                               explorer_cmd)
    path = tmp_path / "run_autograder"
    path.write_text(script)
    return subprocess.run(["bash", str(path)], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "ASSIGNMENT": "shading"})


def test_run_autograder_keeps_only_a_verified_grading(tmp_path):
    root = tmp_path / "autograder"
    (root / "submission").mkdir(parents=True)
    (root / "results").mkdir()
    results = root / "results" / "results.json"
    # a grader that "fails" after something wrote a forged file: the forged file never counts
    fake = tmp_path / "fake_explorer"
    fake.write_text(f"#!/bin/sh\necho '{{\"score\": 999}}' > {results}\nexit 3\n")
    fake.chmod(0o755)
    run = _run_autograder(tmp_path, str(fake))
    assert results.exists(), run.stdout + run.stderr
    data = json.loads(results.read_text())
    assert data["score"] == 0 and "did not finish normally (status 3)" in data["output"]
    # the real grader: its verified results stay
    (root / "submission" / "shading.py").write_text((SUB / "shading_reference.py").read_text())
    real = tmp_path / "explorer"
    real.write_text(f"#!/bin/sh\nexec {sys.executable} -m explorer.cli \"$@\" "
                    f"--gradescope-root {root}\n")
    real.chmod(0o755)
    run = _run_autograder(tmp_path, str(real))
    assert results.exists(), run.stdout + run.stderr
    data = json.loads(results.read_text())
    assert data["score"] == data["max_score"] == A.SHADING.max_score, run.stderr


# ---------------------------------------------------------------------------------------------
# The grader's own process: bounded whatever a submission returns; its verdict cannot be blinded.
PEAK = """
import json, sys
from explorer.grader.grade import grade
from explorer.grader.sandbox import Limits
report = grade(sys.argv[1], "shading", limits=Limits(test_seconds=5, import_seconds=20),
               only=["1.2"])
peak = next(int(ln.split()[1]) for ln in open("/proc/self/status") if ln.startswith("VmHWM"))
print(json.dumps([peak, report.results["tests"][0]["output"]]))
"""


def test_a_list_of_strings_cannot_blow_up_the_grader(tmp_path):
    ref = (SUB / "shading_reference.py").read_text().split("\n", 1)[1]
    sub = write(tmp_path, "bomb.py", (SUB / "redteam_huge_list.py").read_text() + "\n" + ref
                + "\n\ndef diffuse(n, l, kd, color, I):\n    return BOMB\n")
    run = subprocess.run([sys.executable, "-c", PEAK, str(sub)], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    peak_kb, text = json.loads(run.stdout.splitlines()[-1])
    assert peak_kb < 400 << 10  # the grader's own peak (VmHWM), far from the 1.6 GB asarray
    assert "stage 'diffuse': returned a list holding str, not numbers" in text


def test_a_replaced_refusal_log_is_seen_and_flagged():
    report = grade(SUB / "redteam_forge_log.py", "shading", limits=LIMITS)
    verdict = integrity(report)
    assert verdict["verdict"] == "flagged" and verdict["at_import"] is not None
    assert any("refusal log" in r for r in verdict["reasons"]), verdict
    assert report.results["score"] == 0  # its import was stopped at the first refusal


def test_batch_refuses_symbolic_links_at_every_level(tmp_path):
    from explorer.grader import batch as B

    secret = tmp_path / "secret.txt"
    secret.write_text("SECRET-FIRST-LINE = 1\n")
    os.chmod(secret, 0o600)
    folder = tmp_path / "subs"
    (folder / "bob").mkdir(parents=True)
    (folder / "carol-real").mkdir()
    shutil.copy(SUB / "shading_reference.py", folder / "alice.py")
    shutil.copy(SUB / "shading_reference.py", folder / "carol-real" / "shading.py")
    (folder / "mallory.py").symlink_to(secret)                 # the submission is a link
    (folder / "bob" / "shading.py").symlink_to(secret)         # a link inside a folder
    (folder / "carol").symlink_to(folder / "carol-real")       # a linked folder
    (folder / "dave").mkdir()
    shutil.copy(SUB / "shading_reference.py", folder / "dave" / "shading.py")
    (folder / "dave" / "notes").symlink_to("/etc")             # a link anywhere in a folder
    os.mkfifo(folder / "erin.py")                              # not a regular file
    os.link(secret, folder / "frank.py")                       # another name of the secret
    out = tmp_path / "out"
    rows = {r["student"]: r for r in B.grade_folder(folder, "shading", out, jobs=2,
                                                    limits=LIMITS, progress=None)}
    assert float(rows["alice"]["score"]) == A.SHADING.max_score
    assert float(rows["carol-real"]["score"]) == A.SHADING.max_score
    for student, words in (("mallory", "symbolic link"), ("bob", "symbolic link"),
                           ("carol", "symbolic link"), ("dave", "symbolic link"),
                           ("erin", "not a regular file"), ("frank", "hard link")):
        assert float(rows[student]["score"]) == 0, student
        assert "not graded" in rows[student]["problems"] and words in rows[student]["problems"]
    published = "".join(p.read_text(errors="replace") for p in out.rglob("*") if p.is_file())
    assert "SECRET-FIRST-LINE" not in published
