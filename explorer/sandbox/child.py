"""One running child of a box: its process (inside bubblewrap or not) and the parent's ends of
its pipes.

Pipes: requests (parent -> child), replies (child -> parent), output (the child's stdout and
stderr, and bubblewrap's own messages), the refusal log (the audit hook -> parent) and, under
bubblewrap, its --info-fd report (the namespaces' inodes and the pid of the box's first
process). A memfd shared region carries large arrays. Every parent end is non-blocking: the
parent reads and writes with deadlines (``exchange.py``).
"""
from __future__ import annotations

import fcntl
import json
import mmap
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

from . import launcher, procs, walls, wire

_HERE = Path(__file__).resolve().parent
_PROGRAM: list = []  # wire.py + paths.py + harness.py, read once


def program() -> str:
    if not _PROGRAM:
        # argv: request fd, reply fd, the import path of the start (JSON): set before wire.py's
        # ``import numpy``.
        prelude = "import sys, json\nsys.path[:] = json.loads(sys.argv[3])\n"
        _PROGRAM.append(prelude + "\n\n".join((_HERE / name).read_text() for name in (
            "wire.py", "paths.py", "harness.py")))
    return _PROGRAM[0]


def _pipe(size=None):
    r, w = os.pipe()
    if size:
        for fd in (r, w):
            try:
                fcntl.fcntl(fd, 1031, size)  # F_SETPIPE_SZ: fewer round trips
            except OSError:
                pass
    return r, w


