"""``Sandbox``: a warm child process that runs untrusted Python code and answers calls.

The parent (trusted: the grader, the web app) keeps the project; the child holds only the user's
module and a small harness (harness.py, stdlib + NumPy). Arguments and results cross as plain
values over pipes (wire.py: arrays, numbers, str, lists, tuples, dicts; never pickle).

The walls, from the operating system up (docs/grading.md has the threat model and the tests):

- bubblewrap's namespaces (PID, network, mount, IPC, UTS, cgroup; a user namespace when not
  root), a read-only file system of only the interpreter, its standard library and NumPy, a
  tmpfs folder of its own, and a system-call filter (``walls.py``, ``syscalls.py``); where the
  machine cannot have them, the box says so (``walls.current()``) and runs on the layers below;
- ``python -I -S``: no project path, no site-packages, no environment variables of ours;
- when the parent is root: a uid/gid of its own (one per box, from a reserved range, never shared
  by two live boxes), without supplementary groups or capabilities;
- resource limits (address space, CPU time per call and per child, file size, open files,
  RLIMIT_NPROC = 1), no core dumps, no_new_privs, tied to the parent's life whatever thread
  started it (``launcher.py``), at most so many boxes and so much memory in all (``CAPACITY``);
- an audit hook in the child, for the friendly message and the refusal log (the integrity
  signal): the project's modules, files outside the allowed roots, writes outside its folder,
  processes, signals, sockets, ctypes, stack frames;
- every read and write of the parent has a deadline, and every reply is bounded before it is
  parsed (``exchange.py``, ``wire.py``);
- after a timeout, a crash or ``close()`` the box is killed and the parent CHECKS it is gone.

Starting a child is a handshake: the child reports "ready" once its walls stand and before the
user's module is imported. Anything that fails before that is the machine's problem:
``SandboxUnavailable`` with a reason for the operator, never an error of the user's code. After
a timeout or a crash the next ``call`` starts a fresh child (re-importing the module):
``restarts`` counts them; the box's folder starts empty each time.
"""
from __future__ import annotations

import os
import secrets
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from pathlib import Path

from . import launcher, procs, walls, wire
from .child import Child, unreachable, wait_gone
from .config import DENIED_MODULES, PRELOAD, SandboxLimits, python_layout
from .errors import (SandboxCrashed, SandboxError, SandboxTimeout, SandboxUnavailable,
                     UserCodeError)
from .exchange import Exchange

#: Exit codes of the harness (see harness.py).
_EXIT_UID_UNUSABLE, _EXIT_SETUP, _EXIT_LOG_TAMPERED = 72, 73, 75


