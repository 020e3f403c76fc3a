"""Batch mode: a folder with a correct, a buggy and a hostile submission, graded in parallel."""
import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

from explorer.grader import assignments as A

SUB = Path(__file__).parent / "submissions"


def test_grade_batch_folder(tmp_path):
    folder = tmp_path / "submissions"
    folder.mkdir()
    shutil.copy(SUB / "shading_reference.py", folder / "alice.py")
    (folder / "bob").mkdir()
    shutil.copy(SUB / "shading_unnormalized_h.py", folder / "bob" / "shading.py")
    shutil.copy(SUB / "hostile_os_exit.py", folder / "mallory.py")
    (folder / "empty").mkdir()
    out = tmp_path / "graded"
    run = subprocess.run([sys.executable, "-m", "explorer.cli", "grade-batch", str(folder),
                          "--assignment", "shading", "--out", str(out), "--jobs", "2",
                          "--test-seconds", "3"], capture_output=True, text=True, check=True)
    assert "4/4 submissions" in run.stderr  # the progress bar
    rows = {r["student"]: r for r in csv.DictReader(open(out / "summary.csv"))}
    assert set(rows) == {"alice", "bob", "mallory", "empty"}
    full = A.SHADING.max_score
    assert float(rows["alice"]["score"]) == float(rows["alice"]["max_score"]) == full
    assert 0 < float(rows["bob"]["score"]) < full and float(rows["bob"]["test 1.4"]) < 3
    assert 0 < float(rows["mallory"]["score"]) < full
    assert rows["alice"]["integrity"] == "clean" and rows["mallory"]["integrity"] == "clean"
    assert float(rows["empty"]["score"]) == 0 and "no Python file" in rows["empty"]["problems"]
    assert "1.2 crash" in rows["mallory"]["problems"] and rows["alice"]["problems"] == ""
    for student in rows:
        results = json.loads((out / student / "results.json").read_text())
        assert "tests" in results and "score" in results
    assert (out / "bob" / "artifacts" / "1.4" / "diff.png").exists()
    assert "exited with code 1" in (out / "mallory" / "results.md").read_text()
