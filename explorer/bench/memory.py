"""Memory per student: K sessions of one lesson against one ``explorer serve``.

    python -m explorer.bench.classroom --memory                          # lessons 05 and 14, K = 4
    python -m explorer.bench.classroom --memory --lesson 14-programmable-shading --sessions 6

Starts the server as a user does (``session.Server``), opens K light sessions of the lesson
(``session.LightSession``: what a browser's session costs the server), waits until each has
shown its picture (lesson 14: until its shader's first image, i.e. its sandbox is running), and
reports the resident memory (Linux ``VmRSS``) per session of

- **the server process** (the session's scene, frame, widgets and Bokeh models; for lesson 14
  also the editor), and within it, for lesson 14, **the sandbox's share**: the shared-memory
  region each box maps into the server to pass the site arrays (``memfd:explorer-sandbox``
  mappings, read from ``/proc/PID/smaps``), and
- **the sandboxes** (lesson 14: each student's box, a child process of the server —
  ``explorer.sandbox``), counted apart.

"What the server holds per student" is the server process's figure minus the sandbox's share.

Figures are medians over ``--repeats`` runs, with the 1-minute load beside them.
"""
from __future__ import annotations

import asyncio
import os
import statistics
import time

from .procstat import mapped_rss, rss_bytes
from .session import LightSession, Server

LESSONS = ("05-phong-shading", "14-programmable-shading")
SETTLE = 2.0          # seconds of quiet before memory is read (renders finished)


async def _open(url, lesson, sessions):
    clients = []
    for _ in range(sessions):
        c = LightSession(url, lesson)
        await c.open()
        c.shader_images = 0
        clients.append(c)
    return clients


async def _wait_shader(clients, seconds=60.0):
    """Read every session's messages until each has received its shader's first image."""
    async def one(c):
        t0 = time.perf_counter()
        while c.shader_images == 0 and time.perf_counter() - t0 < seconds:
            try:
                kind, content = await asyncio.wait_for(c._recv(), 5)
            except asyncio.TimeoutError:
                continue
            if kind == "PATCH-DOC" and "pe-shader-status-line" in str(content):
                c.shader_images += 1
    await asyncio.gather(*(one(c) for c in clients))


def measure(lesson: str, sessions: int) -> dict:
    """One run: MB per session in the server process and in its child processes."""
    with Server() as server:
        main = [server.proc.pid]
        time.sleep(SETTLE)
        base_main = rss_bytes(main)
        base_children = rss_bytes(server.pids[1:])

        async def run():
            clients = await _open(server.url, lesson, sessions)
            if lesson.startswith("14"):
                await _wait_shader(clients)
            await asyncio.sleep(SETTLE)
            out = (rss_bytes(main), rss_bytes(server.pids[1:]), len(server.pids) - 1,
                   mapped_rss(main[0], "explorer-sandbox"))
            for c in clients:
                await c.close()
            return out

        rss_main, rss_children, children, shared = asyncio.run(run())
    return {"lesson": lesson, "sessions": sessions, "children": children,
            "server_mb": (rss_main - base_main) / sessions / 1e6,
            "shared_mb": shared / sessions / 1e6,
            "held_mb": (rss_main - base_main - shared) / sessions / 1e6,
            "sandbox_mb": (rss_children - base_children) / sessions / 1e6,
            "load": os.getloadavg()[0]}


def report(lessons, sessions: int, repeats: int) -> str:
    lines = [f"memory per session (resident MB), {sessions} sessions, median of {repeats} "
             f"run(s):", "",
             "| lesson | server process | of which the sandbox's shared region | held by the "
             "server per student | sandbox processes | child processes | load |",
             "|---|---|---|---|---|---|---|"]
    for lesson in lessons:
        runs = [measure(lesson, sessions) for _ in range(repeats)]
        med = {k: statistics.median(r[k] for r in runs)
               for k in ("server_mb", "shared_mb", "held_mb", "sandbox_mb", "load")}
        lines.append(f"| {lesson} | {med['server_mb']:.0f} | {med['shared_mb']:.0f} | "
                     f"**{med['held_mb']:.0f}** | {med['sandbox_mb']:.0f} | "
                     f"{runs[0]['children']} | {med['load']:.2f} |")
    return "\n".join(lines) + "\n"
