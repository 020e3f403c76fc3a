"""``Sandbox``: a warm child process that runs untrusted Python code and answers calls.

The parent (trusted: the grader, the web app) keeps the project; the child holds only the user's
module and a small harness (harness.py, stdlib + NumPy). Arguments and results cross as plain
values over pipes (wire.py: arrays, numbers, str, lists, tuples, dicts; never pickle).

Layers, from the operating system up (docs/grading.md has the threat model and the tests):

- a separate process in its own session and process group, started with ``python -I -S``: no
  project path, no site-packages, no environment variables of ours;
- when the parent is root: the child becomes a uid/gid of its own (one per box, from a reserved
  range, never shared by two live boxes), without supplementary groups; its folder is the only
  place it owns;
- resource limits (address space, CPU time per call and per child, file size, open files,
  RLIMIT_NPROC = 1: no fork, no thread), no core dumps, no_new_privs, killed with its parent;
- an audit hook in the child refusing the project's modules, files outside the allowed roots,
  writes outside the box's folder, processes, signals, sockets, ctypes;
- every read and write of the parent has a deadline (poll, non-blocking pipes; no reader thread
  that an escaped process could hold); results are size-checked before they are allocated;
- after a timeout, a crash or ``close()`` the process group is killed and the parent CHECKS the
  tree is gone: every process of the box's uid (root) or of its session and process group (not
  root) is killed until none is left, or ``SandboxError`` says which survived.

After a timeout or a crash the next ``call`` starts a fresh child (re-importing the module):
``restarts`` counts them.
"""
from __future__ import annotations

import fcntl
import json
import mmap
import os
import pwd
import secrets
import select
import shutil
import signal
import stat
import struct
import subprocess
import sys
import sysconfig
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from . import wire

_HERE = Path(__file__).resolve().parent
_PROGRAM = None  # wire.py + harness.py, read once


def _program() -> str:
    global _PROGRAM
    if _PROGRAM is None:
        # argv: request fd, reply fd, the import path of the start (JSON): set before wire.py's
        # ``import numpy``.
        prelude = "import sys, json\nsys.path[:] = json.loads(sys.argv[3])\n"
        _PROGRAM = (prelude + (_HERE / "wire.py").read_text() + "\n\n"
                    + (_HERE / "harness.py").read_text())
    return _PROGRAM


# ---------------------------------------------------------------------------------------------
class SandboxError(Exception):
    """Base class: something went wrong running code in the sandbox."""


class UserCodeError(SandboxError):
    """The user's code raised (importing the module or in a call).

    ``message``: "ZeroDivisionError: division by zero" (bounded); ``lineno``: the line in the
    user's file where it was raised (None if not in it); ``traceback_text``: the user's frames
    only; ``exc_type``: the exception's class name; ``phase``: "import" or "call" (or
    "missing": the function is not defined); ``exit_code``: for SystemExit, its code (str);
    ``bases``: the names of the exception's classes (MRO), e.g. to tell a MemoryError."""

    def __init__(self, message, lineno=None, traceback_text="", exc_type="Exception",
                 phase="call", exit_code=None, bases=()):
        super().__init__(message)
        self.message, self.lineno, self.traceback_text = message, lineno, traceback_text
        self.exc_type, self.phase, self.exit_code = exc_type, phase, exit_code
        self.bases = tuple(bases)

    def __str__(self):
        where = f" (line {self.lineno})" if self.lineno else ""
        return f"{self.message}{where}"


class SandboxTimeout(SandboxError):
    """The child did not answer within the deadline (it was killed). ``seconds``: the limit;
    ``phase``: "import" or "call"."""

    def __init__(self, seconds, phase="call"):
        what = "importing the code" if phase == "import" else "the call"
        super().__init__(f"{what} did not finish within {seconds:g} s (killed)")
        self.seconds, self.phase = seconds, phase


class SandboxUnavailable(SandboxError):
    """The box could not be built on this machine: an infrastructure failure, not the user's code
    (a folder the box cannot reach, a missing tool or interpreter, isolation that cannot be set up).
    ``reason``: what failed, for the operator. A grader never turns this into a score and the app
    never into a visitor's error; both say it and stop."""

    def __init__(self, reason):
        super().__init__(f"the sandbox cannot run on this machine: {reason}")
        self.reason = reason


