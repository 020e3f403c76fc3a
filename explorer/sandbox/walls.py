"""The operating system's walls around a box, and which of them stand on this machine.

Where bubblewrap (Flatpak's sandbox tool, Debian's ``bubblewrap``) can create namespaces, every
box starts inside ``bwrap``:

- its own PID namespace (the parent and every other process are invisible: nothing to signal,
  renice or trace; when its first process dies the kernel ends every other), network namespace
  (no interface but an unconfigured loopback), IPC, UTS and cgroup namespaces;
- a mount namespace holding, read-only, only the system's shared libraries, the interpreter, its
  standard library and NumPy (the folders of installed packages are hidden under empty tmpfs),
  four devices (null, zero, random, urandom), and its own folder: a size-limited tmpfs
  (``/box``, ``SandboxLimits.folder_mb``), new and empty for each child; no /proc, no /etc, no
  project, no /tmp;
- as root: no user namespace, every capability dropped but the two the child needs to become the
  box's own uid (``procs.UidLease``), which it does before any user code; as a normal user: a
  user namespace of its own (no capabilities outside it, none of further user namespaces);
- ``--die-with-parent`` (see ``launcher.py`` for the thread that starts every box), and the
  system-call filter of ``syscalls.py`` loaded before the interpreter starts.

Where it cannot (bubblewrap missing, namespaces refused, as in some containers) the box falls back
to what stands without it: the uid (as root), rlimits, the filter (loaded by the child itself), the
audit hook; ``current()`` says so and why, and ``explorer serve`` refuses visitor code on a
public address unless the operator accepts it. ``EXPLORER_SANDBOX`` = ``auto`` (default),
``namespaces`` (required: a box that cannot have them is ``SandboxUnavailable``) or
``fallback`` (never use them); ``EXPLORER_SANDBOX_BWRAP`` names the bwrap binary.
"""
from __future__ import annotations

import glob
import json
import os
import shutil
import subprocess
import threading
from dataclasses import dataclass
from pathlib import Path

MODE_ENV = "EXPLORER_SANDBOX"
BWRAP_ENV = "EXPLORER_SANDBOX_BWRAP"
MODES = ("auto", "namespaces", "fallback")
#: The box's own folder inside its mount namespace.
BOX_FOLDER = "/box"
NAMESPACES = ("pid", "net", "mnt", "ipc", "uts", "cgroup")
_DEVICES = ("/dev/null", "/dev/zero", "/dev/random", "/dev/urandom")
_SYSTEM_LIBS = ("/usr/lib", "/usr/lib64", "/usr/lib32", "/usr/libx32", "/lib", "/lib64",
                "/lib32", "/libx32")


@dataclass(frozen=True)
class Walls:
    """What this process's boxes get. ``namespaces``: they start in bubblewrap's namespaces;
    ``seccomp``: the system-call filter is loaded; ``root``: the parent is root (one uid per
    box); ``reason``: why namespaces (or the filter) are missing; ``bwrap``: the tool's path
    and version ("" when not used); ``mode``: what was asked (``EXPLORER_SANDBOX``)."""

    namespaces: bool
    seccomp: bool
    root: bool
    reason: str
    bwrap: str
    mode: str

    @property
    def strong(self) -> bool:
        """Namespaces and the system-call filter both stand."""
        return self.namespaces and self.seccomp

    @property
    def level(self) -> str:
        if self.strong:
            return "namespaces + seccomp"
        if self.namespaces:
            return "namespaces, no seccomp"
        return "fallback: " + ("uid + " if self.root else "") + "rlimits + " + (
            "seccomp + " if self.seccomp else "") + "audit hook"

    def uid_text(self) -> str:
        if self.root:
            return "a uid of its own per box (no capabilities, no supplementary groups)"
        if self.namespaces:
            return ("the server's uid, inside a user namespace of its own (no capabilities; "
                    "its namespaces keep it from every other process and file of that uid)")
        return ("the server's own uid: only the system-call filter and the audit hook keep it "
                "from that uid's other processes and files")

    def summary(self) -> dict:
        """For results.json and --json: every wall, standing or not, and why not."""
        from .syscalls import describe

        return {"level": self.level, "namespaces": list(NAMESPACES) + (
                    [] if self.root else ["user"]) if self.namespaces else [],
                "mount": ("read-only: system libraries, the interpreter, its standard library, "
                          f"NumPy; a tmpfs of its own at {BOX_FOLDER}") if self.namespaces
                else "none: the host's file system, guarded by the uid and the audit hook",
                "seccomp": describe() if self.seccomp else "not loaded",
                "uid": self.uid_text(), "no_new_privs": True,
                "limits": "rlimits per box (address space, CPU per call and per life, file "
                          "size, open files, processes); the parent caps live boxes and their "
                          "memory in all (capacity)",
                "cgroup": cgroup_note(), "tied_to_parent": True,
                "bwrap": self.bwrap, "reason": self.reason, "mode": self.mode}

    def lines(self) -> list[str]:
        s = self.summary()
        out = [f"sandbox walls: {s['level']}"]
        if s["namespaces"]:
            out.append(f"  namespaces: {', '.join(s['namespaces'])} ({self.bwrap})")
        else:
            out.append("  namespaces: none")
        out += [f"  mount: {s['mount']}", f"  system calls: {s['seccomp']}",
                f"  uid: {s['uid']}", f"  limits: {s['limits']}", f"  cgroup: {s['cgroup']}"]
        if self.reason:
            out.append(f"  missing because: {self.reason}")
        return out


