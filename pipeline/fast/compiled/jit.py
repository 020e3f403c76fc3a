"""The one decorator of the compiled kernels: ``numba.njit``, cached in a writable folder.

Importing this module imports numba (only ``pipeline.fast.compiled.load`` does, on first use of
the compiled backend). Every kernel is compiled without ``fastmath`` (IEEE arithmetic: the same
roundings, inf on a division by zero, NaN where NumPy gives NaN), serially (``parallel=False``),
and cached on disk (``cache=True``) so that only the first process after an install or a change
of the kernels' source pays for compiling them.

Where the cache lives (``CACHE_DIR``, decided once):
1. ``NUMBA_CACHE_DIR`` when the user set it (numba's own setting, for every numba program) and
   it is writable;
2. else ``$XDG_CACHE_HOME/pipeline-explorer/numba`` (default ``~/.cache/...``): per user, never
   inside the installed package, which may be read-only;
3. else (no writable home: a service account, a sandbox) a folder of this user's own in the
   temporary directory, created 0700 and used only if this user owns it and nobody else may
   write it — a cache file is code that will be loaded;
4. else no disk cache: the kernels compile in every process (``CACHE_DIR`` None; a warning
   says so, once).
Never numba's fallback next to the source: a kernel whose cache cannot be made in ``CACHE_DIR``
is compiled without one.
"""
from __future__ import annotations

import os
import stat
import tempfile
import warnings
from pathlib import Path

import numba
from numba.core import config

#: Compiler options of every kernel (see the module docstring).
OPTIONS = dict(cache=True, fastmath=False, parallel=False, nogil=True, error_model="numpy")


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True, mode=0o700)
        tempfile.TemporaryFile(dir=path).close()
        return True
    except OSError:
        return False


def _private(path: Path) -> bool:
    """``path`` exists, is a real folder owned by this user, and no one else can write in it."""
    try:
        st = os.lstat(path)
    except OSError:
        return False
    return (stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid()
            and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH))


def cache_dir() -> str | None:
    """The folder the kernels are cached in (see the module docstring), or None."""
    if os.environ.get("NUMBA_CACHE_DIR") and _writable(Path(os.environ["NUMBA_CACHE_DIR"])):
        return os.environ["NUMBA_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    home = Path(base) / "pipeline-explorer" / "numba"
    if os.path.isabs(base) and _writable(home):
        return str(home)
    tmp = Path(tempfile.gettempdir()) / f"pipeline-explorer-{os.getuid()}"
    try:
        tmp.mkdir(mode=0o700, exist_ok=True)
    except OSError:
        return None
    if _private(tmp) and _writable(tmp / "numba"):
        return str(tmp / "numba")
    return None


CACHE_DIR = cache_dir()
if CACHE_DIR is None:
    warnings.warn("no writable folder for the compiled kernels' cache (NUMBA_CACHE_DIR, "
                  "~/.cache, the temporary directory): they compile in every process",
                  RuntimeWarning, stacklevel=2)


def kernel(fn):
    """``numba.njit(**OPTIONS)(fn)`` with its disk cache in ``CACHE_DIR`` (numba's cache
    locator reads ``config.CACHE_DIR`` when the kernel is decorated: set for these kernels
    only, then put back), or without a disk cache when that is not possible."""
    if CACHE_DIR is not None:
        saved = config.CACHE_DIR
        config.CACHE_DIR = CACHE_DIR
        try:
            jitted = numba.njit(**OPTIONS)(fn)
            # (numba falls back to other folders, next to the source among them: only ours)
            impl = getattr(getattr(jitted, "_cache", None), "_impl", None)
            locator = type(getattr(impl, "locator", None)).__name__
            if locator in ("UserProvidedCacheLocator", "NoneType"):
                return jitted
        except RuntimeError:     # no cache locator numba accepts
            pass
        finally:
            config.CACHE_DIR = saved
    return numba.njit(**{**OPTIONS, "cache": False})(fn)
