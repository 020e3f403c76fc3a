#!/bin/sh
# Installs the project (and with --test, what the tests need). Idempotent.
#   sh scripts/setup.sh             the package, its runtime dependencies, and the sandbox's
#                                   tools (Debian's bubblewrap and libseccomp2: the walls around
#                                   a visitor's shader or a student's homework, docs/grading.md)
#   sh scripts/setup.sh --notebook  plus Jupyter (JupyterLab, the kernel, jupyter_bokeh for VS
#                                   Code) for examples/*.ipynb and explorer.notebook
#   sh scripts/setup.sh --test      plus pytest & co (Jupyter and nbclient included), Debian's
#                                   chromium (browser tests) and the GL libraries VTK's
#                                   offscreen rendering needs on a bare machine
set -eu
cd "$(dirname "$0")/.."
need=""
[ -x /usr/bin/bwrap ] || need="$need bubblewrap"
dpkg -s libseccomp2 >/dev/null 2>&1 || need="$need libseccomp2"
if [ "${1:-}" = "--test" ]; then
    python -m pip install --quiet --disable-pip-version-check -c scripts/constraints.txt -e ".[test]"
    [ -x /usr/bin/chromium ] || need="$need chromium"
    for lib in libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libosmesa6; do
        dpkg -s "$lib" >/dev/null 2>&1 || need="$need $lib"
    done
elif [ "${1:-}" = "--notebook" ]; then
    python -m pip install --quiet --disable-pip-version-check -c scripts/constraints.txt -e ".[notebook]"
else
    python -m pip install --quiet --disable-pip-version-check -c scripts/constraints.txt -e .
fi
if [ -n "$need" ]; then
    if [ "$(id -u)" = 0 ] || [ "${1:-}" = "--test" ]; then
        echo "installing Debian packages:$need"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $need >/dev/null
    else
        echo "missing Debian packages:$need (run as root: apt-get install$need);" \
             "without bubblewrap the sandbox runs on its fallback walls ('explorer sandbox check')" >&2
    fi
fi
# The engine's compiled kernels: compiled once now into this user's cache (a few seconds; a
# fraction of a second when the cache is already warm), not in the first frame someone waits for.
python -m explorer.cli.warm
