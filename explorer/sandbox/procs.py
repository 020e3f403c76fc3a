"""Processes of the sandbox, seen from the trusted parent: find them, kill them, check they are gone.

As root each box runs as a uid of its own (``UidLease``: from a reserved range, held with a lock
file while the box lives), so "every process of that uid" is the whole box whatever it did; a
batch grader ends with ``reap_orphans()``: any process of a sandbox uid that no live box holds.
In a PID namespace the kernel itself ends every process of the box with its first one; these
checks are the second wall, and the only one where namespaces are not available.
"""
from __future__ import annotations

import fcntl
import os
import pwd
import signal
import stat
import tempfile
import time
from pathlib import Path

UID_BASE = 1_900_000_000  # per-box uids: UID_BASE + slot (no passwd entry needed)
NOBODY = 65534            # the fallback where those cannot be used
UID_SLOTS = 4096


def proc_status(pid: str):
    """(real uid, state letter, session id, process group, parent pid) of a process, or None."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            data = f.read()
        uid = os.stat(f"/proc/{pid}").st_uid
    except OSError:
        return None
    try:
        rest = data[data.rindex(b")") + 2:].split()
        return uid, rest[0].decode(), int(rest[3]), int(rest[2]), int(rest[1])
    except (ValueError, IndexError):
        return None


def live(match) -> list[int]:
    """Pids of live (non-zombie) processes for which ``match(uid, sid, pgid, ppid)``."""
    out = []
    try:
        names = os.listdir("/proc")
    except OSError:
        return out
    for name in names:
        if not name.isdigit():
            continue
        st = proc_status(name)
        if st and st[1] not in ("Z", "X") and match(st[0], st[2], st[3], st[4]):
            out.append(int(name))
    return out


def kill_until_gone(match, deadline) -> list[int]:
    """SIGKILL every process ``match`` selects until none is left; [] or the survivors."""
    while True:
        pids = live(match)
        if not pids:
            return []
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        if time.monotonic() > deadline:
            return live(match)
        time.sleep(0.005)


def kill_uid(uid, deadline) -> bool:
    return not kill_until_gone(lambda u, sid, pgid, ppid: u == uid, deadline)


def children(pid: int) -> list[int]:
    """The direct children of ``pid`` (Linux's /proc/PID/task/PID/children, else a scan)."""
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(p) for p in f.read().split()]
    except (OSError, ValueError):
        return live(lambda u, sid, pgid, ppid: ppid == pid)


def status_fields(pid: int) -> dict:
    """/proc/PID/status as {name: value text} ({} if it is gone). Readable from outside for any
    process, so the parent can see a box's uid, no_new_privs, seccomp mode and PID namespace
    depth without asking the box."""
    try:
        with open(f"/proc/{pid}/status") as f:
            lines = f.read().splitlines()
    except OSError:
        return {}
    return dict(line.split(":\t", 1) for line in lines if ":\t" in line)


# ---------------------------------------------------------------------------------------------
def lock_dir() -> Path | None:
    """A root-owned 0700 folder for the uid leases, or None."""
    for base in ("/run", "/var/lock", tempfile.gettempdir()):
        d = Path(base) / "explorer-sandbox-uids"
        try:
            d.mkdir(mode=0o700, exist_ok=True)
            st = os.lstat(d)
            if stat.S_ISDIR(st.st_mode) and st.st_uid == 0 and not st.st_mode & 0o077:
                return d
        except OSError:
            continue
    return None


class UidLease:
    """A uid (and gid) no other live box uses, held with a lock file while the box lives."""

    def __init__(self):
        from .errors import SandboxUnavailable

        self.uid = self.fd = None
        d = lock_dir()
        if d is None:
            raise SandboxUnavailable("no private folder for the sandbox's uid locks (/run, "
                                     "/var/lock or the temp folder, owned by root)")
        start = (os.getpid() * 7919) % UID_SLOTS
        for k in range(UID_SLOTS):
            uid = UID_BASE + (start + k) % UID_SLOTS
            try:
                pwd.getpwuid(uid)
                continue  # a real account: never ours
            except KeyError:
                pass
            fd = os.open(d / f"{uid}.lock", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue
            if kill_uid(uid, time.monotonic() + 5.0):  # leftovers of a crashed parent
                self.uid, self.fd = uid, fd
                return
            os.close(fd)
        raise SandboxUnavailable("no free sandbox uid (all 4096 are held by live boxes)")

    def release(self):
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def orphans(kill: bool = False) -> dict:
    """{uid: [pids]} of live processes of sandbox uids that no live box holds (root only); with
    ``kill``, they are killed (checked gone)."""
    if os.geteuid() != 0:
        return {}
    d = lock_dir()
    uids = {}
    for name in os.listdir("/proc") if os.path.isdir("/proc") else []:
        if name.isdigit():
            st = proc_status(name)
            if st and UID_BASE <= st[0] < UID_BASE + UID_SLOTS and st[1] not in ("Z", "X"):
                uids.setdefault(st[0], []).append(int(name))
    found = {}
    for uid, pids in uids.items():
        fd = None
        if d is not None:
            fd = os.open(d / f"{uid}.lock", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue  # a live box owns this uid
        try:
            found[uid] = pids
            if kill:
                kill_uid(uid, time.monotonic() + 5.0)
        finally:
            if fd is not None:
                os.close(fd)
    return found


def reap_orphans() -> int:
    """Kill every process of a sandbox uid that no live box holds (root only; a batch grader
    calls this once its grader processes have ended). Returns how many were killed."""
    return sum(len(p) for p in orphans(kill=True).values())
