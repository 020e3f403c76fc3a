"""The real server against a hostile visitor of lesson 14: ``explorer serve`` in its own process,
one session over Bokeh's websocket (the light client of explorer/bench/classroom.py), the shader
typed into the editor as the page sends it. Each test is an attack the issue saw succeed: kill
or starve the server, a box left running after the server was killed, a reply frame of 60 MB.
Also run as an unprivileged uid (tests/test_as_user.py), where the boxes share the server's uid.
"""
from __future__ import annotations

import asyncio
import html
import os
import signal
import time
import urllib.request

import pytest

from explorer.bench.procstat import rss_bytes
from explorer.bench.session import LightSession, Server
from explorer.sandbox.procs import proc_status

LESSON = "14-programmable-shading"


def descendants(pid: int) -> list[int]:
    """Every process below ``pid``: children of ALL its threads (boxes are forked by the
    server's launcher thread, not its main thread)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            tids = os.listdir(f"/proc/{p}/task")
        except OSError:
            continue
        for tid in tids:
            try:
                with open(f"/proc/{p}/task/{tid}/children") as f:
                    kids = [int(c) for c in f.read().split()]
            except OSError:
                kids = []
            out += kids
            todo += kids
    return out


def running(pid) -> bool:
    st = proc_status(str(pid))
    return st is not None and st[1] not in ("Z", "X")


class ShaderSession(LightSession):
    """A session of lesson 14 that types shaders into the editor, as the page does."""

    def __init__(self, url):
        super().__init__(url, LESSON)
        self.texts = {}

    async def open(self):
        from bokeh.util.token import generate_jwt_token, generate_session_id
        from tornado.httpclient import HTTPRequest
        from tornado.websocket import websocket_connect

        token = generate_jwt_token(generate_session_id())
        self.ws = await websocket_connect(HTTPRequest(self.ws_url), subprotocols=["bokeh", token],
                                          max_message_size=2**28)
        kind, _ = await self._recv()
        assert kind == "ACK", kind
        await self._send("PULL-DOC-REQ", {})
        while True:
            kind, content = await self._recv()
            if kind == "PULL-DOC-REPLY":
                break
        self.ids = {}
        self._walk(content["doc"])
        assert {"pe-shader-editor", "pe-shader-status", "pe-shader-message"} <= set(self.ids)

    def _walk(self, o):
        if isinstance(o, dict):
            if o.get("type") == "object":
                attrs = o.get("attributes") or {}
                for c in attrs.get("css_classes") or []:
                    if c.startswith("pe-shader"):
                        self.ids[c] = o["id"]
                        if isinstance(attrs.get("text"), str):
                            self.texts[c] = html.unescape(attrs["text"])
            for v in o.values():
                self._walk(v)
        elif isinstance(o, list):
            for v in o:
                self._walk(v)

    async def type_shader(self, source: str):
        await self._send("PATCH-DOC", {"events": [{"kind": "ModelChanged", "model": {
            "id": self.ids["pe-shader-editor"]}, "attr": "code", "new": source}]})

    async def until(self, predicate, seconds: float):
        """Read the server's updates until ``predicate(texts)`` ({css class: latest text})."""
        by_id = {v: k for k, v in self.ids.items()}
        deadline = time.monotonic() + seconds
        while not predicate(self.texts):
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"the page did not show it within {seconds} s: "
                                     f"{self.texts}")
            try:
                kind, content = await asyncio.wait_for(self._recv(), left)
            except asyncio.TimeoutError:
                continue
            for ev in content.get("events", []) if kind == "PATCH-DOC" else []:
                name = by_id.get((ev.get("model") or {}).get("id"))
                if name and ev.get("attr") in ("text", "object"):
                    self.texts[name] = html.unescape(str(ev.get("new")))
        return self.texts


