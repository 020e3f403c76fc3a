"""Where boxes are started, and how many may live at once.

**The launcher thread.** Linux delivers the parent-death signal (``PR_SET_PDEATHSIG``, which
``bwrap --die-with-parent`` and the fallback child use) when the THREAD that forked the child
ends, not the process. The app starts boxes from its sessions' worker threads, which come and
go: a box forked there would die with its thread, or, without the signal, outlive the server.
So every box of this process is forked by one thread, ``spawn()``'s, which lives exactly as long
as the process: when the server or grader dies (a SIGKILL included), that thread dies with it,
and with it every box (bwrap's first process gets SIGKILL, and with the first process of a PID
namespace the kernel ends all the others). A process forked from this one (Panel's
``--num-procs``) gets a launcher of its own.

**Capacity.** ``CAPACITY`` admits a child only while the live ones number fewer than
``max_boxes`` and their footprints (``SandboxLimits.footprint_mb``: address space + folder +
shared region, the most each may hold) add up to at most ``memory_mb`` — counted over every
process of this uid on the machine (a ledger file under /dev/shm, locked while it is read and
written, so that ``explorer serve --num-procs 8`` has one cap, not eight; entries of processes
that died are dropped). When it is full, the least recently used box of this process that has
been idle for ``idle_seconds`` is stopped (its owner's next call starts a fresh child, as after a
timeout); if none is, ``SandboxBusy`` says so. Defaults: 64 boxes and the machine's memory
(``EXPLORER_SANDBOX_MAX_BOXES``, ``EXPLORER_SANDBOX_MEMORY_MB``).
"""
from __future__ import annotations

import fcntl
import os
import queue
import tempfile
import threading
import time
import weakref
from concurrent.futures import Future
from pathlib import Path

from .errors import SandboxBusy

BOXES_ENV = "EXPLORER_SANDBOX_MAX_BOXES"
MEMORY_ENV = "EXPLORER_SANDBOX_MEMORY_MB"

_STATE: dict = {}
_STATE_LOCK = threading.Lock()


def _serve_spawns(jobs: queue.Queue) -> None:
    while True:
        fn, fut = jobs.get()
        if fut.set_running_or_notify_cancel():
            try:
                fut.set_result(fn())
            except BaseException as exc:  # noqa: BLE001 — handed to the caller
                fut.set_exception(exc)


def spawn(fn):
    """``fn()`` (which starts a child process) run in this process's launcher thread; its
    result, or its exception raised here."""
    with _STATE_LOCK:
        if _STATE.get("pid") != os.getpid():
            jobs: queue.Queue = queue.Queue()
            thread = threading.Thread(target=_serve_spawns, args=(jobs,), daemon=True,
                                      name="explorer-sandbox-launcher")
            thread.start()
            _STATE.update(pid=os.getpid(), jobs=jobs, thread=thread)
        jobs, thread = _STATE["jobs"], _STATE["thread"]
    if threading.current_thread() is thread:
        return fn()
    fut: Future = Future()
    jobs.put((fn, fut))
    return fut.result()


def launcher_thread() -> threading.Thread | None:
    """The thread that starts this process's boxes (None before the first)."""
    return _STATE.get("thread") if _STATE.get("pid") == os.getpid() else None


def _memory_total_mb() -> int:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemTotal:"):
                    return int(line.split()[1]) // 1024
    except (OSError, ValueError, IndexError):
        pass
    return 8192


def _env_int(name, default) -> int:
    try:
        value = int(os.environ.get(name, ""))
        return value if value > 0 else default
    except ValueError:
        return default


def ledger_path() -> Path:
    """This uid's ledger of live boxes (one per machine)."""
    base = Path("/dev/shm") if os.path.isdir("/dev/shm") else Path(tempfile.gettempdir())
    return base / f"explorer-sandbox-boxes-{os.geteuid()}"


