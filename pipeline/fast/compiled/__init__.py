"""Compiled kernels (numba) for the fast path: the NumPy fast path's outputs, bit for bit.

Each module stands for a function of ``pipeline/fast/`` with the same inputs and outputs, and
is tested against it (``tests/test_compiled.py``) — the NumPy fast path is the reference here
(its packed depth keys, its order of operations), not the readable core:

- ``raster.rasterize_and_resolve`` for ``fast.raster.rasterize_and_resolve`` (stages 4 + 5);
- ``interpolate.interpolate`` for ``fast.interpolate.interpolate`` (the G-buffer);
- ``lighting.light_factors`` for ``fast.lighting.light_factors`` (per light, n·l and the
  specular base at every site; the logarithm stays NumPy's ``np.log``);
- ``output.scatter`` for ``frame.scatter_image`` (the Frame's full images, built when first read).

Shading (``fast.lighting.combine``: the material applied, ``np.exp`` per pixel and light) stays
NumPy: numba's ``exp``/``log`` differ from NumPy's in the last bit for some float32 values, and
NumPy's vectorised ones cost a fraction of a millisecond at 512 x 512 (docs/performance.md).

numba is optional. ``load()`` imports it and these modules on the first render that asks for
the compiled backend (``import pipeline`` stays as light as before); without numba, or when
importing or compiling fails, the engine runs the NumPy fast path and a ``RuntimeWarning``
says why, once per process (``reason()`` keeps it). Kernels compile on first use and are
cached on disk (``jit.py`` says where); ``pipeline.engine.warm_up`` compiles or loads them all.
"""
from __future__ import annotations

import importlib
import warnings

#: The kernel modules, imported by ``load``.
MODULES = ("raster", "interpolate", "lighting", "output")
#: ``run``'s answer when compiling failed (the caller runs the NumPy function instead).
FAILED = object()

_STATE = {"modules": None, "reason": None, "warned": False, "errors": ()}


def load() -> dict | None:
    """{module name: module} of the compiled kernels, or None when they cannot be used
    (``reason()`` says why; warned once)."""
    if _STATE["modules"] is None and _STATE["reason"] is None:
        try:
            from numba.core.errors import NumbaError

            _STATE["errors"] = (NumbaError,)
            _STATE["modules"] = {m: importlib.import_module(f"{__name__}.{m}") for m in MODULES}
        except ImportError as exc:
            disable(f"numba is not installed ({exc}); `sh scripts/setup.sh` installs it")
        except Exception as exc:  # noqa: BLE001 — any failure to load means: use NumPy
            disable(f"loading the compiled kernels failed: {type(exc).__name__}: {exc}")
    return _STATE["modules"]


def reason() -> str | None:
    """Why the compiled kernels are not used (None: they are, or were not asked for yet)."""
    return _STATE["reason"]


def cache_dir() -> str | None:
    """The folder the compiled kernels are cached in (None: not loaded, or no disk cache)."""
    mods = load()
    return None if mods is None else importlib.import_module(f"{__name__}.jit").CACHE_DIR


def disable(why: str) -> None:
    """Stop using the compiled kernels in this process, and say why (once)."""
    _STATE["modules"], _STATE["reason"] = None, why
    if not _STATE["warned"]:
        _STATE["warned"] = True
        warnings.warn(f"the compiled backend is off, the NumPy fast path runs instead: {why}",
                      RuntimeWarning, stacklevel=3)


def run(module: str, name: str, *args, **kwargs):
    """``module.name(*args, **kwargs)`` of the compiled kernels, or FAILED when they are off
    or compiling one of its kernels failed (then they are off from now on: ``disable``)."""
    mods = load()
    if mods is None:
        return FAILED
    try:
        return getattr(mods[module], name)(*args, **kwargs)
    except _STATE["errors"] as exc:
        disable(f"compiling {module}.{name} failed: {type(exc).__name__}: "
                f"{str(exc).splitlines()[0] if str(exc) else ''}")
        return FAILED
