"""Student-provided text in the feedback: escaped, bounded, never able to fake the grader.

Everything a submission controls — exception messages, tracebacks, what it printed, its file
name — reaches results.json / results.md only through these functions:

- ``md(text, limit)``: inline Markdown: HTML special characters become entities and the
  Markdown characters that work inside a line are backslash-escaped, so no link, image,
  emphasis, code span, table cell or raw HTML can be formed; newlines become spaces (so no
  block can start); control and bidi-override characters are dropped.
- ``code_block(text, limit)``: a fenced code block whose fence is longer than any run of
  backticks (or tildes) inside, so the text cannot close it; HTML special characters become
  entities as well, for renderers that do not treat code as literal.
- ``clip(text, limit)``: truncation with a note saying how much was left out.
"""
from __future__ import annotations

import re

_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f\u202a-\u202e\u2066-\u2069]")
# Inline text never starts a line (it always follows the grader's own words), so list, heading
# and block-quote markers cannot form: what is left to neutralise is emphasis, code spans,
# links/images, table cells, strikethrough and raw HTML (entities, above).
_MD_SPECIAL = re.compile(r"([\\`*_\[\]!|~])")
_SCHEME = re.compile(r"(?i)\b([a-z][a-z0-9+.-]{1,20}(?=://)|mailto|javascript|data|vbscript):")
_WWW = re.compile(r"(?i)\b(www)\.")


def clip(text: str, limit: int) -> str:
    text = str(text)
    if len(text) <= limit:
        return text
    return text[:limit] + f" … [{len(text) - limit} more characters not shown]"


def _html(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;") \
               .replace('"', "&quot;")


def md(text, limit: int = 2000) -> str:
    """``text`` as inert inline Markdown (one line, at most ``limit`` characters of it)."""
    text = _CONTROL.sub("", clip(str(text), limit)).replace("\r", " ").replace("\n", " ")
    text = _MD_SPECIAL.sub(r"\\\1", _html(text))
    # no autolinks either (GFM turns a bare http://... or www.... into a link)
    text = _SCHEME.sub(lambda m: m.group(1) + "\\:", text)
    return _WWW.sub(lambda m: m.group(1) + "\\.", text)


def code_block(text, limit: int = 4000) -> str:
    """``text`` in a fenced code block it cannot break out of."""
    text = _CONTROL.sub("", clip(str(text), limit)).replace("\r", "")
    longest = max((len(m) for m in re.findall(r"`+|~+", text)), default=0)
    fence = "`" * max(3, longest + 1)
    return f"{fence}text\n{text.replace('<', '‹').replace('>', '›')}\n{fence}"