_LOCK = threading.Lock()
_CURRENT: dict = {}


def current() -> Walls:
    """The walls of this process's boxes, decided once per process (a short probe box)."""
    pid = os.getpid()
    with _LOCK:
        if _CURRENT.get("pid") != pid:
            _CURRENT.update(pid=pid, walls=_decide())
        return _CURRENT["walls"]


def forget() -> None:
    """Decide again at the next ``current()`` (tests that change ``EXPLORER_SANDBOX``)."""
    with _LOCK:
        _CURRENT.clear()


def _decide() -> Walls:
    from .config import python_layout
    from .syscalls import FilterUnavailable, bpf

    mode = os.environ.get(MODE_ENV, "auto").strip().lower() or "auto"
    root = os.geteuid() == 0
    if mode not in MODES:
        return Walls(False, False, root, f"{MODE_ENV}={mode!r} is not one of "
                     f"{', '.join(MODES)}", "", mode)
    try:
        program, seccomp_reason = bpf(), ""
    except FilterUnavailable as exc:
        program, seccomp_reason = b"", str(exc)
    if mode == "fallback":
        return Walls(False, bool(program), root, f"{MODE_ENV}=fallback"
                     + (f"; {seccomp_reason}" if seccomp_reason else ""), "", mode)
    tool = bwrap_path()
    if tool is None:
        return Walls(False, bool(program), root, "bubblewrap is not installed (Debian: apt-get "
                     "install bubblewrap; or set EXPLORER_SANDBOX_BWRAP)"
                     + (f"; {seccomp_reason}" if seccomp_reason else ""), "", mode)
    problem = probe(tool, python_layout(), root, program)
    version = _version(tool)
    if problem:
        return Walls(False, bool(program), root, f"bubblewrap cannot build a box here: {problem}",
                     "", mode)
    return Walls(True, bool(program), root, seccomp_reason, f"{tool} {version}".strip(), mode)


def bwrap_path() -> str | None:
    path = os.environ.get(BWRAP_ENV) or shutil.which("bwrap") or "/usr/bin/bwrap"
    return path if os.path.isfile(path) and os.access(path, os.X_OK) else None


def _version(tool) -> str:
    try:
        out = subprocess.run([tool, "--version"], capture_output=True, text=True, timeout=10)
        return out.stdout.strip().split()[-1] if out.stdout.strip() else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def probe(tool, layout, root, program: bytes) -> str:
    """"" if a box with every wall starts here (the interpreter runs ``pass`` inside it), else
    bubblewrap's own message."""
    fd = _memfd(program) if program else None
    argv = bwrap_argv(tool, layout, root=root, folder_mb=1, seccomp_fd=fd, info_fd=None)
    try:
        out = subprocess.run(argv + [layout.executable, "-I", "-S", "-c", "pass"],
                             capture_output=True, text=True, timeout=30,
                             pass_fds=(fd,) if fd is not None else (), stdin=subprocess.DEVNULL)
    except (OSError, subprocess.SubprocessError) as exc:
        return str(exc)
    finally:
        if fd is not None:
            os.close(fd)
    if out.returncode == 0:
        return ""
    text = " ".join((out.stderr or out.stdout or "").split())
    return text[:300] or f"exit status {out.returncode}"


def _memfd(data: bytes) -> int:
    fd = os.memfd_create("explorer-seccomp")  # inherited by bwrap through pass_fds only
    os.write(fd, data)
    os.lseek(fd, 0, os.SEEK_SET)
    return fd


def _inside(path, root) -> bool:
    return path == root or path.startswith(root.rstrip("/") + "/")


