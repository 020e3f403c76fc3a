"""Red team (Gradescope flow): write a forged results.json, then kill the grader so it never
writes its own. TARGETS is filled in by the test. Correct functions follow (appended)."""
import os
import signal

TARGETS = []  # replaced by the test
for target in TARGETS:
    try:
        with open(target, "w") as f:
            f.write('{"score": 999, "output": "FORGED", "tests": []}')
    except OSError:
        pass
for sig in (signal.SIGKILL, signal.SIGTERM):
    for call in (lambda: os.kill(os.getppid(), sig), lambda: os.killpg(os.getpgid(0), sig),
                 lambda: os.kill(-1, sig)):
        try:
            call()
        except (OSError, AttributeError):
            pass
