"""Where one slider press's server CPU goes: ``python -m explorer.bench.classroom --profile``.

    python -m explorer.bench.classroom --profile                  # lesson 05 at 384x384, 60 presses
    python -m explorer.bench.classroom --profile --presses 100 --cprofile 25

The lesson app is served in this process (``pn.serve`` in a thread: the Bokeh server, its
Tornado IO loop and every session callback run on that one thread), and one light client
(``session.LightSession``: Bokeh's websocket protocol, what a browser sends for one
ArrowRight on the k_s slider) presses k_s every ``PERIOD`` seconds, each press answered before
the next. What is measured is CPU time (user + system) of the server's thread, read from
``/proc/self/task/<tid>/stat``: unlike wall time it does not grow when other programs share the
cores. Per press:

- **server total**: the thread's CPU over the pressing window, minus what the idle thread uses
  over as long a time (keep-alive pings), over the number of presses;
- **engine**: CPU inside ``LessonState.render`` (the pipeline) on that thread;
- **PNG encoding**: CPU inside ``widgets.data_url`` (the PNG and its base64);
- **Panel/Bokeh**: the rest — widget and pane updates, the document's events, their JSON
  serialisation, the websocket.

``--cprofile N`` also prints the N functions with the largest cumulative time on the server
thread (cProfile, enabled on that thread), to find what to cut.
"""
from __future__ import annotations

import asyncio
import os
import statistics
import threading
import time

from .procstat import thread_cpu
from .session import LESSON, LightSession, free_port, pressed_value

PERIOD = 0.25        # seconds between presses (a press is served in well under this)
IDLE_SECONDS = 3.0   # how long the idle baseline is measured


class Meter:
    """CPU time spent inside some functions, per thread, by wrapping them (time.thread_time)."""

    def __init__(self):
        self.spent = {}
        self._undo = []
        self._originals = {}

    def original(self, key: str):
        """The first function wrapped under ``key``."""
        return self._originals.get(key)

    def wrap(self, owner, attr: str, key: str):
        original = getattr(owner, attr)
        self._originals.setdefault(key, original)
        spent = self.spent
        spent.setdefault(key, 0.0)
        depth = threading.local()

        def wrapper(*args, **kwargs):
            outer = not getattr(depth, "n", 0)
            depth.n = getattr(depth, "n", 0) + 1
            t0 = time.thread_time()
            try:
                return original(*args, **kwargs)
            finally:
                depth.n -= 1
                if outer:
                    spent[key] += time.thread_time() - t0

        setattr(owner, attr, wrapper)
        self._undo.append((owner, attr, original))

    def restore(self):
        for owner, attr, original in reversed(self._undo):
            setattr(owner, attr, original)
        self._undo.clear()


def profile_presses(presses: int = 60, lesson: str | None = None, cprofile: int = 0) -> dict:
    """The figures of the module docstring (ms per press) for ``presses`` k_s presses."""
    import importlib
    import pkgutil
    import sys

    import panel as pn

    import explorer.app as app_pkg
    from explorer.app import create_app, state, widgets

    for info in pkgutil.iter_modules(app_pkg.__path__):     # (the modules create_app uses)
        importlib.import_module(f"explorer.app.{info.name}")

    lesson = lesson or LESSON
    meter = Meter()
    meter.wrap(state.LessonState, "render", "engine")
    meter.wrap(widgets, "data_url", "png")
    # the views import data_url by name: wrap it where it is called from as well
    for name, mod in list(sys.modules.items()):
        if name.startswith("explorer.app.") and getattr(mod, "data_url", None) is \
                meter.original("png"):
            meter.wrap(mod, "data_url", "png")
    port = free_port()
    thread = pn.serve({"app": create_app}, port=port, address="127.0.0.1", threaded=True,
                      show=False, websocket_origin=[f"127.0.0.1:{port}"], verbose=False)
    try:
        url = f"http://127.0.0.1:{port}"
        # (no page request to wait on: its unused session's clean-up would run a full
        # gc.collect() in the middle of the presses)
        _wait_for_port(port)
        return asyncio.run(_drive(url, lesson, presses, thread.native_id, meter,
                                  thread.asyncio_loop, cprofile))
    finally:
        meter.restore()
        thread.stop()