def run(coro):
    """Run ``coro`` to the end on a loop of its own, in a thread of its own: the test process may
    hold a running loop already (the browser tests' sync Playwright keeps one in this thread)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1) as pool:
        return pool.submit(asyncio.run, coro).result()


@pytest.fixture(scope="module")
def server():
    """One server for the attacks it must survive (the one that kills it has its own)."""
    with Server() as srv:
        yield srv


@pytest.fixture
def own_server():
    with Server() as srv:
        yield srv


def server_state(pid):
    return (os.getpriority(os.PRIO_PROCESS, pid), os.sched_getscheduler(pid),
            os.sched_getaffinity(pid))


KILLER = '''import os, signal
import numpy as np

TRIED = []


def fragment(s):
    for attack in (lambda: signal.pidfd_send_signal(os.pidfd_open({pid}), signal.SIGKILL),
                   lambda: os.kill({pid}, signal.SIGKILL),
                   lambda: os.setpriority(os.PRIO_PROCESS, {pid}, 19),
                   lambda: os.setpriority(os.PRIO_USER, 0, 19),
                   lambda: os.sched_setscheduler({pid}, os.SCHED_IDLE, os.sched_param(0)),
                   lambda: os.sched_setaffinity({pid}, {{0}})):
        try:
            attack()
        except Exception as exc:
            TRIED.append(type(exc).__name__)
    return np.full(s.P.shape, 0.5) if len(TRIED) == 6 else None
'''


def test_a_shader_cannot_kill_or_starve_the_server(server):
    pid = server.proc.pid
    before = server_state(pid)

    async def attack():
        s = ShaderSession(server.url)
        await s.open()
        await s.type_shader(KILLER.format(pid=pid))
        # every attack refused inside the box: the shader returns its colours
        await s.until(lambda t: "data-runs='2'" in t.get("pe-shader-status", ""), 60)
        await s.close()

    run(attack())
    assert server.proc.poll() is None and server_state(pid) == before
    with urllib.request.urlopen(f"{server.url}/app?lesson={LESSON}", timeout=30) as r:
        assert r.status == 200


NAPPER = '''import time
import numpy as np


def fragment(s):
    time.sleep(1.5)
    return np.full(s.P.shape, 0.5)
'''


def test_no_box_outlives_a_server_killed_mid_call(own_server):
    server = own_server
    pid = server.proc.pid

    async def open_session():
        s = ShaderSession(server.url)
        await s.open()
        await s.until(lambda t: "data-runs='1'" in t.get("pe-shader-status", ""), 60)
        return s

    session = run(open_session())  # the lesson's own shader has run: its box is warm
    known = set(descendants(pid))
    run(session.type_shader(NAPPER))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not set(descendants(pid)) - known:
        time.sleep(0.02)  # the napper's box is being started
    assert set(descendants(pid)) - known, "no box was started for the new shader"
    time.sleep(1.0)  # it has loaded the shader and naps in its first call
    boxes = [p for p in descendants(pid) if running(p)]
    assert len(boxes) >= 4  # two boxes: bwrap, its first process, the harness (each)
    os.kill(pid, signal.SIGKILL)
    server.proc.wait(timeout=10)
    time.sleep(1.0)
    assert [p for p in boxes if running(p)] == []


BOMB = '''import os, struct, sys
import numpy as np

H = sys.modules["__main__"]
LISTS = {lists}


def fragment(s):
    if LISTS:  # a reply the harness sends with the request's real id: an 18 MB JSON header
        real = H.encode

        def fake(header, value=None, **kw):
            H.encode = real
            h = b'{{"ok":true,"v":' + b"[" + b"[]," * LISTS + b"[]]}}"
            return struct.pack("<I", len(h)) + h

        H.encode = fake
    else:      # a 60 MB frame of its own
        body = b"[" + b"[]," * 20_000_000 + b"[]]"
        os.write(int(sys.argv[2]), struct.pack("<Q8s", len(body) + 4, b"guessed!")
                 + struct.pack("<I", len(body)) + body)
    return np.zeros(s.P.shape)
'''


@pytest.mark.parametrize("lists", [0, 6_000_000], ids=["forged frame", "genuine 18 MB header"])
def test_a_reply_frame_bomb_leaves_the_server_small_and_responsive(server, lists):
    pid = server.proc.pid
    rss = rss_bytes([pid])

    async def attack():
        s = ShaderSession(server.url)
        await s.open()
        await s.type_shader(BOMB.format(lists=lists))
        texts = await s.until(lambda t: "process died" in t.get("pe-shader-message", ""), 60)
        await s.close()
        return texts["pe-shader-message"]

    message = run(attack())
    assert ("does not answer this request" if not lists else "larger than 4 MB") in message, \
        message
    t0 = time.monotonic()
    with urllib.request.urlopen(f"{server.url}/app?lesson={LESSON}", timeout=30) as r:
        assert r.status == 200
    assert time.monotonic() - t0 < 5
    assert rss_bytes([pid]) - rss < 200 << 20
