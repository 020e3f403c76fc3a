"""One request to a child and its reply, within a deadline, bounded before anything is parsed.

The parent writes the request and reads the reply, the child's output and its refusal log with
``poll`` on non-blocking pipes (no reader thread an escaped process could hold). The reply's head
(``wire.HEAD``: its length and the request's id) is checked first: a length over the limit or an
id that is not this request's ends the child without reading further; only then is the body
read (into a buffer of exactly that size) and decoded (``wire.decode`` bounds the JSON header in
bytes and in values before parsing it). Anything malformed ends the child: its next call starts
a fresh one. A call that uses more than ``SandboxLimits.demote_after`` seconds of CPU (checked
every ``CHECK_CPU`` seconds while it runs) drops the box to the lowest CPU priority
(``Child.demote``), so that it cannot slow other boxes or the server. CPU, not wall time: a
call that is merely slow because the machine is busy keeps its priority.
"""
from __future__ import annotations

import os
import select
import time

from . import wire
from .errors import SandboxCrashed, SandboxTimeout

#: Seconds between two looks at a running call's CPU time.
CHECK_CPU = 0.1


class Problem(Exception):
    """The reply broke the protocol (``eof``: the child's end closed)."""

    def __init__(self, text, eof=False, forged=False):
        super().__init__(text)
        self.text, self.eof, self.forged = text, eof, forged


class Exchange:
    """Send ``payload`` (a whole message) to ``child`` and return the decoded reply whose head
    carries ``ident``, within ``timeout`` seconds; at most ``limit`` bytes of reply body."""

    def __init__(self, box, child, payload: bytes, ident: bytes, timeout: float, phase: str,
                 limit: int):
        self.box, self.child, self.ident, self.phase = box, child, ident, phase
        self.timeout, self.limit = timeout, limit
        self.view = memoryview(payload)
        self.head = bytearray()
        self.body = None
        self.got = 0

    def run(self):
        """(header, value) of the reply; SandboxTimeout/SandboxCrashed (the child stopped)."""
        box, child = self.box, self.child
        deadline = time.monotonic() + self.timeout
        watch = bool(box.limits.demote_after) and self.phase != "start" and not child.demoted
        demote_at = time.monotonic() + CHECK_CPU if watch else None
        poller = select.poll()
        poller.register(child.resp, select.POLLIN)
        poller.register(child.out, select.POLLIN)
        if child.log_open:
            poller.register(child.log, select.POLLIN)
        if self.view:
            poller.register(child.req, select.POLLOUT)
        try:
            while True:
                now = time.monotonic()
                if now >= deadline:
                    raise SandboxTimeout(self.timeout, "import" if self.phase == "start"
                                         else self.phase)
                if demote_at is not None and now >= demote_at:
                    demote_at = now + CHECK_CPU
                    if child.cpu_seconds() - child.cpu_before > box.limits.demote_after:
                        child.demote()
                        demote_at = None
                wake = deadline if demote_at is None else min(deadline, demote_at)
                try:
                    events = poller.poll(max(1, int((wake - now) * 1000)))
                except InterruptedError:
                    continue
                for fd, _ in events:
                    reply = self._event(fd, poller)
                    if reply is not None:
                        return reply
        except SandboxTimeout:
            box.stop()
            raise
        except Problem as p:
            if p.forged:
                box.forged_replies += 1
            crash = (box.describe_exit(child, self.phase) if p.eof else
                     SandboxCrashed(p.text, None, self.phase))
            box.stop()
            raise crash from None

    def _event(self, fd, poller):
        child = self.child
        if fd == child.req:
            try:
                self.view = self.view[os.write(fd, self.view[:1 << 20]):]
            except BlockingIOError:
                return None
            except OSError:  # the child closed its end: it died
                self.view = memoryview(b"")
            if not self.view:
                poller.unregister(fd)
        elif fd == child.log:
            self.box.read_log(child)
            if not child.log_open:
                poller.unregister(fd)
        elif fd == child.out:
            try:
                chunk = os.read(fd, 1 << 16)
            except BlockingIOError:
                return None
            if chunk:
                self.box.keep_output(chunk)
            else:
                poller.unregister(fd)
        else:
            return self._read_reply(fd)
        return None

    def _read_reply(self, fd):
        try:
            if self.body is None:
                chunk = os.read(fd, wire.HEAD.size - len(self.head))
                if not chunk:
                    raise Problem("eof", eof=True)
                self.head += chunk
                if len(self.head) == wire.HEAD.size:
                    n, ident, flags = wire.HEAD.unpack(self.head)
                    if ident != self.ident:
                        raise Problem("a reply that does not answer this request (written by "
                                      "the user code itself?)", forged=True)
                    if n > self.limit:
                        raise Problem(f"the reply is larger than the limit of "
                                      f"{self.limit >> 20} MB")
                    self.body = bytearray(n)
                    self.child.pinned = flags & 3
            elif self.got < len(self.body):
                k = os.readv(fd, [memoryview(self.body)[self.got:]])
                if not k:
                    raise Problem("eof", eof=True)
                self.got += k
        except BlockingIOError:
            return None
        except OSError as exc:
            raise Problem(f"reading the reply failed: {exc}") from None
        if self.body is None or self.got < len(self.body):
            return None
        self.box.read_log(self.child)  # lines written before the reply
        self.box.drain_output(self.child)
        try:
            return wire.decode(self.body, shm=self.child.reply_region if self.child.map else None)
        except Exception as exc:  # noqa: BLE001 — WireError, or anything a crafted frame causes
            raise Problem(f"the reply is garbled: {str(exc)[:300]}") from None
