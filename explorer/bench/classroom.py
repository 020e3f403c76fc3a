"""A class at once: K sessions against one ``explorer serve``, each pressing k_s every 400 ms.

    python -m explorer.bench.classroom --sessions 6 --seconds 30            # light clients
    python -m explorer.bench.classroom --sessions 6 --browser               # + one real Chromium
    python -m explorer.bench.classroom --sessions 6 --num-procs 2 --repeats 3 --out report.md
    python -m explorer.bench.classroom --profile             # server CPU per press, split

``--profile`` measures where one press's server CPU goes (engine, PNG encoding, Panel/Bokeh):
``explorer/bench/press.py``. Otherwise it starts the server as a user does (``explorer serve
--address 127.0.0.1 --port P [--num-procs N]``, a separate process) unless ``--url`` names a
running one, then drives it:

- **Light clients** (``LightSession``): each is one Bokeh session opened over the websocket
  the browser uses, speaking Bokeh's protocol (ACK, PULL-DOC-REQ, PATCH-DOC; JSON frames), so a
  session costs the server exactly what a browser's does, but almost nothing on the client side
  (on 2 cores, K real browsers would take the CPU the server needs). A "key press" is the
  PATCH-DOCs a browser sends for one ArrowRight on the slider: ``value`` and ``value_throttled``
  of the k_s slider's model, in two messages, as Chromium sends them (``--browser`` records
  the frames the page sends for one press). The session then waits for the image's new ``src``.
- **One real browser** (``--browser``, ``browser.py``): Debian's Chromium through
  Playwright, pressing ArrowRight/ArrowLeft on the same slider at the same pace; the page
  records each ``keydown`` and, for each image, the animation frame after its ``load`` and the
  k_s of the status line sent with it; presses are matched with images as for the light
  clients. Run beside the light clients, it shows whether their figure is what a student sees.

What is found in the served page (from the app's own CSS classes): the k_s slider
(``pe-ks``), the final image (``pe-final``: a ReactiveHTML whose data model has ``src``) and the
status line (``pe-status``: its ``data-params`` JSON carries the ``ks`` the image was rendered
with, which tells which press an image answers).

Per press: latency = send (or keydown) to the arrival of the first image rendered with that
press's value or a later press's value of the same session (a later value means Panel merged
queued changes: "coalesced", which a user does not see as a loss). A press is **lost** if no
image with its value or a later one arrives within ``TIMEOUT`` (5 s): the page shows a stale
picture. "Ended stale": sessions whose last image is not the last value pressed, ``TIMEOUT``
after the last press. Memory per session: the server's resident memory (all its processes) after
the run minus before the sessions opened, divided by K. CPU: the server's user+system seconds
over the run's wall time, and per press counted from the moment every session is open.
"""
from __future__ import annotations

import argparse
import asyncio
import datetime
import json
import os
import platform
import statistics
import sys
import threading
import time
from pathlib import Path

from .procstat import cpu_seconds, rss_bytes
from .session import HIGH, LESSON, LOW, STEP, LightSession, Server, SessionLog, pressed_value

PERIOD = 0.4          # seconds between two presses of one session
TIMEOUT = 5.0         # a press not answered (by its value or a later one) within this is lost


async def _drive(session: LightSession, t_start: float, seconds: float, period: float):
    listener = asyncio.ensure_future(session.listen())
    i = 0
    while True:
        t = t_start + i * period
        if t - t_start >= seconds:
            break
        await asyncio.sleep(max(0.0, t - time.perf_counter()))
        await session.press(pressed_value(i, session.start_value))
        i += 1
    # let the last press be answered (then every earlier one is answered or coalesced)
    deadline = time.perf_counter() + TIMEOUT
    last_t, last_v = session.log.presses[-1] if session.log.presses else (0.0, None)
    while time.perf_counter() < deadline and not any(
            t >= last_t and round(ks, 4) == round(last_v, 4) for t, ks, _ in session.log.images):
        await asyncio.sleep(0.02)
    listener.cancel()
    await session.close()