class SandboxCrashed(SandboxError):
    """The child died or broke the protocol. ``description``: what happened (exit code,
    signal, CPU or memory limit, garbled reply); ``returncode``: as in subprocess."""

    def __init__(self, description, returncode=None, phase="call"):
        super().__init__(description)
        self.description, self.returncode, self.phase = description, returncode, phase


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SandboxLimits:
    """Limits of one sandbox. Wall-clock seconds unless noted."""

    memory_mb: int = 1024             # RLIMIT_AS of the child (NumPy itself needs ~150 MB)
    call_seconds: float = 10.0        # default deadline of one call (``call(timeout=...)``)
    import_seconds: float = 10.0      # starting the child and importing the user's module
    cpu_lifetime_seconds: int = 600   # CPU time of one child; retired and restarted before it
    file_bytes: int = 1 << 20         # RLIMIT_FSIZE: largest file the child may write
    open_files: int = 64              # RLIMIT_NOFILE
    processes: int = 1                # RLIMIT_NPROC (1: the child itself, nothing more)
    output_bytes: int = 64 << 10      # user output (print) kept; the rest is counted
    result_bytes: int = 64 << 20      # largest reply of one call
    request_bytes: int = 512 << 20    # largest request the parent sends
    shared_mb: int = 128              # shared region for large arrays (half each way; 0: pipes)


#: Modules the child may use (imported before the user's code runs; nothing else is offered).
PRELOAD = ("numpy", "numpy.linalg", "numpy.fft", "numpy.random", "numpy.polynomial",
           "numpy.lib.stride_tricks", "math", "cmath", "random", "statistics", "functools",
           "itertools", "collections", "collections.abc", "dataclasses", "typing", "enum", "re",
           "string", "operator", "fractions", "decimal", "time", "colorsys", "copy", "heapq",
           "bisect", "array", "struct", "types", "abc", "numbers", "contextlib", "warnings",
           "textwrap", "json", "datetime", "traceback", "linecache", "resource", "io", "os",
           "os.path", "sys", "errno", "stat", "glob", "fnmatch", "pathlib", "pprint",
           "hashlib", "base64", "binascii", "zlib", "inspect", "weakref")
#: Top-level module names the child may never import.
DENIED_MODULES = ("pipeline", "explorer", "tests", "ctypes", "_ctypes", "subprocess",
                  "_posixsubprocess", "multiprocessing", "_multiprocessing", "socket", "_socket",
                  "ssl", "_ssl", "pty", "fcntl", "mmap", "asyncio", "concurrent", "urllib",
                  "http", "ftplib", "smtplib", "webbrowser", "pdb", "code", "gc",
                  "faulthandler", "tracemalloc")

_UID_BASE = 1_900_000_000  # per-box uids: 1_900_000_000 + slot (no passwd entry needed)
_NOBODY = 65534            # the fallback where those cannot be used
_UID_SLOTS = 4096


def _project_roots() -> list[str]:
    """Directories of the project the child must never read (the checkout holding
    ``pipeline``/``explorer``, and the installed packages wherever they are)."""
    roots = {str(_HERE.parent.parent)}
    for name in ("pipeline", "explorer"):
        mod = sys.modules.get(name)
        for p in getattr(mod, "__path__", []) or []:
            roots.add(str(Path(p).resolve()))
    return sorted(roots)


def _python_layout():
    """(import paths for the child's start, stdlib paths kept after, read rules)."""
    import numpy

    paths = sysconfig.get_paths()
    stdlib = [os.path.realpath(paths["stdlib"]), os.path.realpath(paths["platstdlib"])]
    dynload = os.path.join(stdlib[0], "lib-dynload")
    zipped = os.path.join(os.path.dirname(stdlib[0]),
                          f"python{sys.version_info[0]}{sys.version_info[1]}.zip")
    stdlib_paths = [p for p in dict.fromkeys([zipped, stdlib[0], stdlib[1], dynload])]
    numpy_dir = os.path.realpath(os.path.dirname(numpy.__file__))
    numpy_parent = os.path.dirname(numpy_dir)
    site = {os.path.realpath(p) for p in (paths["purelib"], paths["platlib"], numpy_parent)}
    rules = [(p, True) for p in stdlib_paths]
    rules += [(p, False) for p in sorted(site)]
    rules += [(numpy_dir, True), (numpy_dir + ".libs", True), (numpy_parent + "/numpy.libs",
                                                                True)]
    rules += [(p, False) for p in _project_roots()]
    return stdlib_paths + [numpy_parent], stdlib_paths, rules


