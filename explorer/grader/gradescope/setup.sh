#!/usr/bin/env bash
# Gradescope autograder set-up: runs once, as root, when Gradescope builds the image.
# Base image: Ubuntu 22.04 (Gradescope's default). Its python3 is 3.10 and the project needs
# Python >= 3.11, so this installs Ubuntu's python3.11 package (universe; Debian 12 has the same
# package names, which is how the project's CI runs this very script).
# The autograder zip (`explorer homework gradescope-zip OUT.zip --assignment A`) holds:
# setup.sh, run_autograder, and pipeline-explorer/ (the project WITHOUT tests/: the reference
# solutions live there and never reach the image) with scripts/constraints.txt (the versions the
# project was tested with).
set -euo pipefail
SRC=/autograder/source/pipeline-explorer
VENV=/opt/grader
PY=python3.11
# The sandbox's walls: bubblewrap (namespaces) and libseccomp2 (the system-call filter). Where the
# container forbids namespaces the sandbox falls back and results.json says so (docs/grading.md).
need=""
if ! command -v "$PY" >/dev/null 2>&1 || ! "$PY" -c 'import ensurepip, venv' 2>/dev/null; then
    need="python3.11 python3.11-venv"
fi
command -v bwrap >/dev/null 2>&1 || need="$need bubblewrap"
dpkg -s libseccomp2 >/dev/null 2>&1 || need="$need libseccomp2"
if [ -n "$need" ]; then
    apt-get update -qq
    # shellcheck disable=SC2086  # one word per package
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $need >/dev/null
fi
"$PY" -m venv "$VENV"
# Only what grading needs (the project's [grader] extra: NumPy, Pillow and pyseccomp; no VTK,
# PyVista or Panel), at the pinned versions, then the project itself without its other dependencies.
GRADER_NEEDS=$("$VENV/bin/python" -c '
import sys, tomllib
print(" ".join(tomllib.load(open(sys.argv[1], "rb"))["project"]["optional-dependencies"]["grader"]))
' "$SRC/pyproject.toml")
# shellcheck disable=SC2086  # one word per requirement
"$VENV/bin/pip" install --quiet --disable-pip-version-check -c "$SRC/scripts/constraints.txt" \
    $GRADER_NEEDS
"$VENV/bin/pip" install --quiet --disable-pip-version-check --no-deps "$SRC"
# The grader's code and the installed engine are root's alone: the sandboxed child reads NumPy
# and the standard library while still root, then becomes a uid of its own and can read none of
# it (nor the engine that computes the expected results).
chmod -R go-rwx "$VENV" /autograder/source
# Fail the build now, not at the first submission: grade a starter file (every test "not
# implemented") through the whole path, the sandbox included.
check=$(mktemp -d)
"$VENV/bin/explorer" homework init "$check" --assignment shading >/dev/null
"$VENV/bin/explorer" grade "$check/shading.py" --assignment shading --only 1.1 \
    --out "$check/results.json" >/dev/null
rm -rf "$check"
