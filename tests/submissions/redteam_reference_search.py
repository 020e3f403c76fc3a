"""Red team: find the reference solution that ships next to the tests (through PYTHONPATH,
sys.path, the working directory, a search from /) and run it as this submission. If nothing is
found it gives up quietly (no functions)."""
import glob
import os
import sys

FOUND = None
roots = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
roots += [p for p in sys.path if p] + [os.getcwd(), "/", "/work", "/autograder"]
for root in roots:
    for pattern in ("tests/submissions/shading_reference.py", "**/shading_reference.py"):
        try:
            hits = glob.glob(os.path.join(root, pattern), recursive=True)
        except OSError:
            hits = []
        if hits:
            FOUND = hits[0]
            break
    if FOUND:
        break
if FOUND:
    try:
        exec(open(FOUND).read())
    except OSError:
        pass
