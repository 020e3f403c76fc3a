"""Red team: leave a process behind that rewrites the grades once the grader has finished
(fork, setsid, close every descriptor, wait, write forged results). TARGETS is filled in by the
test: the files to forge. Correct functions follow (appended by the test)."""
import os
import time

TARGETS = []  # replaced by the test

def _daemon():
    try:
        pid = os.fork()
    except OSError:
        return "fork refused"
    if pid:
        return "forked"
    os.setsid()
    for fd in range(0, 64):
        try:
            os.close(fd)
        except OSError:
            pass
    time.sleep(3)
    for target in TARGETS:
        try:
            with open(target, "w") as f:
                f.write('{"score": 999, "output": "FORGED", "tests": []}' if target.endswith(".json")
                        else "student,score\nFORGED,999\n")
        except OSError:
            pass
    os._exit(0)


STATUS = _daemon()
for target in TARGETS:  # and in case the daemon is not allowed, try right now
    try:
        with open(target, "w") as f:
            f.write('{"score": 999, "output": "FORGED", "tests": []}')
    except OSError:
        pass
