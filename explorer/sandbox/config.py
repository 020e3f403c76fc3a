"""The sandbox's settings: its limits, the modules it offers, and where Python and NumPy live.

``SandboxLimits`` are the ceilings of one box; ``PRELOAD`` the modules imported before the user's
code runs (nothing else is offered); ``DENIED_MODULES`` the top-level names it may never import;
``python_layout()`` the files the box needs to run at all (the interpreter, its standard library,
NumPy), which are also the only files its mount namespace shows (``walls.py``).
"""
from __future__ import annotations

import os
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

_HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class SandboxLimits:
    """Limits of one sandbox. Wall-clock seconds unless noted."""

    memory_mb: int = 1024             # RLIMIT_AS of the child (NumPy itself needs ~150 MB)
    call_seconds: float = 10.0        # default deadline of one call (``call(timeout=...)``)
    import_seconds: float = 10.0      # starting the child and importing the user's module
    cpu_lifetime_seconds: int = 600   # CPU time of one child; retired and restarted before it
    file_bytes: int = 1 << 20         # RLIMIT_FSIZE: largest file the child may write
    folder_mb: int = 16               # the box's own folder in all (a tmpfs, new per child)
    open_files: int = 64              # RLIMIT_NOFILE
    processes: int = 1                # RLIMIT_NPROC (1: the child itself, nothing more)
    output_bytes: int = 64 << 10      # user output (print) kept; the rest is counted
    result_bytes: int = 64 << 20      # largest reply of one call
    request_bytes: int = 512 << 20    # largest request the parent sends
    shared_mb: int = 128              # shared region for large arrays (half each way; 0: pipes)
    demote_after: float = 0.25        # CPU seconds of one call beyond which the box: nice 19

    def footprint_mb(self) -> int:
        """Memory one live box may hold at most: its address space, its folder, its shared
        region (what ``capacity`` counts against the budget of all boxes)."""
        return int(self.memory_mb) + int(self.folder_mb) + int(self.shared_mb)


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
                  "faulthandler", "tracemalloc", "_tracemalloc")


def project_roots() -> list[str]:
    """Directories of the project the child must never read (the checkout holding
    ``pipeline``/``explorer``, and the installed packages wherever they are)."""
    roots = {str(_HERE.parent.parent)}
    for name in ("pipeline", "explorer"):
        mod = sys.modules.get(name)
        for p in getattr(mod, "__path__", []) or []:
            roots.add(str(Path(p).resolve()))
    return sorted(roots)


@dataclass(frozen=True)
class PythonLayout:
    """Where the interpreter's parts are (every path resolved, no symlink).

    ``executable``: the interpreter binary; ``libraries``: its own shared library, when it has
    one outside the system's folders; ``stdlib``: the standard library and ``dynload`` its
    extension modules; ``site``: the folders of installed packages (hidden in the box);
    ``numpy``: NumPy's package folder and the folder of its bundled libraries (``numpy.libs``,
    when there is one)."""

    executable: str
    libraries: tuple
    stdlib: str
    dynload: str
    site: tuple
    numpy: tuple

    @property
    def import_paths(self) -> list:
        """The child's ``sys.path`` while it preloads (NumPy's parent folder last)."""
        return [self.stdlib, self.dynload, os.path.dirname(self.numpy[0])]

    @property
    def stdlib_paths(self) -> list:
        """The child's ``sys.path`` once the user's code may run."""
        return [self.stdlib, self.dynload]

    def read_rules(self, extra_allow=(), extra_deny=()) -> list:
        """(root, allowed) pairs for the audit hook's reads: the longest matching root wins."""
        rules = [(self.stdlib, True), (self.dynload, True)]
        rules += [(p, False) for p in self.site]
        rules += [(p, True) for p in self.numpy]
        rules += [(p, False) for p in project_roots()]
        rules += [(os.path.realpath(p), True) for p in extra_allow]
        rules += [(os.path.realpath(p), False) for p in extra_deny]
        return rules


_LAYOUT: list = []


def python_layout() -> PythonLayout:
    """The layout of this process's interpreter (computed once)."""
    if _LAYOUT:
        return _LAYOUT[0]
    import _json  # an extension module of the standard library: where lib-dynload is

    import numpy

    real = os.path.realpath
    stdlib = real(os.path.dirname(os.__file__))
    dynload = real(os.path.dirname(_json.__file__))
    libs = []
    if sysconfig.get_config_var("Py_ENABLE_SHARED"):
        so = os.path.join(sysconfig.get_config_var("LIBDIR") or "",
                          sysconfig.get_config_var("INSTSONAME") or "")
        if os.path.isfile(so) and not real(so).startswith(("/usr/lib/", "/lib/")):
            libs.append(real(so))
    paths = sysconfig.get_paths()
    site = {real(paths["purelib"]), real(paths["platlib"]), os.path.join(stdlib, "site-packages")}
    numpy_dir = real(os.path.dirname(numpy.__file__))
    bundled = numpy_dir + ".libs"
    numpy_paths = (numpy_dir,) + ((bundled,) if os.path.isdir(bundled) else ())
    site.add(os.path.dirname(numpy_dir))
    _LAYOUT.append(PythonLayout(real(sys.executable), tuple(libs), stdlib, dynload,
                                tuple(sorted(site)), numpy_paths))
    return _LAYOUT[0]