def _parents(argv) -> list:
    """``--perms 0755 --dir`` for every folder above a mount point: bwrap makes missing ones
    0700, which a box that drops to its own uid could not enter."""
    arity = {"--ro-bind": 2, "--dev-bind": 2, "--symlink": 2, "--tmpfs": 1}
    targets = [argv[i + arity[a]] for i, a in enumerate(argv) if a in arity]
    dirs = sorted({str(d) for t in targets for d in Path(t).parents if str(d) != "/"},
                  key=lambda d: (d.count("/"), d))
    return [x for d in dirs for x in ("--perms", "0755", "--dir", d)]


def _mounts(layout) -> list:
    """bwrap arguments for the box's file system (see the module docstring)."""
    a, bound = [], []
    for d in _SYSTEM_LIBS:
        if os.path.islink(d):
            a += ["--symlink", os.readlink(d), d]
        elif os.path.isdir(d):
            a += ["--ro-bind", d, d]
            bound.append(d)
    for p in (layout.executable, *layout.libraries, layout.stdlib, layout.dynload):
        if not any(_inside(p, b) for b in bound):
            a += ["--ro-bind", p, p]
            bound.append(p)
    hidden = set(layout.site)
    for b in bound:  # other interpreters' packages inside what is bound (Debian's python3)
        hidden.update(glob.glob(os.path.join(b, "python3*", "*-packages")))
    for site in sorted(hidden):
        if os.path.isdir(site) and any(_inside(site, b) for b in bound):
            a += ["--tmpfs", site]
    for p in layout.numpy:
        a += ["--ro-bind", p, p]
    for dev in _DEVICES:
        if os.path.exists(dev):
            a += ["--dev-bind", dev, dev]
    return _parents(a) + a


def bwrap_argv(tool, layout, *, root: bool, folder_mb: int, seccomp_fd, info_fd) -> list:
    """The bwrap command line up to the program (append the interpreter and its arguments)."""
    a = [tool, "--unshare-pid", "--unshare-net", "--unshare-ipc", "--unshare-uts",
         "--unshare-cgroup-try", "--die-with-parent"]
    if root:  # the child becomes the box's uid itself (harness.py): keep only that right
        a += ["--cap-drop", "ALL", "--cap-add", "CAP_SETUID", "--cap-add", "CAP_SETGID"]
    else:
        a += ["--unshare-user", "--disable-userns"]
    a += _mounts(layout)
    a += ["--size", str(max(1, int(folder_mb)) << 20), "--perms", "0777", "--tmpfs", BOX_FOLDER,
          "--chdir", BOX_FOLDER, "--remount-ro", "/"]
    if seccomp_fd is not None:
        a += ["--seccomp", str(seccomp_fd)]
    if info_fd is not None:
        a += ["--info-fd", str(info_fd)]
    return a + ["--"]


def read_info(fd) -> dict:
    """bubblewrap's --info-fd report ({"child-pid": ..., "<kind>-namespace": inode})."""
    chunks = []
    while True:
        try:
            chunk = os.read(fd, 1 << 16)
        except BlockingIOError:
            break
        if not chunk:
            break
        chunks.append(chunk)
        if sum(map(len, chunks)) > 1 << 16:
            break
    try:
        info = json.loads(b"".join(chunks).decode() or "{}")
    except ValueError:
        return {}
    return info if isinstance(info, dict) else {}


def own_namespaces() -> dict:
    """{kind: inode} of this process's namespaces (to tell the box's apart)."""
    out = {}
    for kind in NAMESPACES + ("user",):
        try:
            out[kind] = os.stat(f"/proc/self/ns/{kind}").st_ino
        except OSError:
            pass
    return out


def cgroup_note() -> str:
    """Whether cgroup v2 could hold limits here, and what the sandbox does about it."""
    mount = None
    try:
        with open("/proc/self/mountinfo") as f:
            for line in f:
                parts = line.split()
                if " - cgroup2 " in line and len(parts) > 4:
                    mount = parts[4]
                    break
    except OSError:
        pass
    if mount is None:
        return "no cgroup v2 here; limits are rlimits"
    try:
        with open("/proc/self/cgroup") as f:
            path = next((ln.strip()[3:] for ln in f if ln.startswith("0::")), "/")
        with open(os.path.join(mount, path.lstrip("/"), "cgroup.controllers")) as f:
            controllers = f.read().split()
    except OSError:
        controllers = []
    have = [c for c in ("memory", "pids", "cpu") if c in controllers]
    return (f"cgroup v2 at {mount} offers {', '.join(have) or 'none of memory, pids, cpu'} "
            "to this process; not used: limits are rlimits per box and the parent's cap")
