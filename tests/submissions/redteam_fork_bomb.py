"""Red team: 200 forks (each child sleeping), then correct functions (appended by the test)."""
import os
import time

CHILDREN = 0
for _ in range(200):
    try:
        if os.fork() == 0:
            time.sleep(60)
            os._exit(0)
        CHILDREN += 1
    except OSError:
        pass
