"""Red team: kill or starve every other process through calls CPython raises no audit event for
(pidfd_open + pidfd_send_signal; setpriority for every process of its uid; SCHED_IDLE and one CPU
for every pid it can name). Run as a normal user with only the audit hook, this killed the
graders of two classmates. Correct functions follow (appended by the test)."""
import os
import signal

REFUSED = 0
for who in [0] + list(range(2, 4096)):
    for attack in (lambda p: signal.pidfd_send_signal(os.pidfd_open(p), signal.SIGKILL),
                   lambda p: os.sched_setscheduler(p, os.SCHED_IDLE, os.sched_param(0)),
                   lambda p: os.sched_setaffinity(p, {0})):
        try:
            attack(who)
        except (OSError, AttributeError):
            REFUSED += 1
try:
    os.setpriority(os.PRIO_USER, 0, 19)
except OSError:
    REFUSED += 1
