"""The reference's render windows: one PyVista off-screen plotter per image size, at most
``MAX_WINDOWS`` (least recently used closed first), reused between calls (the first frame of a
window costs a shader compile; VTK caches compiled shader programs per window) and closed at
interpreter exit or by ``close_all()``. Headless EGL first, OSMesa as a fallback, an explicit
``VTK_DEFAULT_OPENGL_WINDOW`` over both. Calls hold ``LOCK`` (VTK's OpenGL context is not
thread-safe)."""
from __future__ import annotations

import atexit
import contextlib
import os
import threading

LOCK = threading.RLock()
WINDOWS: dict = {}    # (W, H) -> Window, least recently used first
#: Render windows kept at once; an app that resizes should not keep one GL context per size.
MAX_WINDOWS = 4


class Window:
    """A PyVista off-screen plotter of one size and whether it has shown its first frame."""

    def __init__(self, size):
        import pyvista as pv

        w, h = size
        backend = None
        errors = []
        # Headless EGL first; OSMesa as a fallback; an explicit user choice wins over both.
        choices = ([os.environ["VTK_DEFAULT_OPENGL_WINDOW"]]
                   if os.environ.get("VTK_DEFAULT_OPENGL_WINDOW")
                   else ["vtkEGLRenderWindow", "vtkOSOpenGLRenderWindow"])
        for choice in choices:
            with environment("VTK_DEFAULT_OPENGL_WINDOW", choice):
                pl = pv.Plotter(off_screen=True, window_size=(w, h), lighting="none",
                                notebook=False)  # (in Jupyter too: no picture of its own)
            if pl.ren_win.SupportsOpenGL():
                backend = pl.ren_win.GetClassName()
                break
            errors.append(choice)
            pl.close()
        if backend is None:
            raise RuntimeError(
                f"VTK could not create an off-screen OpenGL context (tried {', '.join(errors)}). "
                "On Debian/Ubuntu install: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri "
                "(or libosmesa6 and set VTK_DEFAULT_OPENGL_WINDOW=vtkOSOpenGLRenderWindow).")
        # Anti-aliasing off: exact coverage needs single-sampled rasterisation.
        pl.ren_win.SetMultiSamples(0)
        pl.renderer.SetUseFXAA(False)
        pl.renderer.SetUseDepthPeeling(False)
        pl.renderer.RemoveAllLights()
        pl.renderer.SetAutomaticLightCreation(False)
        self.plotter = pl
        self.backend = backend
        self.size = (w, h)
        self.shown = False

    def render(self):
        if not self.shown:
            # The first frame must go through show(): reading the z-buffer of a fresh plotter
            # after only render() returned garbage here.
            self.plotter.show(auto_close=False)
            self.shown = True
        else:
            self.plotter.render()

    def close(self):
        with contextlib.suppress(Exception):
            self.plotter.close()


@contextlib.contextmanager
def environment(name, value):
    """Context manager: the environment variable ``name`` set to ``value`` (restored after), e.g.
    ``VTK_DEFAULT_OPENGL_WINDOW`` to choose VTK's off-screen window class."""
    old = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = old


def window(size) -> Window:
    """The render window of ``size`` (W, H), made if there is none; call it holding ``LOCK``."""
    win = WINDOWS.pop(size, None)
    if win is None:
        while len(WINDOWS) >= MAX_WINDOWS:  # close the least recently used one
            WINDOWS.pop(next(iter(WINDOWS))).close()
        win = Window(size)
    WINDOWS[size] = win  # (re)insert as most recently used
    return win


def close_all() -> None:
    """Close every cached render window (also done automatically at interpreter exit)."""
    with LOCK:
        for win in WINDOWS.values():
            win.close()
        WINDOWS.clear()


atexit.register(close_all)


def backend_name(size=(64, 64)) -> str:
    """The VTK render-window class used for ``size`` (e.g. ``"vtkEGLRenderWindow"``)."""
    with LOCK:
        return window(check_size(size)).backend


def check_size(size) -> tuple[int, int]:
    """``size`` as (W, H) ints, or a ValueError unless each side is 1..8192 pixels."""
    try:
        w, h = (int(s) for s in size)
    except (TypeError, ValueError):
        raise ValueError(f"size must be (width, height), got {size!r}") from None
    if w < 1 or h < 1 or w > 8192 or h > 8192:
        raise ValueError(f"size must be between 1 and 8192 pixels per side, got {size!r}")
    return (w, h)
