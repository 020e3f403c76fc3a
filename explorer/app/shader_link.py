"""Lesson 14's shader in the page's address, and what a shader printed, made safe for the page.

The address key ``shader`` holds either a preset's name (``shader=toon``) or the code itself,
compressed and base64url-encoded after ``z:`` (``shader=z:eJzL...``). The code is untrusted
text: decoding bounds every step before it is taken (the encoded length, the decompressed
length, strict UTF-8, no NUL), and the result only ever runs in the visitor's sandbox (or not
at all with ``--no-user-code``). A shader longer than ``LINK_SOURCE_BYTES`` is not put in the
address (the page says so and offers the download instead).

``output_html(text, dropped)`` shows what a shader printed since its Run: escaped, the last
``OUTPUT_LINES`` lines and at most ``OUTPUT_CHARS`` characters of them.
"""
from __future__ import annotations

import base64
import binascii
import html
import zlib

from explorer.shaders import PRESETS, preset_source

#: The longest shader source (UTF-8 bytes) written into the address.
LINK_SOURCE_BYTES = 8000
#: The longest ``shader=`` value accepted from an address (an encoded 8000-byte shader is far
#: shorter; this bounds the work before anything is decoded).
LINK_CHARS = 12000
#: The longest shader source the editor takes (typed, opened from a file or from a link).
SOURCE_BYTES = 64_000
#: What is shown of a shader's print() output.
OUTPUT_LINES = 30
OUTPUT_CHARS = 3000
PREFIX = "z:"


class LinkError(ValueError):
    """An address's ``shader=`` value that cannot be used (the message says why)."""


def encode(source: str) -> str | None:
    """The ``shader=`` value for ``source``: a preset's name if it is one, else ``z:`` and the
    compressed code; None if the code is longer than ``LINK_SOURCE_BYTES``."""
    name = preset_name(source)
    if name is not None:
        return name
    raw = source.encode("utf-8")
    if len(raw) > LINK_SOURCE_BYTES:
        return None
    return PREFIX + base64.urlsafe_b64encode(zlib.compress(raw, 9)).decode("ascii").rstrip("=")


def decode(value: str) -> str:
    """The shader source a ``shader=`` value stands for (LinkError naming the problem)."""
    if not isinstance(value, str) or not value:
        raise LinkError("shader= is empty")
    if len(value) > LINK_CHARS:
        raise LinkError(f"shader= is {len(value)} characters long, at most {LINK_CHARS}")
    if value in PRESETS:
        return preset_source(value)
    if not value.startswith(PREFIX):
        raise LinkError(f"shader={value[:40]!r} is neither a preset ({', '.join(PRESETS)}) nor "
                        f"an encoded shader (z:...)")
    body = value[len(PREFIX):]
    try:
        packed = base64.urlsafe_b64decode(body + "=" * (-len(body) % 4))
        inflate = zlib.decompressobj()
        raw = inflate.decompress(packed, LINK_SOURCE_BYTES + 1)
    except (binascii.Error, ValueError, zlib.error):
        raise LinkError("shader= is not a valid encoded shader (damaged link?)") from None
    if len(raw) > LINK_SOURCE_BYTES or inflate.unconsumed_tail:
        raise LinkError(f"shader= decodes to more than {LINK_SOURCE_BYTES} bytes")
    if not inflate.eof:
        raise LinkError("shader= is cut off (incomplete link?)")
    try:
        source = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise LinkError("shader= does not decode to UTF-8 text") from None
    if "\x00" in source:
        raise LinkError("shader= contains a NUL character")
    return source


def preset_name(source: str) -> str | None:
    """The preset whose file ``source`` is exactly, or None."""
    return next((n for n in PRESETS if preset_source(n) == source), None)


def check_source(source: str) -> str:
    """``source`` if the editor may take it (ValueError otherwise)."""
    if len(source.encode("utf-8", "replace")) > SOURCE_BYTES:
        raise ValueError(f"the shader is longer than {SOURCE_BYTES // 1000} kB")
    if "\x00" in source:
        raise ValueError("the shader contains a NUL character")
    return source


def output_html(text: str, dropped: int = 0) -> str:
    """What a shader's print() output shows in the page ("" if it printed nothing)."""
    if not text and not dropped:
        return ""
    lines = text.splitlines()
    shown = "\n".join(lines[-OUTPUT_LINES:])
    cut = len(lines) > OUTPUT_LINES
    if len(shown) > OUTPUT_CHARS:
        shown, cut = shown[-OUTPUT_CHARS:], True
    notes = []
    if cut:
        notes.append(f"the last {min(len(lines), OUTPUT_LINES)} lines of {len(lines)}"
                     if len(lines) > OUTPUT_LINES else f"the last {OUTPUT_CHARS} characters")
    if dropped:
        notes.append(f"{dropped} more bytes were printed and not kept")
    head = "print() output since the last Run" + (f" ({'; '.join(notes)})" if notes else "")
    return (f"<div class='pe-shader-output'><b>{html.escape(head)}:</b>"
            f"<pre style='max-height:12em;overflow:auto;margin:2px 0;background:#f6f6f6;"
            f"padding:4px;white-space:pre-wrap'>{html.escape(shown)}</pre></div>")
