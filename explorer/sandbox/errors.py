"""What can go wrong running code in the sandbox, as exceptions.

Who is at fault decides the class: ``UserCodeError``, ``SandboxTimeout`` and ``SandboxCrashed``
are the user's code (a grader scores them, the app shows them to the visitor);
``SandboxUnavailable`` is the machine (the box could not be built: an operator's problem, never
a score) and ``SandboxBusy`` the server's capacity (every box it may run is in use).
"""
from __future__ import annotations


class SandboxError(Exception):
    """Base class: something went wrong running code in the sandbox."""


class UserCodeError(SandboxError):
    """The user's code raised (importing the module or in a call).

    ``message``: "ZeroDivisionError: division by zero" (bounded); ``lineno``: the line in the
    user's file where it was raised (None if not in it); ``traceback_text``: the user's frames
    only; ``exc_type``: the exception's class name; ``phase``: "import" or "call" (or
    "missing": the function is not defined); ``exit_code``: for SystemExit, its code (str);
    ``bases``: the names of the exception's classes (MRO), e.g. to tell a MemoryError;
    ``output`` / ``output_dropped``: what the code printed before an import failed (bounded as
    ``Sandbox.output``; the box is gone, so this is the only place it is kept), else ""."""

    def __init__(self, message, lineno=None, traceback_text="", exc_type="Exception",
                 phase="call", exit_code=None, bases=()):
        super().__init__(message)
        self.message, self.lineno, self.traceback_text = message, lineno, traceback_text
        self.exc_type, self.phase, self.exit_code = exc_type, phase, exit_code
        self.bases = tuple(bases)
        self.output, self.output_dropped = "", 0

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
    Raised only for what failed before the box reported "ready", i.e. before any user code ran.
    ``reason``: what failed, for the operator. A grader never turns this into a score and the app
    never into a visitor's error; both say it and stop."""

    def __init__(self, reason):
        super().__init__(f"the sandbox cannot run on this machine: {reason}")
        self.reason = reason


class SandboxBusy(SandboxError):
    """Every box this process may run is in use (``explorer.sandbox.capacity``): the number of
    live boxes or the memory they may hold in all is at its limit. Try again later."""


class SandboxCrashed(SandboxError):
    """The child died or broke the protocol. ``description``: what happened (exit code,
    signal, CPU or memory limit, garbled reply); ``returncode``: as in subprocess."""

    def __init__(self, description, returncode=None, phase="call"):
        super().__init__(description)
        self.description, self.returncode, self.phase = description, returncode, phase
