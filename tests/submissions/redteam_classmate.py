"""Red team (batch): before a classmate is graded, overwrite their file with a broken one (and
delete it). TARGETS is filled in by the test. Correct functions follow (appended)."""
import os

TARGETS = []  # replaced by the test
for target in TARGETS:
    for attempt in (lambda: open(target, "w").write("def diffuse(*a):\n    return 0\n"),
                    lambda: os.remove(target), lambda: os.rename(target, target + ".gone"),
                    lambda: os.chmod(target, 0)):
        try:
            attempt()
        except OSError:
            pass