async def run_light(url: str, sessions: int, seconds: float, period: float = PERIOD,
                    lesson: str = LESSON, on_open=None) -> list[SessionLog]:
    """Open ``sessions`` light sessions, then each presses every ``period`` s for ``seconds``
    (starts staggered evenly over one period, like students who do not press in step)."""
    clients = [LightSession(url, lesson) for _ in range(sessions)]
    for c in clients:              # one after the other, as a class arrives
        await c.open()
    if on_open is not None:
        on_open()
    t0 = time.perf_counter() + 0.5
    await asyncio.gather(*(_drive(c, t0 + k * period / max(sessions, 1), seconds, period)
                           for k, c in enumerate(clients)))
    return [c.log for c in clients]


def analyse(log: SessionLog) -> dict:
    """Latency of each press (ms) and the presses lost / coalesced (see the module doc)."""
    lat, lost, coalesced = [], 0, 0
    images = sorted(log.images)
    for i, (t_send, _) in enumerate(log.presses):
        later = {round(v, 4) for _, v in log.presses[i:i + 12]}
        answer = next(((t, ks) for t, ks, _ in images
                       if t >= t_send and round(ks, 4) in later), None)
        if answer is None or answer[0] - t_send > TIMEOUT:
            lost += 1
            continue
        if round(answer[1], 4) != round(log.presses[i][1], 4):
            coalesced += 1
        lat.append((answer[0] - t_send) * 1e3)
    render_ms = [ms for _, _, ms in images if ms is not None]
    final_ok = bool(images and log.presses
                    and round(images[-1][1], 4) == round(log.presses[-1][1], 4))
    return {"latency": lat, "lost": lost, "coalesced": coalesced, "presses": len(log.presses),
            "render_ms": render_ms, "errors": list(log.errors), "final_ok": final_ok}


# -- a run, and the report ---------------------------------------------------------------------
def pct(values, q):
    if not values:
        return float("nan")
    s = sorted(values)
    return s[min(len(s) - 1, max(0, int(round(q / 100 * (len(s) - 1)))))]


def one_run(sessions: int, seconds: float, num_procs: int = 1, url: str | None = None,
            browser: bool = False, lesson: str = LESSON) -> dict:
    """One run: a fresh server (unless ``url``), ``sessions`` light sessions (one of them a real
    browser with ``browser``); returns the figures."""
    from contextlib import nullcontext

    server = Server(num_procs) if url is None else None
    with (server or nullcontext()):
        base = url or server.url
        pids = server.pids if server else []
        before = rss_bytes(pids)
        result = {}
        ready, go = threading.Event(), threading.Event()
        thread = None
        if browser:
            def run_browser():
                from explorer.bench.browser import browser_session

                try:
                    got = browser_session(base, seconds, PERIOD, lesson, ready=ready, go=go,
                                          pace=(STEP, LOW, HIGH, TIMEOUT))
                    result["browser"] = {"log": SessionLog(presses=got["presses"],
                                                           images=got["images"]),
                                         "presses": got["count"], "sent": got["sent"]}
                except Exception as exc:  # report, do not hang the light clients
                    result["browser_error"] = f"{type(exc).__name__}: {exc}"
                    ready.set()

            thread = threading.Thread(target=run_browser, daemon=True)
            thread.start()
            ready.wait(120)
        light = sessions - (1 if browser else 0)
        cpu0, wall0 = cpu_seconds(pids), time.perf_counter()
        opened = {}

        def on_open():
            opened["rss"] = rss_bytes(pids)
            opened["cpu"] = cpu_seconds(server.pids if server else [])
            go.set()

        logs = asyncio.run(run_light(base, light, seconds, lesson=lesson, on_open=on_open)) \
            if light else []
        if not light:
            go.set()
        if thread is not None:
            thread.join(seconds + 120)
        wall = time.perf_counter() - wall0
        # processes the server started meanwhile (the engine's worker) count from their start
        end_pids = server.pids if server else []
        cpu = cpu_seconds(end_pids) - cpu0
        after = rss_bytes(end_pids)
        pids_n = len(pids)
    per = [analyse(log) for log in logs]
    lat = [x for a in per for x in a["latency"]]
    out = {
        "sessions": sessions, "light": light, "seconds": seconds, "num_procs": num_procs,
        "processes": pids_n,
        "presses": sum(a["presses"] for a in per), "lost": sum(a["lost"] for a in per),
        "coalesced": sum(a["coalesced"] for a in per),
        "final_wrong": sum(not a["final_ok"] for a in per), "errors": [e for a in per
                                                                   for e in a["errors"]],
        "p50": pct(lat, 50), "p95": pct(lat, 95), "max": max(lat) if lat else float("nan"),
        "render_ms": statistics.median([m for a in per for m in a["render_ms"]] or [0]),
        "rss_before": before, "rss_after": after, "rss_opened": opened.get("rss", after),
        "mem_per_session": (after - before) / sessions if pids and sessions else float("nan"),
        "server_cpu": cpu / wall if pids else float("nan"),
        # (from the moment every session is open: building a page is not a press)
        "cpu_per_press": ((cpu + cpu0 - opened.get("cpu", cpu0)) * 1e3
                          / max(1, sum(a["presses"] for a in per)) if pids else float("nan")),
        "load": os.getloadavg()[0],
    }
    if "browser" in result:
        b = result["browser"]
        a = analyse(b["log"])
        out["browser"] = {"p50": pct(a["latency"], 50), "p95": pct(a["latency"], 95),
                          "n": len(a["latency"]), "presses": b["presses"], "lost": a["lost"],
                          "final_ok": a["final_ok"], "sent": b["sent"][:4]}
    if "browser_error" in result:
        out["browser_error"] = result["browser_error"]
    return out


