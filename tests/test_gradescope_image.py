"""The Gradescope recipe builds and grades, as Gradescope runs it: the autograder zip's OWN
setup.sh and run_autograder, unmodified, at Gradescope's paths (/autograder/source,
/autograder/submission, /autograder/results, /opt/grader), as root, in a throw-away root — an
overlay of this machine's root in a mount namespace of its own, so nothing of it reaches this
machine — with a clean environment, so the recipe installs and uses the distribution's
``python3.11`` (the package Ubuntu 22.04, Gradescope's default image, has as well; here it is
Debian 12's), the project's [grader] extra at the pinned versions and nothing else; then one
correct and one wrong submission are graded. Needs root (mounts, chroot); CI runs as root.
"""
import json
import os
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

SUB = Path(__file__).parent / "submissions"

pytestmark = pytest.mark.skipif(
    os.geteuid() != 0 or not shutil.which("unshare") or not shutil.which("chroot"),
    reason="builds a chroot: needs root, unshare and chroot")

SCRIPT = r"""
set -eu
R="$WORK/root"
mount -t overlay overlay -o "lowerdir=/,upperdir=$WORK/upper,workdir=$WORK/work" "$R"
mount -t proc proc "$R/proc"
mount --rbind /dev "$R/dev"
mkdir -p "$R/autograder/submission" "$R/autograder/results"
cp -a "$WORK/source" "$R/autograder/source"
cp "$R/autograder/source/run_autograder" "$R/autograder/run_autograder"
chmod 755 "$R/autograder/run_autograder"
IN="env -i PATH=/usr/local/sbin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8"
t0=$(date +%s)
$IN chroot "$R" bash /autograder/source/setup.sh
echo "setup-seconds $(( $(date +%s) - t0 ))"
$IN chroot "$R" /opt/grader/bin/python -c 'import sys; print("python", sys.version.split()[0])'
$IN chroot "$R" /opt/grader/bin/python -m pip list --format=freeze --disable-pip-version-check \
    > "$WORK/packages.txt"
for name in correct wrong; do
    rm -f "$R"/autograder/submission/*
    cp "$WORK/$name.py" "$R/autograder/submission/shader.py"
    $IN chroot "$R" /autograder/run_autograder > "$WORK/$name.log" 2>&1
    cp "$R/autograder/results/results.json" "$WORK/$name.json"
done
"""


def test_the_zip_builds_and_grades_in_gradescopes_layout(tmp_path):
    work = tmp_path / "gs"
    for d in ("upper", "work", "root", "source"):
        (work / d).mkdir(parents=True)
    zip_path = tmp_path / "autograder.zip"
    subprocess.run([sys.executable, "-m", "explorer.cli", "homework", "gradescope-zip",
                    str(zip_path), "--assignment", "shader"], check=True, capture_output=True)
    zipfile.ZipFile(zip_path).extractall(work / "source")
    shutil.copy(SUB / "shader_reference.py", work / "correct.py")
    shutil.copy(SUB / "shader_l_negated.py", work / "wrong.py")
    t0 = time.monotonic()
    run = subprocess.run(["unshare", "--mount", "--propagation", "private", "bash", "-c",
                          SCRIPT], env={**os.environ, "WORK": str(work)},
                         capture_output=True, text=True, timeout=900)
    seconds = time.monotonic() - t0
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert "python 3.11." in run.stdout, run.stdout            # the image's python3.11
    packages = {line.split("==")[0].lower(): line.split("==")[-1]
                for line in (work / "packages.txt").read_text().split()}
    pins = dict(line.split("==") for line in (Path(__file__).parents[1] / "scripts"
                                              / "constraints.txt").read_text().splitlines()
                if "==" in line and not line.startswith("#"))
    assert packages["numpy"] == pins["numpy"] and packages["pillow"] == pins["pillow"]
    assert not {"vtk", "pyvista", "panel", "matplotlib", "trimesh", "bokeh"} & set(packages)
    correct = json.loads((work / "correct.json").read_text())
    wrong = json.loads((work / "wrong.json").read_text())
    assert correct["score"] == correct["max_score"] > 0, (work / "correct.log").read_text()
    assert 0 < wrong["score"] < wrong["max_score"], (work / "wrong.log").read_text()
    assert "l points away from the light" in json.dumps(wrong)
    print(f"gradescope image: built and graded twice in {seconds:.0f} s "
          f"({run.stdout.strip().splitlines()[0]})")