# ---------------------------------------------------------------------------------------------
def _lock_dir() -> Path | None:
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


class _UidLease:
    """A uid (and gid) no other live box uses, held with a lock file while the box lives."""

    def __init__(self):
        self.uid = self.fd = None
        d = _lock_dir()
        if d is None:
            raise SandboxError("no private folder for the sandbox's uid locks (/run, "
                               "/var/lock or the temp folder, owned by root)")
        start = (os.getpid() * 7919) % _UID_SLOTS
        for k in range(_UID_SLOTS):
            uid = _UID_BASE + (start + k) % _UID_SLOTS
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
            if _kill_uid(uid, time.monotonic() + 5.0):  # leftovers of a crashed parent
                self.uid, self.fd = uid, fd
                return
            os.close(fd)
        raise SandboxError("no free sandbox uid")

    def release(self):
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


# ---------------------------------------------------------------------------------------------
def _proc_status(pid: str):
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


def _live(match) -> list[int]:
    """Pids of live (non-zombie) processes for which ``match(uid, sid, pgid, ppid)``."""
    out = []
    try:
        names = os.listdir("/proc")
    except OSError:
        return out
    for name in names:
        if not name.isdigit():
            continue
        st = _proc_status(name)
        if st and st[1] not in ("Z", "X") and match(st[0], st[2], st[3], st[4]):
            out.append(int(name))
    return out


def _kill_until_gone(match, deadline) -> list[int]:
    """SIGKILL every process ``match`` selects until none is left; [] or the survivors."""
    while True:
        pids = _live(match)
        if not pids:
            return []
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        if time.monotonic() > deadline:
            return _live(match)
        time.sleep(0.005)


def _kill_uid(uid, deadline) -> bool:
    return not _kill_until_gone(lambda u, sid, pgid, ppid: u == uid, deadline)


def orphans(kill: bool = False) -> dict:
    """{uid: [pids]} of live processes of sandbox uids that no live box holds (root only); with
    ``kill``, they are killed (checked gone)."""
    if os.geteuid() != 0:
        return {}
    d = _lock_dir()
    uids = {}
    for name in os.listdir("/proc") if os.path.isdir("/proc") else []:
        if name.isdigit():
            st = _proc_status(name)
            if st and _UID_BASE <= st[0] < _UID_BASE + _UID_SLOTS and st[1] not in ("Z", "X"):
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
                _kill_uid(uid, time.monotonic() + 5.0)
        finally:
            if fd is not None:
                os.close(fd)
    return found


def reap_orphans() -> int:
    """Kill every process of a sandbox uid that no live box holds (root only; a batch grader
    calls this once its grader processes have ended). Returns how many were killed."""
    return sum(len(p) for p in orphans(kill=True).values())


