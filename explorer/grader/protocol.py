"""The wire format between the grader and its sandboxed child: NO pickle from child to parent.

The child runs student code, so everything it sends is untrusted: a pickle could run code in
the grader. A message is

    8-byte little-endian length L | 4-byte header length J | J bytes JSON header | arrays

where the header is a JSON object whose ``"arrays"`` entry lists ``[name, nbytes]`` pairs, and
the arrays follow as ``.npy`` blobs read with ``allow_pickle=False`` (plain numeric dtypes only).
Sizes are checked before anything is allocated.

Parent -> child (trusted direction) uses the same framing with a pickled job (scenes, cameras).
"""
from __future__ import annotations

import io
import json
import struct

import numpy as np

#: Largest single message accepted from the child (bytes).
MAX_MESSAGE = 64 << 20
#: dtypes the parent accepts in arrays from the child.
ALLOWED_KINDS = "biuf"  # bool, signed int, unsigned int, float


class ProtocolError(Exception):
    """The child sent something that is not a well-formed message."""


def encode(header: dict, arrays: dict | None = None) -> bytes:
    """One message: ``header`` (JSON-serialisable dict) and ``arrays`` {name: ndarray}."""
    blobs = []
    names = []
    for name, arr in (arrays or {}).items():
        buf = io.BytesIO()
        np.lib.format.write_array(buf, np.ascontiguousarray(arr), allow_pickle=False)
        blobs.append(buf.getvalue())
        names.append([name, len(blobs[-1])])
    head = json.dumps({**header, "arrays": names}, allow_nan=True).encode()
    body = struct.pack("<I", len(head)) + head + b"".join(blobs)
    return struct.pack("<Q", len(body)) + body


def read_exact(stream, n: int) -> bytes | None:
    """Read exactly n bytes, or None at a clean end of stream (raises on a truncated one)."""
    chunks, got = [], 0
    while got < n:
        chunk = stream.read(n - got)
        if not chunk:
            if got == 0:
                return None
            raise ProtocolError(f"stream ended inside a message ({got} of {n} bytes)")
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def decode(body: bytes) -> tuple[dict, dict]:
    """(header, arrays) of one message body; raises ProtocolError on anything malformed."""
    try:
        (jlen,) = struct.unpack_from("<I", body, 0)
        if jlen > len(body) - 4:
            raise ProtocolError("header length exceeds the message")
        header = json.loads(body[4:4 + jlen].decode())
    except (struct.error, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProtocolError(f"bad header: {exc}") from None
    if not isinstance(header, dict):
        raise ProtocolError("header is not a JSON object")
    arrays = {}
    offset = 4 + jlen
    entries = header.pop("arrays", [])
    if not isinstance(entries, list):
        raise ProtocolError("'arrays' is not a list")
    for entry in entries:
        if (not isinstance(entry, list) or len(entry) != 2 or not isinstance(entry[0], str)
                or not isinstance(entry[1], int) or entry[1] < 0):
            raise ProtocolError(f"bad array entry {entry!r}")
        name, n = entry
        if offset + n > len(body):
            raise ProtocolError(f"array {name!r} runs past the end of the message")
        try:
            arr = np.lib.format.read_array(io.BytesIO(body[offset:offset + n]),
                                           allow_pickle=False)
        except Exception as exc:  # malformed npy
            raise ProtocolError(f"array {name!r}: {exc}") from None
        if arr.dtype.kind not in ALLOWED_KINDS:
            raise ProtocolError(f"array {name!r} has dtype {arr.dtype}")
        arrays[name] = arr
        offset += n
    return header, arrays


def read_message(stream, max_size: int = MAX_MESSAGE):
    """(header, arrays) of the next message, or None at the end of the stream."""
    raw = read_exact(stream, 8)
    if raw is None:
        return None
    (n,) = struct.unpack("<Q", raw)
    if n > max_size:
        raise ProtocolError(f"message of {n} bytes exceeds the limit of {max_size}")
    body = read_exact(stream, n)
    if body is None:
        raise ProtocolError("stream ended before the message body")
    return decode(body)