class Sandbox:
    """Run ``source`` (the text of a Python module) in a hardened child and call its functions.

        with Sandbox(text, filename="shader.py", limits=SandboxLimits(memory_mb=512)) as box:
            if box.defines("fragment"):
                rgb = box.call("fragment", (s,), timeout=2.0)

    Construction starts the child and imports the module: ``UserCodeError`` (with the line
    number) if the import raises, ``SandboxTimeout``/``SandboxCrashed`` if it hangs or dies
    (the exception then carries ``refusals``, ``refusal_count``, ``log_closed`` and
    ``survivors`` of that attempt), ``SandboxUnavailable`` if the box cannot be built here,
    ``SandboxBusy`` if this process runs as many boxes as it may.
    ``call(name, args, kwargs, timeout=)`` sends the arguments (wire.py values; dicts arrive as
    attribute-access namespaces; arrays are the child's own copies), returns the result (the
    same kinds; namespaces come back as dicts) or raises ``UserCodeError`` (the function
    raised; the child lives on), ``SandboxTimeout`` or ``SandboxCrashed`` (the child was
    killed; the next call starts a new one). ``output`` is what the user's code printed
    (bounded); ``walls`` what this box's child stood in (observed from outside); ``close()``
    ends everything and checks no process of the box is left.

    ``read_paths``: extra files/folders the child may read (the audit hook's rules; under
    namespaces they must also be visible in the box). ``deny_paths``: extra ones it may never
    read (the project's checkout and packages are always denied).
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
        self.restarts = self.calls = 0
        self.survivors: list = []
        self._out, self._dropped = bytearray(), 0
        self.refusals: list = []      # (call number, text) of every refused operation (bounded)
        self.refusal_count = 0
        self.log_closed = False       # the user code closed, replaced or silenced the log
        self.forged_replies = 0       # replies that did not carry their request's id
        self.walls: dict = {}         # what the last child stood in (Child.settle)
        self.demoted = False          # a call used more CPU than demote_after: nice 19 from now on
        self._log_tail = b""
        self._child: Child | None = None
        self._closed = False
        self._lock = threading.RLock()  # one call at a time; close() waits for it
        self.lease = self.host_workdir = None
        self.uid, self.shared_uid = None, False
        try:
            self.plan = walls.current()
            if self.plan.mode == "namespaces" and not self.plan.namespaces:
                raise SandboxUnavailable(f"EXPLORER_SANDBOX=namespaces, but {self.plan.reason}")
            self.lease = procs.UidLease() if os.geteuid() == 0 else None
            self.uid = self.lease.uid if self.lease else None
            self._make_folder()
            self.config = self._config(read_paths, deny_paths, _guard)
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

    def _make_folder(self):
        """The box's own folder: a tmpfs inside its namespaces, else a 0700 folder of its uid."""
        if self.plan.namespaces:
            self.workdir = walls.BOX_FOLDER
            return
        self.host_workdir = self.workdir = tempfile.mkdtemp(prefix="explorer-sandbox-")
        if self.uid is not None:
            problem = unreachable(self.workdir)
            if problem:
                raise SandboxUnavailable(f"its folder {self.workdir} is out of its reach: "
                                         f"{problem} (set TMPDIR to a folder others may enter)")
            try:
                os.chown(self.workdir, self.uid, self.uid)
            except (OSError, OverflowError):  # an unmapped uid (user namespace)
                self.uid, self.shared_uid = procs.NOBODY, True
                os.chown(self.workdir, procs.NOBODY, procs.NOBODY)
        os.chmod(self.workdir, 0o700)

    def _config(self, read_paths, deny_paths, guard) -> dict:
        layout = python_layout()
        program = b""
        if self.plan.seccomp and not self.plan.namespaces:
            from .syscalls import bpf
            program = bpf(self.limits.processes)
        return {
            "import_paths": layout.import_paths, "stdlib_paths": layout.stdlib_paths,
            "read_rules": layout.read_rules(read_paths, deny_paths) if guard else [("/", True)],
            "denied_modules": list(DENIED_MODULES) if guard else [],
            "preload": list(PRELOAD), "workdir": self.workdir, "uid": self.uid,
            "gid": self.uid, "parent_pid": os.getpid(),
            # bwrap --die-with-parent ties a box in namespaces to the launcher thread, which
            # lives as long as this process; without bwrap the child arms it itself.
            "death_signal": not self.plan.namespaces, "seccomp_bpf": program.hex(),
            "limits": {"memory_bytes": int(self.limits.memory_mb) << 20,
                       "cpu_lifetime_seconds": int(self.limits.cpu_lifetime_seconds),
                       "file_bytes": int(self.limits.file_bytes),
                       "open_files": int(self.limits.open_files),
                       "processes": int(self.limits.processes),
                       "result_bytes": int(self.limits.result_bytes)},
            "guard": guard}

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
                self.stop()
                raise SandboxTimeout(self.limits.import_seconds, "import")
        launcher.CAPACITY.touch(self)
        child = self._child
        # a slot of the shared region the child holds no arrays of (else: through the pipe)
        slot = next((i for i in range(2) if child.map and not child.pinned >> i & 1), None)
        try:
            body = wire.encode({"call": str(name), "cpu_seconds": timeout + 1.0}, [
                list(args), dict(kwargs or {})], max_bytes=self.limits.request_bytes,
                shm=child.slots[slot] if slot is not None else None)
        except wire.WireError as exc:
            raise SandboxError(f"the arguments of {name!r} cannot be sent: {exc}") from None
        self.calls += 1
        header, value = self._exchange(body, timeout, "call", 0 if slot is None else slot + 1)
        child = self._child
        if child is not None and not self.plan.namespaces:
            self._check_folder()
        if child is not None:
            child.cpu_before = child.cpu_seconds()  # (idle until the next call)
            if child.cpu_before > 0.5 * self.limits.cpu_lifetime_seconds:
                self.stop()  # retire it before the lifetime CPU limit kills it mid-call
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
            self.stop()
        finally:
            if self.uid is not None and not self.shared_uid and not self.survivors:
                self.survivors = procs.kill_until_gone(
                    lambda u, sid, pgid, ppid, uid=self.uid: u == uid, time.monotonic() + 5.0)
            if self.host_workdir:
                shutil.rmtree(self.host_workdir, ignore_errors=True)
            if self.lease is not None:
                self.lease.release()
        if self.survivors:
            raise SandboxError(f"processes of the sandbox survived SIGKILL: {self.survivors}")

    def evict(self) -> bool:
        """Stop the child if no call is running (``CAPACITY`` makes room); True if it did."""
        if not self._lock.acquire(blocking=False):
            return False
        try:
            self.stop()
            return True
        finally:
            self._lock.release()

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
        except _UidUnusable:
            # The per-box uid is not usable here (e.g. a user namespace maps only a few uids):
            # fall back to "nobody", shared with other boxes — then the tree check goes by
            # process group and children, not by uid. Never run user code as root.
            self.uid, self.shared_uid = procs.NOBODY, True
            self.config["uid"] = self.config["gid"] = procs.NOBODY
            if self.host_workdir:
                os.chown(self.host_workdir, procs.NOBODY, procs.NOBODY)
            self._start_once(seconds)

    def _start_once(self, seconds: float) -> None:
        t0 = time.monotonic()
        if self.host_workdir:  # a new child finds its folder empty
            for p in Path(self.host_workdir).iterdir():
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    p.unlink(missing_ok=True)
        launcher.CAPACITY.admit(self, self.limits.footprint_mb())
        try:
            self._child = Child(self, self.plan)
        except OSError as exc:
            launcher.CAPACITY.release(self)
            raise SandboxUnavailable(f"the box's process could not be started: {exc}") from None
        self._handshake(seconds)
        left = seconds - (time.monotonic() - t0)
        if left <= 0:
            self.stop()
            raise SandboxTimeout(seconds, "import")
        body = wire.encode({"import": True, "source": self.source, "filename": self.filename,
                            "module": self.module_name})
        header, value = self._exchange(body, left, "import")
        if not header.get("ok"):
            self.stop()
            err = self._user_error(header)
            err.output, err.output_dropped = self.output, self.output_dropped
            raise err
        self._child.cpu_before = self._child.cpu_seconds()
        self.names = tuple(v for v in (value or []) if isinstance(v, str))

    def _handshake(self, seconds: float) -> None:
        """Send the job and wait for "ready": any failure up to here is SandboxUnavailable."""
        child = self._child
        try:
            header, _ = self._exchange(wire.encode({"config": self.config}), seconds, "start")
        except SandboxTimeout:
            raise SandboxUnavailable(f"the box did not get ready within {seconds:g} s (starting "
                                     f"Python and NumPy in it){self._tail()}") from None
        except SandboxCrashed as exc:
            if exc.returncode == _EXIT_UID_UNUSABLE and self.uid is not None \
                    and not self.shared_uid:
                raise _UidUnusable() from None
            raise SandboxUnavailable(f"the box stopped before it was ready ({exc.description})"
                                     f"{self._tail()}") from None
        if header.get("what") != "ready":
            self.stop()
            raise SandboxUnavailable("the box answered its start with something else")
        self.walls = dict(child.settle(), level=self.plan.level)
        child.cpu_before = child.cpu_seconds()
        if self.plan.namespaces and not (self.walls["namespaces"] and (
                self.walls["seccomp"] or not self.plan.seccomp)):
            self.stop()
            raise SandboxUnavailable(f"the box's walls are not what bubblewrap was asked for: "
                                     f"{self.walls}")
        self._out.clear()  # what the machine printed while starting is not the user's output

    def _tail(self) -> str:
        text = " ".join(self.output.split())[-600:]
        return f": {text}" if text else ""

    def _exchange(self, body: bytes, timeout: float, phase: str, flags: int = 0):
        ident = secrets.token_bytes(8)
        limit = (self.limits.result_bytes if phase == "call" else 1 << 20) + (1 << 16)
        before = self.refusal_count
        header, value = Exchange(self, self._child, wire.message(body, ident, flags), ident,
                                 timeout, phase, limit).run()
        error = header.get("error") if isinstance(header.get("error"), dict) else {}
        if error.get("type") == "SandboxRefused" and self.refusal_count == before:
            self.log_closed = True  # refused, and the log heard nothing: it was silenced
        return header, value

    def _check_folder(self) -> None:
        """Without namespaces the folder is on the host's disk: the parent caps it."""
        count, size = 0, 0
        for root, dirs, files in os.walk(self.host_workdir):
            for f in files:
                count += 1
                try:
                    size += os.lstat(os.path.join(root, f)).st_size
                except OSError:
                    pass
            count += len(dirs)
            if count > 256:
                break
        if count > 256 or size > int(self.limits.folder_mb) << 20:
            self.stop()
            raise SandboxCrashed(f"the box's folder holds more than its limit ({count} files, "
                                 f"{size >> 10} KB; at most 256 files and "
                                 f"{self.limits.folder_mb} MB)")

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

    def stop(self) -> None:
        """Kill the child and everything it started; check they are gone."""
        child, self._child = self._child, None
        if child is None or child.proc is None:
            return
        launcher.CAPACITY.release(self)
        child.kill()
        self.drain_output(child)
        child.log_open and self.read_log(child)
        child.close_fds()
        deadline = time.monotonic() + 5.0
        left = [] if child.top is None or wait_gone(child.top) else [child.top]
        uid = self.uid if self.uid is not None and not self.shared_uid else None
        self.survivors = left + child.survivors(uid, deadline)

    def drain_output(self, child) -> None:
        while True:
            try:
                chunk = os.read(child.out, 1 << 16)
            except (BlockingIOError, OSError):
                return
            if not chunk:
                return
            self.keep_output(chunk)

    def read_log(self, child) -> None:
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

    def keep_output(self, chunk: bytes) -> None:
        room = self.limits.output_bytes - len(self._out)
        if room > 0:
            self._out += chunk[:room]
        self._dropped += max(0, len(chunk) - max(room, 0))

    def describe_exit(self, child, phase) -> SandboxCrashed:
        """What the child's death says (bubblewrap passes a signal on as 128 + its number)."""
        try:
            code = child.proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            code = None
        if code is None:
            return SandboxCrashed("the process broke off its reply", None, phase)
        if child.in_namespaces and 128 < code <= 128 + 64:
            code = -(code - 128)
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
        if code == _EXIT_LOG_TAMPERED and phase != "start":
            self.log_closed = True
            return SandboxCrashed("the code closed or replaced the sandbox's refusal log "
                                  "(tampering): the process was stopped", code, phase)
        if code in (70, 71, _EXIT_UID_UNUSABLE, _EXIT_SETUP) and phase == "start":
            return SandboxCrashed(f"the sandbox could not set up its walls (exit {code})", code,
                                  phase)
        return SandboxCrashed(f"the process exited with code {code} (os._exit, or the "
                              f"interpreter was ended from inside the code)", code, phase)


class _UidUnusable(Exception):
    """The child could not become the box's uid (exit 72): try "nobody"."""