def _fmt(runs: list[dict], key: str, scale=1.0, digits=0) -> str:
    vals = [r[key] * scale for r in runs]
    med = statistics.median(vals)
    return f"{med:.{digits}f}" + (f" ({', '.join(f'{v:.{digits}f}' for v in vals)})"
                                  if len(vals) > 1 else "")


def report(groups: list[tuple[str, list[dict]]], command: str) -> str:
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [f"Command: `{command}`", "",
             f"- date: {now}; machine: {os.cpu_count()} cores, {platform.machine()}, Python "
             f"{platform.python_version()}; 1-min load average before/after each run in the "
             "table (the machine is shared)",
             f"- lesson `{LESSON}`, its default image size; each session presses k_s every "
             f"{PERIOD * 1000:.0f} ms (starts staggered over one period)",
             "- medians over the runs, each run's value in brackets", "",
             "| sessions | server processes | presses | lost | coalesced | ended stale | p50 ms | "
             "p95 ms | engine render ms | server CPU (cores) | server CPU ms per press | "
             "MB per session | load |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, runs in groups:
        lines.append(
            f"| {label} | {runs[0]['num_procs'] or 'one per core'} | "
            f"{_fmt(runs, 'presses')} | {_fmt(runs, 'lost')} | {_fmt(runs, 'coalesced')} | "
            f"{_fmt(runs, 'final_wrong')} | "
            f"{_fmt(runs, 'p50')} | {_fmt(runs, 'p95')} | {_fmt(runs, 'render_ms', 1, 1)} | "
            f"{_fmt(runs, 'server_cpu', 1, 2)} | {_fmt(runs, 'cpu_per_press', 1, 1)} | "
            f"{_fmt(runs, 'mem_per_session', 1e-6)} | "
            f"{_fmt(runs, 'load', 1, 2)} |")
    browsers = [(label, r["browser"]) for label, runs in groups for r in runs if "browser" in r]
    if browsers:
        lines += ["", "Real browser (Chromium) in the same runs, keydown to image shown:", "",
                  "| run | browser p50 ms | browser p95 ms | light p50 ms | light p95 ms | "
                  "browser presses | lost | final state right |",
                  "|---|---|---|---|---|---|---|---|"]
        for label, runs in groups:
            for r in runs:
                if "browser" in r:
                    b = r["browser"]
                    lines.append(f"| {label} | {b['p50']:.0f} | {b['p95']:.0f} | "
                                 f"{r['p50']:.0f} | {r['p95']:.0f} | {b['presses']} | "
                                 f"{b['lost']} | {'yes' if b['final_ok'] else 'NO'} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m explorer.bench.classroom",
                                 description="K sessions against one lesson-app server, each "
                                             "pressing k_s every 400 ms: key-press-to-image "
                                             "latency, lost updates, server memory per session.")
    ap.add_argument("--sessions", type=int, nargs="+", default=None,
                    help="session counts to run, e.g. --sessions 1 6 (default; --memory: 4)")
    ap.add_argument("--seconds", type=float, default=20.0,
                    help="how long each session presses (default 20)")
    ap.add_argument("--repeats", type=int, default=1, help="runs per session count (median)")
    ap.add_argument("--num-procs", type=int, default=1,
                    help="server processes (explorer serve --num-procs; default 1)")
    ap.add_argument("--browser", action="store_true",
                    help="make one of the sessions a real Chromium (Playwright)")
    ap.add_argument("--url", help="drive a running server instead of starting one "
                                  "(memory and CPU are then not measured)")
    ap.add_argument("--wait-load", type=float, metavar="LOAD",
                    help="before each run, wait (up to 2 min) until the 1-min load average is "
                         "below LOAD (a shared machine: measure when it is quiet)")
    ap.add_argument("--profile", action="store_true",
                    help="only measure the server's CPU per k_s press, split into engine, PNG "
                         "encoding and Panel/Bokeh (the app served in this process, one light "
                         "client; explorer/bench/press.py)")
    ap.add_argument("--presses", type=int, default=60, help="presses of --profile (default 60)")
    ap.add_argument("--cprofile", type=int, default=0, metavar="N",
                    help="with --profile: also list the N functions with the most cumulative "
                         "time on the server thread")
    ap.add_argument("--lesson", default=None,
                    help=f"lesson to drive (default {LESSON}; with --memory: 05 and 14)")
    ap.add_argument("--memory", action="store_true",
                    help="only measure the server's memory per session (lessons 05 and 14, or "
                         "--lesson; --sessions, default 4; explorer/bench/memory.py)")
    ap.add_argument("--out", help="also write the Markdown report to this file")
    args = ap.parse_args(argv)
    if args.profile:
        from explorer.bench.press import print_profile, profile_presses

        print_profile(profile_presses(args.presses, args.lesson or LESSON, args.cprofile))
        return 0
    if args.memory:
        from explorer.bench.memory import LESSONS, report as memory_report

        print(memory_report([args.lesson] if args.lesson else LESSONS,
                            args.sessions[0] if args.sessions else 4, args.repeats))
        return 0
    args.sessions = args.sessions or [1, 6]
    if min(args.sessions) < 1 or args.seconds <= 0 or args.repeats < 1:
        ap.error("--sessions, --seconds and --repeats must be positive")
    groups = []
    for k in args.sessions:
        runs = []
        for _ in range(args.repeats):
            if args.wait_load is not None:
                deadline = time.time() + 120
                while os.getloadavg()[0] >= args.wait_load and time.time() < deadline:
                    time.sleep(5)
            load0 = os.getloadavg()[0]
            r = one_run(k, args.seconds, args.num_procs, args.url, args.browser,
                        lesson=args.lesson or LESSON)
            r["load"] = (load0 + r["load"]) / 2
            runs.append(r)
            print(json.dumps({key: v for key, v in r.items() if key != "errors"}, default=str),
                  flush=True)
            if r["errors"]:
                print(f"server errors: {r['errors'][:3]}", file=sys.stderr)
        groups.append((str(k), runs))
    command = "python -m explorer.bench.classroom " + " ".join(argv if argv is not None
                                                            else sys.argv[1:])
    text = report(groups, command)
    print(text)
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
