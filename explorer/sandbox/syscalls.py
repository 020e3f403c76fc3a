"""The box's system-call filter: what a shader or a homework stage never needs, refused by the
kernel (seccomp), whatever the Python code underneath does.

The filter is built by libseccomp (through ``pyseccomp``, its ctypes binding, API-compatible with
libseccomp's own Python module) and exported as a BPF program: bubblewrap loads it before the
interpreter starts (``bwrap --seccomp FD``); without bubblewrap the child loads it itself, after
``no_new_privs``, before any user code. Everything not listed is allowed (a list of what Python
and NumPy need would break on the next libc); system calls of another architecture (32-bit
``int 0x80``, x32) kill the process (libseccomp's default for a foreign architecture).
"""
from __future__ import annotations

import errno

#: Refused with EPERM, by name (names this kernel's libseccomp does not know are skipped).
REFUSED = {
    "signals": ("kill", "tkill", "tgkill", "rt_sigqueueinfo", "rt_tgsigqueueinfo",
                "pidfd_open", "pidfd_send_signal", "pidfd_getfd"),
    "other processes": ("ptrace", "process_vm_readv", "process_vm_writev", "kcmp",
                        "process_madvise", "process_mrelease"),
    "priorities": ("setpriority", "sched_setscheduler", "sched_setparam", "sched_setaffinity",
                   "sched_setattr", "ioprio_set"),
    "network": ("socket", "socketpair"),
    "namespaces and mounts": ("unshare", "setns", "mount", "umount2", "pivot_root", "chroot",
                              "fsopen", "fsconfig", "fsmount", "fspick", "move_mount",
                              "open_tree", "mount_setattr"),
    "the kernel": ("bpf", "perf_event_open", "keyctl", "add_key", "request_key",
                   "userfaultfd", "io_uring_setup", "io_uring_enter", "io_uring_register",
                   "kexec_load", "kexec_file_load", "init_module", "finit_module",
                   "delete_module", "reboot", "swapon", "swapoff", "acct", "settimeofday",
                   "clock_settime", "clock_adjtime", "adjtimex", "syslog", "quotactl",
                   "quotactl_fd", "name_to_handle_at", "open_by_handle_at", "lookup_dcookie",
                   "fanotify_init", "iopl", "ioperm", "vhangup", "uselib", "ustat", "sysfs",
                   "_sysctl", "personality", "mbind", "migrate_pages", "move_pages",
                   "set_mempolicy", "memfd_secret", "mknod", "mknodat"),
}
#: Namespace flags of clone(2): a new process with any of them is refused.
CLONE_NAMESPACES = (0x00020000, 0x02000000, 0x04000000, 0x08000000, 0x10000000, 0x20000000,
                    0x40000000, 0x00000080)  # NEWNS UTS IPC USER PID NET CGROUP TIME
#: Terminal ioctls that push input into a terminal (TIOCSTI, TIOCLINUX).
TTY_IOCTLS = (0x5412, 0x541C)

_CACHE: dict = {}


class FilterUnavailable(Exception):
    """libseccomp (or its binding) is missing: the box runs without a system-call filter."""


def refused_names() -> list[str]:
    return [n for group in REFUSED.values() for n in group]


def bpf(processes: int = 1) -> bytes:
    """The filter as a BPF program (bytes for ``bwrap --seccomp`` or PR_SET_SECCOMP).
    ``processes`` 1 (the default): no new process or thread at all (fork, vfork, clone, clone3:
    EAGAIN, like RLIMIT_NPROC); more (tests of the layers underneath): clone without namespace
    flags is allowed, clone3 answers ENOSYS so that the C library falls back to clone, whose
    flags the filter can read."""
    key = processes <= 1
    if key not in _CACHE:
        _CACHE[key] = _build(key)
    return _CACHE[key]


def _build(no_processes: bool) -> bytes:
    import os

    try:
        import pyseccomp as sc
    except (ImportError, RuntimeError, OSError) as exc:  # RuntimeError: no libseccomp.so
        raise FilterUnavailable(f"libseccomp cannot be used ({exc}): install the Debian "
                                "package libseccomp2 and the Python package pyseccomp") from None
    f = sc.SyscallFilter(sc.ALLOW)
    eperm = sc.ERRNO(errno.EPERM)
    for name in refused_names():
        _rule(f, eperm, name)
    if no_processes:
        for name in ("fork", "vfork", "clone", "clone3"):
            _rule(f, sc.ERRNO(errno.EAGAIN), name)
    else:
        _rule(f, sc.ERRNO(errno.ENOSYS), "clone3")
        for flag in CLONE_NAMESPACES:
            f.add_rule(eperm, "clone", sc.Arg(0, sc.MASKED_EQ, flag, flag))
    for request in TTY_IOCTLS:
        f.add_rule(eperm, "ioctl", sc.Arg(1, sc.MASKED_EQ, 0xFFFFFFFF, request))
    fd = os.memfd_create("explorer-seccomp", os.MFD_CLOEXEC)
    try:
        with os.fdopen(fd, "w+b", closefd=False) as out:
            f.export_bpf(out)
        size = os.lseek(fd, 0, os.SEEK_CUR)
        return os.pread(fd, size, 0)
    finally:
        os.close(fd)


def _rule(f, action, name):
    try:
        f.add_rule(action, name)
    except (ValueError, OSError, RuntimeError):
        pass  # a system call this architecture or libseccomp does not have


def describe() -> str:
    """One line for the walls report: how many system calls are refused, by group."""
    groups = ", ".join(REFUSED)
    return (f"{len(refused_names())} system calls refused ({groups}), no new process or "
            f"thread, clone with namespace flags, terminal input injection")