class Child:
    """A child process of ``box`` (a ``Sandbox``), started by this process's launcher thread.
    ``pid``: the process running the harness (known after "ready" under bubblewrap: see
    ``settle``); ``top``: the process whose death ends the whole box (bwrap's first process in
    the PID namespace, or the harness itself)."""

    def __init__(self, box, w: walls.Walls):
        self.box, self.proc, self.fds, self.map = box, None, [], None
        self.in_namespaces = w.namespaces
        self.info_fd = self.pid = self.top = None
        self.namespaces, self.demoted = {}, False
        self.pinned = 0  # bit i: request slot i holds arrays the child still uses
        self.cpu_before = 0.0  # its CPU seconds when its current call began
        req_r, req_w = _pipe(1 << 20)
        resp_r, resp_w = _pipe(1 << 20)
        out_r, out_w = _pipe()
        log_r, log_w = _pipe()
        box.config["log_fd"] = log_w
        inherit = [req_r, resp_w, log_w]
        size = int(box.limits.shared_mb) << 20
        shm_fd = None
        if size and hasattr(os, "memfd_create"):
            shm_fd = os.memfd_create("explorer-sandbox", os.MFD_CLOEXEC)
            os.ftruncate(shm_fd, size)
            self.map = mmap.mmap(shm_fd, size)
            view = memoryview(self.map)
            *slots, reply = wire.regions(size)
            self.slots = tuple((view, a, b) for a, b in slots)
            self.reply_region = (view, *reply)
            inherit.append(shm_fd)
        box.config["shm_fd"], box.config["shm_size"] = shm_fd, size if shm_fd else 0
        child_ends = [req_r, resp_w, out_w, log_w] + ([shm_fd] if shm_fd is not None else [])
        try:
            argv, extra = self._argv(w, req_r, resp_w)
            inherit += extra
            child_ends += extra
            env = {"PATH": "/usr/bin:/bin", "LANG": "C.UTF-8", "OPENBLAS_NUM_THREADS": "1",
                   "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "HOME": box.workdir,
                   "TMPDIR": box.workdir}
            cwd = box.host_workdir or "/"
            self.proc = launcher.spawn(lambda: subprocess.Popen(
                argv, stdin=subprocess.DEVNULL, stdout=out_w, stderr=out_w,
                pass_fds=tuple(inherit), cwd=cwd, env=env, process_group=0))
        finally:
            for fd in child_ends:
                os.close(fd)
        self.req, self.resp, self.out, self.log = req_w, resp_r, out_r, log_r
        self.log_open = True
        self.fds = [req_w, resp_r, out_r, log_r] + ([self.info_fd] if self.info_fd else [])
        for fd in self.fds:
            os.set_blocking(fd, False)
        if not self.in_namespaces:
            self.pid = self.top = self.proc.pid

    def _argv(self, w, req_r, resp_w):
        """(the command line, extra descriptors the child inherits)."""
        from .config import python_layout

        layout = python_layout()
        tail = [layout.executable, "-I", "-S", "-B", "-c", program(), str(req_r), str(resp_w),
                json.dumps(self.box.config["import_paths"])]
        chrt = shutil.which("chrt")
        if self.box.demoted and chrt:  # its code ran long before: it restarts demoted
            self.demoted = True
            tail = [chrt, "--idle", "0"] + tail
        if not w.namespaces:
            return tail, []
        from .syscalls import bpf

        extra = []
        seccomp_fd = None
        if w.seccomp:
            seccomp_fd = os.memfd_create("explorer-seccomp")
            os.write(seccomp_fd, bpf(self.box.limits.processes))
            os.lseek(seccomp_fd, 0, os.SEEK_SET)
            extra.append(seccomp_fd)
        info_r, info_w = os.pipe()
        extra.append(info_w)
        self.info_fd = info_r
        argv = walls.bwrap_argv(walls.bwrap_path(), layout, root=w.root,
                                folder_mb=self.box.limits.folder_mb, seccomp_fd=seccomp_fd,
                                info_fd=info_w)
        if self.demoted:
            argv, tail = tail[:3] + argv, tail[3:]
        return argv + tail, extra

    # -- after "ready" -------------------------------------------------------------------------
    def settle(self) -> dict:
        """Once the child said "ready": find its processes and what walls it stands in (read
        from outside, in /proc and from bubblewrap, not from the child's own word)."""
        if self.in_namespaces:
            info = walls.read_info(self.info_fd)
            self.top = info.get("child-pid") if isinstance(info.get("child-pid"), int) else None
            kids = procs.children(self.top) if self.top else []
            self.pid = kids[0] if kids else self.top
            own = walls.own_namespaces()
            self.namespaces = {k: info.get(f"{k}-namespace") for k in walls.NAMESPACES}
        status = procs.status_fields(self.pid) if self.pid else {}
        nspid = status.get("NSpid", "").split()
        ns = sorted(k for k, ino in self.namespaces.items()
                    if isinstance(ino, int) and ino != own.get(k)) if self.in_namespaces else []
        if self.in_namespaces and not self.box.plan.root:
            ns.append("user")
        uid = status.get("Uid", "").split()
        return {"namespaces": ns, "pid_namespace_depth": len(nspid),
                "seccomp": status.get("Seccomp", "0").strip() == "2",
                "no_new_privs": status.get("NoNewPrivs", "0").strip() == "1",
                "uid": int(uid[0]) if uid else None}

    def cpu_seconds(self) -> float:
        try:
            with open(f"/proc/{self.pid}/stat", "rb") as f:
                rest = f.read().rsplit(b")", 1)[1].split()
            return (int(rest[11]) + int(rest[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, ValueError, IndexError, TypeError):
            return 0.0

    def demote(self) -> None:
        """The lowest CPU priority for the rest of this child's life, and for every later
        child of its box: SCHED_IDLE (and nice 19), which runs only where nothing else wants
        the CPU and yields at once to any other process that wakes up (a call that burns CPU
        must not slow other boxes or the server: they stay at SCHED_OTHER, nice 0)."""
        self.box.demoted = True
        if self.demoted or not self.pid:
            return
        self.demoted = True
        for change in (lambda: os.sched_setscheduler(self.pid, os.SCHED_IDLE, os.sched_param(0)),
                       lambda: os.setpriority(os.PRIO_PROCESS, self.pid, 19)):
            try:
                change()
            except OSError:
                pass

    # -- the end -------------------------------------------------------------------------------
    def kill(self) -> None:
        """SIGKILL the box's first process (in a PID namespace that ends all of it), let the
        process the parent started reap it and exit (no zombie is left to anyone else), and
        kill that one too if it does not."""
        if self.top and self.top != getattr(self.proc, "pid", None):
            try:
                os.kill(self.top, signal.SIGKILL)
            except OSError:
                pass
            try:
                self.proc.wait(timeout=1.0)
                return
            except subprocess.TimeoutExpired:
                pass
        if self.proc is None:
            return
        for kill in (lambda: self.proc.kill(), lambda: os.killpg(self.proc.pid, signal.SIGKILL)):
            try:
                kill()
            except OSError:
                pass
        try:
            self.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass

    def survivors(self, uid, deadline) -> list[int]:
        """Kill what is left of this child until nothing is (or the deadline): every process
        of the box's own uid (root), else its process group and children; [] or the pids."""
        pgid, top, pid = (self.proc.pid if self.proc else None), self.top, self.pid
        if uid is not None:
            return procs.kill_until_gone(lambda u, sid, pg, ppid: u == uid, deadline)
        return procs.kill_until_gone(
            lambda u, sid, pg, ppid: pg == pgid or ppid in (pgid, top, pid), deadline)

    def close_fds(self):
        for fd in self.fds:
            try:
                os.close(fd)
            except OSError:
                pass
        self.fds = []
        if self.map is not None:
            self.slots = self.reply_region = None
            try:
                self.map.close()
            except BufferError:  # a view is still alive somewhere: the GC unmaps it later
                pass
            self.map = None


def unreachable(path) -> str:
    """"" if a uid other than root may enter ``path`` (a folder the box's uid must work in),
    else the folder on the way that stops it (e.g. TMPDIR inside a home folder of mode 0700)."""
    for d in reversed(Path(path).parents):
        try:
            mode = os.stat(d).st_mode
        except OSError as exc:
            return f"{d}: {exc.strerror}"
        if not mode & 0o001:
            return f"the box's uid cannot enter {d} (mode {oct(mode & 0o777)})"
    return ""


def wait_gone(pid, seconds=2.0) -> bool:
    """True once ``pid`` no longer runs (gone or a zombie)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        st = procs.proc_status(str(pid))
        if st is None or st[1] in ("Z", "X"):
            return True
        time.sleep(0.005)
    return False