def process_start(pid) -> str:
    """A process's start time (field 22 of /proc/PID/stat): a reused pid is another process."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[1].split()[19].decode()
    except (OSError, IndexError):
        return ""


class _Ledger:
    """Lines "pid start box footprint_mb" of live boxes, in a file only this uid may use."""

    def __init__(self, path: Path):
        self.path = path

    def update(self, change):
        """``change(entries) -> (entries, result)`` under the file's lock; ``result``."""
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
        try:
            if os.fstat(fd).st_uid != os.geteuid():
                raise OSError(f"{self.path} belongs to another user")
            fcntl.flock(fd, fcntl.LOCK_EX)
            text = os.pread(fd, 1 << 20, 0).decode("ascii", "replace")
            entries = [ln.split() for ln in text.splitlines() if len(ln.split()) == 4]
            entries = [e for e in entries if process_start(e[0]) == e[1]]  # drop the dead
            entries, result = change(entries)
            data = "".join(" ".join(e) + "\n" for e in entries).encode()
            os.ftruncate(fd, 0)
            os.pwrite(fd, data, 0)
            return result
        finally:
            os.close(fd)

    def entry(self, key, mb):
        """This process's entry (its pid now: a process forked from ours is another one)."""
        pid = os.getpid()
        return [str(pid), process_start(pid), str(key), str(int(mb))]


class Capacity:
    """The live children of this uid's boxes on this machine, bounded in number and memory."""

    def __init__(self, max_boxes: int | None = None, memory_mb: int | None = None,
                 idle_seconds: float = 60.0, ledger: Path | None = None):
        self.max_boxes = max_boxes or _env_int(BOXES_ENV, 64)
        self.memory_mb = memory_mb or _env_int(MEMORY_ENV, _memory_total_mb())
        self.idle_seconds = idle_seconds
        self.ledger = _Ledger(ledger or ledger_path())
        self._lock = threading.Lock()
        self._live = {}   # id(box) -> [weakref(box), footprint MB, last use (monotonic)]

    def used(self) -> tuple[int, int]:
        """(live boxes, their footprint in MB) on this machine (this uid)."""
        return self.ledger.update(lambda e: (e, (len(e), sum(int(x[3]) for x in e))))

    def admit(self, box, footprint_mb: int) -> None:
        """Count ``box``'s new child, making room by stopping idle boxes of this process;
        SandboxBusy if there is none to make."""
        key = id(box)
        mine = self.ledger.entry(key, footprint_mb)

        def take(entries):
            entries = [e for e in entries if e[:3] != mine[:3]]
            n, mb = len(entries), sum(int(e[3]) for e in entries)
            if n < self.max_boxes and mb + footprint_mb <= self.memory_mb:
                return entries + [mine], None
            return entries, (n, mb)

        for _ in range(self.max_boxes + 1):
            full = self.ledger.update(take)
            if full is None:
                with self._lock:
                    self._live[key] = [weakref.ref(box), footprint_mb, time.monotonic()]
                return
            with self._lock:
                idle = sorted((v[2], k, v[0]) for k, v in self._live.items()
                              if k != key and time.monotonic() - v[2] >= self.idle_seconds)
            if not idle or not self._stop_one([ref for _, _, ref in idle]):
                break
        n, mb = full
        raise SandboxBusy(
            f"the server runs as many sandboxes as it may ({n} of {self.max_boxes} boxes, "
            f"{mb} of {self.memory_mb} MB, each counted at its limit of {footprint_mb} MB): "
            f"try again in a minute ({BOXES_ENV}, {MEMORY_ENV} set the limits)")

    def _stop_one(self, refs) -> bool:
        for ref in refs:
            other = ref()
            if other is not None and other.evict():
                return True
        return False

    def touch(self, box) -> None:
        with self._lock:
            entry = self._live.get(id(box))
            if entry is not None:
                entry[2] = time.monotonic()

    def release(self, box) -> None:
        with self._lock:
            entry = self._live.get(id(box))
            if entry is None or entry[0]() is not box:
                return
            del self._live[id(box)]
        key = self.ledger.entry(id(box), 0)[:3]
        self.ledger.update(lambda e: ([x for x in e if x[:3] != key], None))


CAPACITY = Capacity()
