"""A hardened runner for untrusted Python code (homework submissions, a visitor's shader).

    from explorer.sandbox import Sandbox, SandboxLimits, UserCodeError, SandboxTimeout

    with Sandbox(text, filename="shader.py", limits=SandboxLimits(memory_mb=512)) as box:
        rgb = box.call("fragment", (s,), timeout=2.0)

The user's module runs in a warm child process (box.py) that cannot import the project, read its
files, write outside a temporary folder, create processes or open sockets; its arguments and
results are plain values (wire.py: arrays, numbers, str, lists, tuples, dicts; no pickle).
The threat model and the attacks that prove each guarantee: docs/grading.md.
"""
from .box import (DENIED_MODULES, PRELOAD, Sandbox, SandboxCrashed, SandboxError,
                  SandboxLimits, SandboxTimeout, SandboxUnavailable, UserCodeError,
                  reap_orphans)
from .wire import WireError

__all__ = ["Sandbox", "SandboxLimits", "SandboxError", "UserCodeError", "SandboxTimeout",
           "SandboxCrashed", "SandboxUnavailable", "WireError", "PRELOAD", "DENIED_MODULES", "reap_orphans"]
