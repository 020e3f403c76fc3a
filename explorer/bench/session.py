"""The class benchmarks' two ends: ``explorer serve`` started as a user does (``Server``, ready
when /app answers) and a light client (``LightSession``: one Bokeh session of the app opened
over the websocket the browser uses, speaking Bokeh's protocol, so that it costs the server
exactly what a browser's session does and almost nothing on the client side). What a "press"
sends and how an image is recognised: ``explorer.bench.classroom``'s docstring."""
from __future__ import annotations

import asyncio
import html
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from .procstat import process_tree

LESSON = "05-phong-shading"
STEP = 0.01           # one ArrowRight on the k_s slider (its step)
LOW, HIGH = 0.30, 0.70  # the pressed values go up and down between these


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def pressed_value(i: int, start: float) -> float:
    """The slider's value after press i (0-based) of a session starting at ``start``: a
    triangle wave of STEP steps between LOW and HIGH, so consecutive values always differ."""
    span = round((HIGH - LOW) / STEP)
    k = round((start - LOW) / STEP) + i + 1
    k %= 2 * span
    return round(LOW + STEP * (k if k <= span else 2 * span - k), 4)


# -- the server ------------------------------------------------------------------------------
def wait_for_app(url: str, lesson: str = LESSON, seconds: float = 90.0, proc=None) -> None:
    """Wait until ``url``/app answers (that first request also imports and warms up the app,
    as a first visitor would); RuntimeError after ``seconds`` or if ``proc`` exits."""
    deadline = time.time() + seconds
    while time.time() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError("the server exited: " + proc.stdout.read().decode(
                errors="replace")[-2000:])
        try:
            with urllib.request.urlopen(f"{url}/app?lesson={lesson}", timeout=30) as r:
                r.read()
            return
        except OSError:
            time.sleep(0.3)
    raise RuntimeError(f"the server did not answer at /app within {seconds:g} s")


class Server:
    """``explorer serve`` in a child process (its own process group), ready when /app answers
    (that first request also imports and warms up the app, as a first visitor would)."""

    def __init__(self, num_procs: int = 1, port: int | None = None):
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.num_procs = num_procs
        self.proc = None

    def __enter__(self) -> "Server":
        root = Path(__file__).resolve().parents[2]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH")) if p)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "explorer.cli", "serve", "--address", "127.0.0.1",
             "--port", str(self.port), "--num-procs", str(self.num_procs)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        try:
            # one request per server process: each imports the app on its first session
            for _ in range(max(1, self.num_procs)):
                wait_for_app(self.url, LESSON, 90.0, self.proc)
        except RuntimeError:
            self.__exit__()
            raise
        return self

    @property
    def pids(self) -> list[int]:
        return process_tree(self.proc.pid)

    def __exit__(self, *exc):
        if self.proc and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()


# -- a light client: one Bokeh session over the websocket ------------------------------------
class ProtocolError(RuntimeError):
    pass


@dataclass
class SessionLog:
    presses: list = field(default_factory=list)   # (t_send, value)
    images: list = field(default_factory=list)    # (t_arrive, ks, render_ms)
    errors: list = field(default_factory=list)


def _find_models(doc) -> dict:
    """{"slider", "image_data", "status"}: model ids in a PULL-DOC-REPLY's document."""
    ids = {}

    def walk(o):
        if isinstance(o, dict):
            if o.get("type") == "object":
                attrs = o.get("attributes", {})
                classes = attrs.get("css_classes") or []
                if "pe-ks" in classes and "start" in attrs:
                    ids["slider"] = o["id"]
                if "pe-final" in classes and isinstance(attrs.get("data"), dict):
                    ids["image_data"] = attrs["data"]["id"]
                if "pe-status" in classes:
                    ids["status"] = o["id"]
                    ids["status_text"] = attrs.get("text", "")
                if "pe-ks" in classes and "value" in attrs:
                    ids["ks"] = attrs["value"]
            for v in o.values():
                walk(v)
        elif isinstance(o, list):
            for v in o:
                walk(v)

    walk(doc)
    missing = {"slider", "image_data", "status"} - set(ids)
    if missing:
        raise ProtocolError(f"the served page has no {', '.join(sorted(missing))} (looked for "
                            "the CSS classes pe-ks, pe-final, pe-status)")
    return ids


