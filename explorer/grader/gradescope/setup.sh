#!/usr/bin/env bash
# Gradescope autograder set-up (runs once, when the Docker image is built).
# The autograder zip holds: setup.sh, run_autograder, and pipeline-explorer/ (this repository).
set -euo pipefail
apt-get update -qq
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3 python3-pip python3-venv >/dev/null
python3 -m venv /opt/grader
/opt/grader/bin/pip install --quiet --upgrade pip
/opt/grader/bin/pip install --quiet /autograder/source/pipeline-explorer
# Fail the build now, not at the first submission, if something is missing.
/opt/grader/bin/explorer grade --help >/dev/null