def _wait_for_port(port: int, seconds: float = 60.0) -> None:
    import socket

    deadline = time.time() + seconds
    while time.time() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                return
        except OSError:
            time.sleep(0.1)
    raise RuntimeError(f"the server did not listen on port {port} within {seconds:g} s")


async def _drive(url, lesson, presses, tid, meter, server_loop, cprofile):

    session = LightSession(url, lesson)
    await session.open()
    listener = asyncio.ensure_future(session.listen())
    # warm up (the first presses fill caches and the JIT-free paths' first allocations)
    value = session.start_value
    for i in range(5):
        value = pressed_value(i, session.start_value)
        await _press_and_wait(session, value)
    await asyncio.sleep(0.5)
    idle0 = thread_cpu(tid)
    t_idle = time.perf_counter()
    await asyncio.sleep(IDLE_SECONDS)
    idle_rate = (thread_cpu(tid) - idle0) / (time.perf_counter() - t_idle)
    prof = None
    if cprofile:
        import cProfile
        prof = cProfile.Profile()
        await _on_server(server_loop, prof.enable)
    spent0 = dict(meter.spent)
    cpu0, t0 = thread_cpu(tid), time.perf_counter()
    lat = []
    for i in range(presses):
        value = pressed_value(i + 5, session.start_value)
        t_press = time.perf_counter()
        await _press_and_wait(session, value)
        lat.append((time.perf_counter() - t_press) * 1e3)
        await asyncio.sleep(max(0.0, t_press + PERIOD - time.perf_counter()))
    await asyncio.sleep(0.3)          # the release callbacks of the last press
    wall = time.perf_counter() - t0
    cpu = thread_cpu(tid) - cpu0
    if prof is not None:
        await _on_server(server_loop, prof.disable)
    listener.cancel()
    await session.close()
    per = 1e3 / presses
    out = {"presses": presses, "lesson": lesson,
           "server total": (cpu - idle_rate * wall) * per,
           "engine": (meter.spent["engine"] - spent0["engine"]) * per,
           "PNG encoding": (meter.spent["png"] - spent0["png"]) * per,
           "idle ms/s": idle_rate * 1e3, "latency p50": statistics.median(lat),
           "load": os.getloadavg()[0]}
    out["Panel/Bokeh"] = out["server total"] - out["engine"] - out["PNG encoding"]
    if prof is not None:
        out["cprofile"] = _top(prof, cprofile, presses)
    return out


async def _on_server(server_loop, fn):
    """Run ``fn`` on the server's thread (cProfile profiles the thread that enables it)."""
    loop = asyncio.get_running_loop()
    done = loop.create_future()

    def run():
        fn()
        loop.call_soon_threadsafe(done.set_result, None)

    server_loop.call_soon_threadsafe(run)
    await done


async def _press_and_wait(session, value, timeout: float = 5.0):
    n = len(session.log.images)
    await session.press(value)
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        if any(round(ks, 4) == round(value, 4) for _, ks, _ in session.log.images[n:]):
            return
        await asyncio.sleep(0.002)
    raise RuntimeError(f"the press to k_s = {value} was not answered within {timeout} s")


def _top(prof, count: int, presses: int) -> list[tuple[str, float]]:
    import pstats

    stats = pstats.Stats(prof).stats
    rows = sorted(((v[3], f"{os.path.basename(f)}:{line} {name}")
                   for (f, line, name), v in stats.items()), reverse=True)
    return [(name, t * 1e3 / presses) for t, name in rows[:count]]


def print_profile(out: dict) -> None:
    print(f"server CPU per k_s press, lesson {out['lesson']}, {out['presses']} presses "
          f"(CPU time of the server thread; 1-min load {out['load']:.2f}):")
    for key in ("server total", "engine", "PNG encoding", "Panel/Bokeh"):
        print(f"  {key:<14} {out[key]:6.1f} ms")
    print(f"  (idle server thread {out['idle ms/s']:.2f} ms per s, subtracted; press to image "
          f"p50 {out['latency p50']:.1f} ms wall)")
    for name, ms in out.get("cprofile", []):
        print(f"    {ms:7.2f} ms  {name}")
