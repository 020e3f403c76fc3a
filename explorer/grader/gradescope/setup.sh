#!/usr/bin/env bash
# Gradescope autograder set-up (runs once, when the Docker image is built).
# The autograder zip (`explorer homework gradescope-zip OUT.zip --assignment A`) holds:
# setup.sh, run_autograder, and pipeline-explorer/ (the project WITHOUT tests/: the reference
# solutions live there and never reach the image).
set -euo pipefail
apt-get update -qq
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3 python3-pip python3-venv >/dev/null
python3 -m venv /opt/grader
/opt/grader/bin/pip install --quiet --upgrade pip
/opt/grader/bin/pip install --quiet /autograder/source/pipeline-explorer
# The grader's code and the installed engine are root's alone: the sandboxed child reads NumPy
# and the standard library while still root, then becomes a uid of its own and can read none of
# it (nor the engine that computes the expected results).
chmod -R go-rwx /opt/grader /autograder/source
# Fail the build now, not at the first submission, if something is missing.
/opt/grader/bin/explorer grade --help >/dev/null
