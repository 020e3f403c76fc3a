"""A hardened runner for untrusted Python code (homework submissions, a visitor's shader).

    from explorer.sandbox import Sandbox, SandboxLimits, UserCodeError, SandboxTimeout

    with Sandbox(text, filename="shader.py", limits=SandboxLimits(memory_mb=512)) as box:
        rgb = box.call("fragment", (s,), timeout=2.0)

The user's module runs in a warm child process (box.py) behind the operating system's walls:
bubblewrap's namespaces (its own PID, network, mount, IPC and UTS namespaces; a file system of
only the interpreter, its standard library and NumPy), a system-call filter, its own uid (as
root), resource limits, tied to the parent's life (walls.py, syscalls.py, launcher.py). Its
arguments and results are plain values (wire.py: arrays, numbers, str, lists, tuples, dicts;
no pickle), bounded before they are parsed. ``current_walls()`` says which walls stand on this machine
(``explorer sandbox check`` shows them). The threat model and the attacks that prove each
guarantee: docs/grading.md.
"""
from .box import Sandbox
from .config import DENIED_MODULES, PRELOAD, SandboxLimits
from .errors import (SandboxBusy, SandboxCrashed, SandboxError, SandboxTimeout,
                     SandboxUnavailable, UserCodeError)
from .procs import reap_orphans
from .walls import Walls
from .walls import current as current_walls
from .wire import WireError

__all__ = ["Sandbox", "SandboxLimits", "SandboxError", "UserCodeError", "SandboxTimeout",
           "SandboxCrashed", "SandboxUnavailable", "SandboxBusy", "WireError", "PRELOAD",
           "DENIED_MODULES", "reap_orphans", "current_walls", "Walls"]