_PARAMS = re.compile(r"data-params='([^']*)'")
_RENDER_MS = re.compile(r"render ([0-9.]+) ms")


def status_params(text: str) -> tuple[dict, float | None]:
    """(params, render ms) from the status line's HTML (as the server sends it: escaped)."""
    text = html.unescape(text)
    m = _PARAMS.search(text)
    if not m:
        raise ProtocolError("the status line has no data-params")
    ms = _RENDER_MS.search(text)
    return json.loads(html.unescape(m.group(1))), (float(ms.group(1)) if ms else None)


class LightSession:
    """One session of the app, driven over Bokeh's websocket protocol (no browser)."""

    def __init__(self, url: str, lesson: str = LESSON):
        self.ws_url = url.replace("http://", "ws://").rstrip("/") + f"/app/ws?lesson={lesson}"
        self.log = SessionLog()
        self.ws = None

    async def _recv(self):
        frames = []
        header = json.loads(await self._frame())
        frames.append(header)
        await self._frame()                       # metadata
        content = json.loads(await self._frame())
        for _ in range(header.get("num_buffers", 0)):
            await self._frame()                   # buffer header
            await self._frame()                   # buffer payload
        return header["msgtype"], content

    async def _frame(self):
        msg = await self.ws.read_message()
        if msg is None:
            raise ProtocolError("the server closed the websocket")
        return msg

    async def _send(self, msgtype: str, content: dict) -> None:
        header = {"msgid": uuid.uuid4().hex, "msgtype": msgtype}
        await self.ws.write_message(json.dumps(header))
        await self.ws.write_message("{}")
        await self.ws.write_message(json.dumps(content))

    async def open(self) -> None:
        from bokeh.util.token import generate_jwt_token, generate_session_id
        from tornado.httpclient import HTTPRequest
        from tornado.websocket import websocket_connect

        token = generate_jwt_token(generate_session_id())
        self.ws = await websocket_connect(HTTPRequest(self.ws_url), subprotocols=["bokeh", token],
                                          max_message_size=2**28)
        # Like a browser (Chromium sets TCP_NODELAY on its sockets): without it, each press's
        # three small frames wait for the server's delayed ACK (Nagle), +20-40 ms per press.
        self.ws.protocol.set_nodelay(True)
        kind, _ = await self._recv()
        if kind != "ACK":
            raise ProtocolError(f"expected ACK, got {kind}")
        await self._send("PULL-DOC-REQ", {})
        while True:
            kind, content = await self._recv()
            if kind == "PULL-DOC-REPLY":
                break
        self.ids = _find_models(content["doc"])
        params, _ = status_params(self.ids["status_text"])
        self.start_value = float(params["ks"])

    async def press(self, value: float) -> None:
        """What one ArrowRight/ArrowLeft on the slider sends (as Chromium does: two PATCH-DOC
        messages, ``value`` then ``value_throttled``)."""
        sid = self.ids["slider"]
        self.log.presses.append((time.perf_counter(), value))
        for attr in ("value", "value_throttled"):
            await self._send("PATCH-DOC", {"events": [
                {"kind": "ModelChanged", "model": {"id": sid}, "attr": attr, "new": value}]})

    async def listen(self) -> None:
        """Record every new image: its arrival time and (from the status line sent with it)
        the k_s it was rendered with."""
        last_src = None
        while True:
            try:
                kind, content = await self._recv()
            except (ProtocolError, asyncio.CancelledError):
                return
            if kind == "ERROR":
                self.log.errors.append(content.get("text", "error"))
                continue
            if kind != "PATCH-DOC":
                continue
            for ev in content.get("events", []):
                model = (ev.get("model") or {}).get("id")
                if model == self.ids["image_data"] and ev.get("attr") == "src":
                    last_src = time.perf_counter()
                elif model == self.ids["status"] and ev.get("attr") == "text":
                    params, ms = status_params(ev["new"])
                    t = last_src if last_src is not None else time.perf_counter()
                    self.log.images.append((t, float(params["ks"]), ms))
                    last_src = None

    async def close(self) -> None:
        if self.ws is not None:
            self.ws.close()
