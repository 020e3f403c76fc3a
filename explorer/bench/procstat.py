"""What Linux's /proc says about processes and threads: CPU time and resident memory.

Used by the class benchmarks (``classroom``, ``press``, ``memory``): the server's
process tree (every thread's children: lesson 14's sandboxes are started from worker threads),
its resident memory, a mapping's share of it, and the CPU time of a process or of one thread.
"""
from __future__ import annotations

import os


def _children(pid: int) -> list[int]:
    """The children of every thread of ``pid`` (a thread that starts a process is its parent:
    lesson 14's sandboxes are started from the sessions' worker threads)."""
    out = []
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tasks:
        try:
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                out += [int(c) for c in f.read().split()]
        except OSError:
            pass
    return out


def process_tree(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += _children(p)
    return out


def rss_bytes(pids) -> int:
    """Resident memory of these processes (Linux /proc), bytes."""
    total = 0
    for p in pids:
        try:
            with open(f"/proc/{p}/status") as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        total += int(line.split()[1]) * 1024
        except OSError:
            pass
    return total


def cpu_seconds(pids) -> float:
    """User + system CPU seconds these processes used so far."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for p in pids:
        try:
            with open(f"/proc/{p}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
        except (OSError, IndexError, ValueError):
            pass
    return total


def thread_cpu(tid: int) -> float:
    """CPU seconds (user + system) of thread ``tid`` of this process (Linux /proc)."""
    with open(f"/proc/self/task/{tid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def mapped_rss(pid: int, name: str) -> int:
    """Resident bytes of ``pid``'s mappings whose path contains ``name`` (Linux smaps)."""
    total, inside = 0, False
    try:
        with open(f"/proc/{pid}/smaps") as f:
            for line in f:
                head = line.split()
                if head and "-" in head[0] and len(head) >= 5:
                    inside = name in line
                elif inside and head and head[0] == "Rss:":
                    total += int(head[1]) * 1024
    except OSError:
        pass
    return total