# ---------------------------------------------------------------------------------------------
class _Child:
    """One running child: its process and the parent's ends of the three pipes."""

    def __init__(self, box: "Sandbox"):
        self.box = box
        self.proc = None
        self.fds = []
        req_r, req_w = os.pipe()
        resp_r, resp_w = os.pipe()
        out_r, out_w = os.pipe()
        log_r, log_w = os.pipe()
        box._config["log_fd"] = log_w
        shm_fd, self.map = None, None
        size = int(box.limits.shared_mb) << 20
        if size and hasattr(os, "memfd_create"):
            shm_fd = os.memfd_create("explorer-sandbox", os.MFD_CLOEXEC)
            os.ftruncate(shm_fd, size)
            self.map = mmap.mmap(shm_fd, size)
            half = size // 2
            self.regions = ((memoryview(self.map), 0, half),
                            (memoryview(self.map), half, size))
        box._config["shm_fd"], box._config["shm_size"] = shm_fd, size if shm_fd else 0
        for fd in (req_w, resp_r):
            try:
                fcntl.fcntl(fd, 1031, 1 << 20)  # F_SETPIPE_SZ: 1 MB pipes, fewer round trips
            except OSError:
                pass
        env = {"PATH": "/usr/bin:/bin", "LANG": "C.UTF-8", "OPENBLAS_NUM_THREADS": "1",
               "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "HOME": box.workdir,
               "TMPDIR": box.workdir}
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-I", "-S", "-B", "-c", _program(), str(req_r), str(resp_w),
                 json.dumps(box._config["import_paths"])],
                stdin=subprocess.DEVNULL, stdout=out_w, stderr=out_w,
                pass_fds=(req_r, resp_w, log_w) + ((shm_fd,) if shm_fd is not None else ()),
                cwd=box.workdir, env=env, start_new_session=True)
        finally:
            for fd in (req_r, resp_w, out_w, log_w) + ((shm_fd,) if shm_fd is not None
                                                       else ()):
                os.close(fd)
        self.req, self.resp, self.out, self.log = req_w, resp_r, out_r, log_r
        self.log_open = True
        self.fds = [req_w, resp_r, out_r, log_r]
        for fd in self.fds:
            os.set_blocking(fd, False)
        self.pid = self.proc.pid

    def cpu_seconds(self) -> float:
        try:
            with open(f"/proc/{self.pid}/stat", "rb") as f:
                rest = f.read().rsplit(b")", 1)[1].split()
            return (int(rest[11]) + int(rest[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, ValueError, IndexError):
            return 0.0

    def close_fds(self):
        for fd in self.fds:
            try:
                os.close(fd)
            except OSError:
                pass
        self.fds = []
        if self.map is not None:
            self.regions = None
            try:
                self.map.close()
            except BufferError:  # a view is still alive somewhere: the GC unmaps it later
                pass
            self.map = None


class Sandbox:
    """Run ``source`` (the text of a Python module) in a hardened child and call its functions.

        with Sandbox(text, filename="shader.py", limits=SandboxLimits(memory_mb=512)) as box:
            if box.defines("fragment"):
                rgb = box.call("fragment", (s,), timeout=2.0)

    Construction starts the child and imports the module: ``UserCodeError`` (with the line
    number) if the import raises, ``SandboxTimeout``/``SandboxCrashed`` if it hangs or dies
    (the exception then carries ``refusals``, ``refusal_count``, ``log_closed`` and
    ``survivors`` of that attempt).
    ``call(name, args, kwargs, timeout=)`` sends the arguments (wire.py values; dicts arrive as
    attribute-access namespaces), returns the result (the same kinds; namespaces come back as
    dicts) or raises ``UserCodeError`` (the function raised; the child lives on),
    ``SandboxTimeout`` or ``SandboxCrashed`` (the child was killed; the next call starts a new
    one). ``output`` is what the user's code printed (bounded), ``close()`` ends everything and
    checks no process of the box is left.

    ``read_paths``: extra files/folders the child may read. ``deny_paths``: extra ones it may
    never read (the project's checkout and packages are always denied).
    """

    def __init__(self, source: str, filename: str = "user.py", limits: SandboxLimits | None = None,
                 *, module_name: str | None = None, read_paths=(), deny_paths=(),
                 _guard: bool = True):
        if not isinstance(source, str):
            raise TypeError("source must be the module's text (str)")
        self.source = source
        self.filename = os.path.basename(str(filename)) or "user.py"
        self.module_name = module_name or (Path(self.filename).stem.replace("-", "_")
                                           or "user")
        self.limits = limits or SandboxLimits()
        self.names: tuple = ()
        self.restarts = 0
        self.calls = 0
        self.survivors: list = []
        self._out = bytearray()
        self._dropped = 0
        self.refusals: list = []      # (call number, text) of every refused operation (bounded)
        self.refusal_count = 0
        self.log_closed = False       # the user code closed or replaced the refusal log
        self.forged_replies = 0       # replies that did not carry their request's id
        self._log_tail = b""
        self._child: _Child | None = None
        self._closed = False
        self._guard = _guard
        self._lock = threading.RLock()  # one call at a time; close() waits for it
        self.lease = _UidLease() if os.geteuid() == 0 else None
        self.uid = self.lease.uid if self.lease else None
        self.shared_uid = False  # True once fallen back to "nobody" (see _start)
        self.workdir = tempfile.mkdtemp(prefix="explorer-sandbox-")
        try:
            if self.uid is not None:
                try:
                    os.chown(self.workdir, self.uid, self.uid)
                except (OSError, OverflowError):  # an unmapped uid (user namespace)
                    self.uid, self.shared_uid = _NOBODY, True
                    os.chown(self.workdir, _NOBODY, _NOBODY)
            os.chmod(self.workdir, 0o700)
            import_paths, stdlib_paths, rules = _python_layout()
            rules += [(os.path.realpath(p), True) for p in read_paths]
            rules += [(os.path.realpath(p), False) for p in deny_paths]
            self._config = {
                "import_paths": import_paths, "stdlib_paths": stdlib_paths,
                "read_rules": rules if _guard else [("/", True)],
                "denied_modules": list(DENIED_MODULES) if _guard else [],
                "preload": list(PRELOAD), "workdir": self.workdir, "uid": self.uid,
                "gid": self.uid, "parent_pid": os.getpid(),
                # Linux sends the parent-death signal when the THREAD that started the child
                # ends: only the main thread's children get it. Any child also ends at EOF of
                # its request pipe (the parent is gone) or at its per-call CPU limit.
                "death_signal": threading.current_thread() is threading.main_thread(),
                "limits": {"memory_bytes": int(self.limits.memory_mb) << 20,
                           "cpu_lifetime_seconds": int(self.limits.cpu_lifetime_seconds),
                           "file_bytes": int(self.limits.file_bytes),
                           "open_files": int(self.limits.open_files),
                           "processes": int(self.limits.processes),
                           "result_bytes": int(self.limits.result_bytes)},
                "guard": _guard}
            self._start()
        except BaseException as exc:
            try:
                self.close()
            except SandboxError:
                pass
            # What the import tried is still evidence: the error carries the refusal log.
            exc.refusals, exc.refusal_count = list(self.refusals), self.refusal_count
            exc.log_closed, exc.survivors = self.log_closed, list(self.survivors)
            exc.forged_replies = self.forged_replies
            raise

    # -- public ---------------------------------------------------------------------------
    def defines(self, name: str) -> bool:
        """Does the module define a callable ``name`` (at its top level)?"""
        return name in self.names

    @property
    def output(self) -> str:
        """What the user's code printed (stdout and stderr, the first ``output_bytes``)."""
        return self._out.decode("utf-8", "replace")

    @property
    def output_dropped(self) -> int:
        """Bytes of output beyond ``output_bytes``, counted and not kept."""
        return self._dropped

    @property
    def alive(self) -> bool:
        return self._child is not None

    def call(self, name: str, args=(), kwargs=None, *, timeout: float | None = None):
        """``module.name(*args, **kwargs)`` in the child, within ``timeout`` seconds (default
        ``limits.call_seconds``). Restarts the child first if the last call killed it (the
        restart has its own deadline, ``limits.import_seconds``). Thread-safe: calls from
        several threads are served one after the other."""
        with self._lock:
            return self._call(name, args, kwargs, timeout)

    def _call(self, name, args, kwargs, timeout):
        if self._closed:
            raise SandboxError("the sandbox is closed")
        if not isinstance(args, (list, tuple)):
            raise TypeError("args must be a list or tuple of positional arguments")
        timeout = self.limits.call_seconds if timeout is None else float(timeout)
        t0 = time.monotonic()
        if self._child is None:  # the restart counts against this call's deadline too
            self.restarts += 1
            self._start(min(self.limits.import_seconds, timeout))
            timeout -= time.monotonic() - t0
            if timeout <= 0:
                self._stop()
                raise SandboxTimeout(self.limits.import_seconds, "import")
        try:
            token = secrets.token_hex(8)
            payload = wire.encode({"call": str(name), "cpu_seconds": timeout + 1.0,
                                   "id": token},
                                  [list(args), dict(kwargs or {})],
                                  max_bytes=self.limits.request_bytes,
                                  shm=self._child.regions[0] if self._child.map else None)
        except wire.WireError as exc:
            raise SandboxError(f"the arguments of {name!r} cannot be sent: {exc}") from None
        self.calls += 1
        header, value = self._exchange(payload, timeout, "call", token)
        child = self._child
        if child is not None and child.cpu_seconds() > 0.5 * self.limits.cpu_lifetime_seconds:
            self._stop()  # retire it before the lifetime CPU limit kills it mid-call
        if header.get("ok"):
            return value
        raise self._user_error(header)

    def close(self) -> None:
        """Kill the child's whole tree (checked), remove its folder, release its uid."""
        with self._lock:
            self._close()

    def _close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._stop()
        finally:
            if self.uid is not None and not self.shared_uid and not self.survivors:
                self.survivors = _kill_until_gone(
                    lambda u, sid, pgid, ppid, uid=self.uid: u == uid, time.monotonic() + 5.0)
            shutil.rmtree(getattr(self, "workdir", ""), ignore_errors=True)
            if self.lease is not None:
                self.lease.release()
        if self.survivors:
            raise SandboxError(f"processes of the sandbox survived SIGKILL: {self.survivors}")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass

    # -- the child ------------------------------------------------------------------------
    def _start(self, seconds: float | None = None) -> None:
        seconds = self.limits.import_seconds if seconds is None else seconds
        try:
            self._start_once(seconds)
        except SandboxCrashed as exc:
            if exc.returncode != 72 or self.uid is None or self.shared_uid:
                raise
            # The per-box uid is not usable here (e.g. a user namespace maps only a few uids):
            # fall back to "nobody", shared with other boxes — then the tree check goes by
            # session and process group, not by uid. Never run user code as root.
            self.uid, self.shared_uid = _NOBODY, True
            self._config["uid"] = self._config["gid"] = _NOBODY
            os.chown(self.workdir, _NOBODY, _NOBODY)
            self._start_once(seconds)

    def _start_once(self, seconds: float) -> None:
        self._child = _Child(self)
        token = secrets.token_hex(8)
        job = {"config": self._config, "source": self.source, "filename": self.filename,
               "module": self.module_name, "id": token}
        header, value = self._exchange(wire.encode(job, None), seconds, "import", token)
        if not header.get("ok"):
            self._stop()
            raise self._user_error(header)
        self.names = tuple(v for v in (value or []) if isinstance(v, str))

    def _user_error(self, header) -> UserCodeError:
        e = header.get("error") if isinstance(header.get("error"), dict) else {}

        def s(key, n):
            v = e.get(key)
            return str(v)[:n] if v is not None else None

        lineno = e.get("lineno")
        return UserCodeError(s("message", 4000) or "error", lineno if isinstance(lineno, int)
                             else None, s("traceback", 6000) or "", s("type", 200) or "",
                             str(header.get("what", "call"))[:20], s("exit_code", 200),
                             [str(b)[:100] for b in (e.get("base") or [])[:12]]
                             if isinstance(e.get("base"), list) else ())

    def _stop(self) -> None:
        """Kill the child and everything it started; check they are gone."""
        child, self._child = self._child, None
        if child is None or child.proc is None:
            return
        pid = child.pid
        try:
            os.killpg(pid, signal.SIGKILL)
        except OSError:
            pass
        try:
            child.proc.kill()
        except OSError:
            pass
        try:
            child.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass
        self._drain_output(child)
        child.log_open and self._read_log(child)
        child.close_fds()
        deadline = time.monotonic() + 5.0
        if self.uid is not None and not self.shared_uid:
            left = _kill_until_gone(lambda u, sid, pgid, ppid, uid=self.uid: u == uid,
                                    deadline)
        else:
            left = _kill_until_gone(
                lambda u, sid, pgid, ppid, pid=pid: sid == pid or pgid == pid or ppid == pid,
                deadline)
        self.survivors = left

    def _drain_output(self, child) -> None:
        while True:
            try:
                chunk = os.read(child.out, 1 << 16)
            except (BlockingIOError, OSError):
                return
            if not chunk:
                return
            self._keep(chunk)

    def _read_log(self, child) -> None:
        while child.log_open:
            try:
                chunk = os.read(child.log, 1 << 16)
            except BlockingIOError:
                return
            except OSError:
                chunk = b""
            if not chunk:
                child.log_open = False
                try:  # EOF while the child lives on: the user code closed the log
                    child.proc.wait(timeout=0.5)
                except subprocess.TimeoutExpired:
                    self.log_closed = True
                return
            lines = (self._log_tail + chunk).split(b"\n")
            self._log_tail = lines.pop()[-400:]
            for line in lines:
                self.refusal_count += 1
                if len(self.refusals) < 200:
                    self.refusals.append((self.calls, line[:300].decode("utf-8", "replace")))

    def _keep(self, chunk: bytes) -> None:
        room = self.limits.output_bytes - len(self._out)
        if room > 0:
            self._out += chunk[:room]
        self._dropped += max(0, len(chunk) - max(room, 0))

    def _describe_exit(self, child, phase) -> SandboxCrashed:
        try:
            code = child.proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            code = None
        if code is None:
            return SandboxCrashed("the process broke off its reply", None, phase)
        if code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            extra = {"SIGXCPU": " (the CPU-time limit)", "SIGKILL": " (killed)",
                     "SIGSEGV": " (a segmentation fault: out of memory?)",
                     "SIGXFSZ": " (the file-size limit)", "SIGABRT": " (aborted)"}
            return SandboxCrashed(f"the process was killed by {name}{extra.get(name, '')}",
                                  code, phase)
        if code in (70, 71, 72):
            return SandboxCrashed("the sandbox could not drop its privileges", code, phase)
        return SandboxCrashed(f"the process exited with code {code} (os._exit, or the "
                              f"interpreter was ended from inside the code)", code, phase)

    def _exchange(self, payload: bytes, timeout: float, phase: str, token: str):
        """Send ``payload``, return the decoded reply, all within ``timeout`` seconds. The
        reply must carry ``token`` (a random id of this request): a frame the user code wrote
        on the reply pipe itself cannot answer a request it has not seen."""
        child = self._child
        deadline = time.monotonic() + timeout
        view = memoryview(payload)
        head = bytearray()
        body = None
        got = 0
        limit = (self.limits.result_bytes if phase == "call" else 1 << 20) + (1 << 16)
        poller = select.poll()
        poller.register(child.resp, select.POLLIN)
        poller.register(child.out, select.POLLIN)
        if child.log_open:
            poller.register(child.log, select.POLLIN)
        if view:
            poller.register(child.req, select.POLLOUT)
        problem = None
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                self._stop()
                raise SandboxTimeout(timeout, phase)
            try:
                events = poller.poll(max(1, int(left * 1000)))
            except InterruptedError:
                continue
            for fd, ev in events:
                if fd == child.req:
                    try:
                        k = os.write(fd, view[:1 << 20])
                        view = view[k:]
                    except BlockingIOError:
                        continue
                    except OSError:  # the child closed its end: it died
                        poller.unregister(fd)
                        continue
                    if not view:
                        poller.unregister(fd)
                elif fd == child.log:
                    self._read_log(child)
                    if not child.log_open:
                        poller.unregister(fd)
                elif fd == child.out:
                    try:
                        chunk = os.read(fd, 1 << 16)
                    except BlockingIOError:
                        continue
                    if chunk:
                        self._keep(chunk)
                    else:
                        poller.unregister(fd)
                else:
                    try:
                        if body is None:
                            chunk = os.read(fd, 8 - len(head))
                            if chunk:
                                head += chunk
                                if len(head) == 8:
                                    (n,) = struct.unpack("<Q", head)
                                    if n > limit:
                                        problem = (f"the reply is larger than the limit of "
                                                   f"{limit >> 20} MB")
                                        break
                                    body = bytearray(n)
                        else:
                            chunk = os.readv(fd, [memoryview(body)[got:]]) if got < len(
                                body) else 0
                            if chunk:
                                got += chunk
                        if chunk == b"" or chunk == 0 and got < len(body or b""):
                            problem = "eof"
                            break
                    except BlockingIOError:
                        continue
                    except OSError as exc:
                        problem = f"reading the reply failed: {exc}"
                        break
                    if body is not None and got == len(body):
                        self._read_log(child)  # lines written before the reply
                        self._drain_output(child)
                        try:
                            header, value = wire.decode(body, shm=child.regions[1] if child.map
                                                        else None)
                        except wire.WireError as exc:
                            problem = f"the reply is garbled: {exc}"
                            break
                        if header.get("id") != token:
                            self.forged_replies += 1
                            problem = ("a reply that does not answer this request (written "
                                       "by the user code itself?)")
                            break
                        return header, value
            if problem:
                break
        if problem == "eof":
            crash = self._describe_exit(child, phase)
        else:
            crash = SandboxCrashed(problem, None, phase)
        self._stop()
        raise crash
