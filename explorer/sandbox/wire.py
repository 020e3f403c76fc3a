"""The wire format between a trusted parent and its sandboxed child: NO pickle, sizes checked.

This module is shared, as SOURCE, by both sides: the parent imports it, and the child receives
its text as part of its program (the child cannot import the project). It therefore imports
only the standard library and NumPy.

A message is

    8-byte body length L | 8-byte id | 8-byte flags | body        (``HEAD``: the first 24 bytes)

The id is the request's (random, chosen by the parent): a reply must carry its request's id.
It travels only in that head, never in the body, so no code that builds or parses a body (code
the user's module could have patched) ever sees it. The flags say, in a request, which slot of
the shared region its arrays lie in (slot + 1; 0: none), and in a reply, which slots the child
still holds views into (bit i: slot i): the parent writes the next request into a slot the child
does not hold, so an argument the user's code keeps is never overwritten under it. A body is

    4-byte little-endian header length J | J bytes of JSON header | raw array bytes

The header is a JSON object. Values travel in ``header["v"]`` as a tagged tree: JSON scalars
(str, int, float incl. NaN/inf, bool, null) stand for themselves; ``{"l": [...]}`` is a list,
``{"t": [...]}`` a tuple, ``{"d": [[key, value], ...]}`` a dict with str keys, ``{"a": i}`` the
i-th array of ``header["arrays"]``, whose entries are ``[dtype, shape, nbytes, offset]``: offset
-1 means the bytes follow the header (in order), otherwise they are at that offset of a shared
memory region both sides mapped (``regions``: two request slots, used in turn, and the replies'
half: large arrays then cost one copy into the region, and for a reply one out of it, instead of
three through the pipe). Only plain
little-endian numeric dtypes (and bool) are accepted, every size and offset is checked against
the message or the region, and the JSON header is bounded in bytes (``MAX_HEADER_BYTES``) and
in structure (``MAX_NODES``, counted in its text BEFORE it is parsed), so decoding never runs
code and never allocates much more than the message holds.
"""
import json
import struct

import numpy as np

#: dtypes accepted on the wire (numpy ``dtype.str``).
DTYPES = frozenset(["|b1", "|i1", "<i2", "<i4", "<i8", "|u1", "<u2", "<u4", "<u8",
                    "<f4", "<f8"])
#: Largest nesting depth and number of nodes in one value tree.
MAX_DEPTH = 32
MAX_NODES = 100_000
MAX_NDIM = 8
#: Largest JSON header of one message (the arrays' bytes are not part of it).
MAX_HEADER_BYTES = 4 << 20
#: The head of every message: body length, request id, flags.
HEAD = struct.Struct("<Q8sQ")


def regions(size):
    """((start, end) of request slot 0, of request slot 1, of the replies' half) of a shared
    region of ``size`` bytes."""
    q = size // 4
    return (0, q), (q, 2 * q), (2 * q, size)


class WireError(Exception):
    """A message is not well formed, too big, or holds a value the wire does not carry."""


#: Arrays smaller than this travel inline even when a shared region is offered.
SHARED_MIN_BYTES = 1 << 14


class _Encoder:
    def __init__(self, max_bytes, shm):
        self.arrays = []
        self.blobs = []
        self.size = 0
        self.nodes = 0
        self.max_bytes = max_bytes
        self.shm = shm          # (memoryview, start, end) or None
        self.shm_next = shm[1] if shm else 0

    def value(self, obj, depth=0, namespace_types=()):
        self.nodes += 1
        if self.nodes > MAX_NODES:
            raise WireError(f"more than {MAX_NODES} values in one message")
        if depth > MAX_DEPTH:
            raise WireError(f"values nested deeper than {MAX_DEPTH} levels")
        if obj is None or type(obj) in (bool, str):
            if type(obj) is str:
                self.size += len(obj)
                self._check_size()
            return obj
        if type(obj) is int:
            if not -(1 << 63) <= obj < (1 << 64):
                raise WireError("an int does not fit in 64 bits")
            return obj
        if type(obj) is float:
            return obj
        if isinstance(obj, np.ndarray):
            return self.array(obj)
        if isinstance(obj, np.generic):
            if isinstance(obj, np.bool_):
                return bool(obj)
            if isinstance(obj, np.integer):
                return int(obj)
            if isinstance(obj, np.floating):
                return float(obj)
            raise WireError(f"a NumPy scalar of dtype {obj.dtype} is not carried")
        if type(obj) is list:
            return {"l": [self.value(v, depth + 1, namespace_types) for v in obj]}
        if type(obj) is tuple:
            return {"t": [self.value(v, depth + 1, namespace_types) for v in obj]}
        if type(obj) is dict or (namespace_types and isinstance(obj, namespace_types)):
            items = obj.items() if type(obj) is dict else vars(obj).items()
            out = []
            for k, v in items:
                if type(k) is not str:
                    raise WireError(f"a dict key of type {type(k).__name__} (only str keys)")
                self.size += len(k)
                out.append([k, self.value(v, depth + 1, namespace_types)])
            return {"d": out}
        raise WireError(f"a value of type {type(obj).__name__} is not carried (arrays, "
                        f"numbers, str, bool, None, lists, tuples and dicts are)")

    def array(self, arr):
        if arr.dtype.kind not in "biuf":
            raise WireError(f"an array of dtype {arr.dtype} (only bool, int, uint and float)")
        if arr.dtype.kind == "f" and arr.dtype.itemsize not in (4, 8):
            arr = arr.astype(np.float64)
        little = arr.dtype.newbyteorder("<")
        if arr.dtype != little or not arr.flags.c_contiguous or type(arr) is not np.ndarray:
            arr = np.array(arr, dtype=little, order="C", subok=False)  # keeps 0-d arrays 0-d
        if arr.ndim > MAX_NDIM:
            raise WireError(f"an array of {arr.ndim} dimensions (at most {MAX_NDIM})")
        self.size += arr.nbytes
        self._check_size()
        if self.shm is not None and arr.nbytes >= SHARED_MIN_BYTES:
            buf, _start, end = self.shm
            offset = (self.shm_next + 63) & ~63
            if offset + arr.nbytes <= end:
                dst = np.frombuffer(buf, dtype=arr.dtype, count=arr.size, offset=offset)
                dst[...] = arr.reshape(-1)
                self.shm_next = offset + arr.nbytes
                self.arrays.append([arr.dtype.str, list(arr.shape), arr.nbytes, offset])
                return {"a": len(self.arrays) - 1}
        self.arrays.append([arr.dtype.str, list(arr.shape), arr.nbytes, -1])
        self.blobs.append(arr)
        return {"a": len(self.arrays) - 1}

    def _check_size(self):
        if self.size > self.max_bytes:
            raise WireError(f"the message exceeds the limit of {self.max_bytes} bytes")


def encode(header, value=None, max_bytes=1 << 30, namespace_types=(), shm=None):
    """The body of one message (without its ``HEAD``): ``header`` (a dict of JSON scalars)
    plus ``value`` as ``header["v"]``. ``namespace_types``: extra types encoded like dicts
    (their ``vars()``). ``shm``: (writable memoryview, start, end): large arrays are copied there
    instead. Raises WireError for a value the wire does not carry or a message too large."""
    enc = _Encoder(max_bytes, shm)
    head = dict(header)
    head["v"] = enc.value(value, 0, namespace_types)
    head["arrays"] = enc.arrays
    raw = json.dumps(head, allow_nan=True, separators=(",", ":")).encode()
    if len(raw) > MAX_HEADER_BYTES:
        raise WireError(f"the message's structure takes more than {MAX_HEADER_BYTES >> 20} MB "
                        f"of text (send large data as NumPy arrays)")
    size = 4 + len(raw) + sum(a.nbytes for a in enc.blobs)
    if size > max_bytes:
        raise WireError(f"the message exceeds the limit of {max_bytes} bytes")
    parts = [struct.pack("<I", len(raw)), raw]
    parts.extend(memoryview(a).cast("B") for a in enc.blobs if a.nbytes)
    return b"".join(parts)


def message(body, ident: bytes, flags: int = 0) -> bytes:
    """``body`` with its ``HEAD`` (length, the request id ``ident`` (8 bytes), ``flags``)."""
    return HEAD.pack(len(body), ident, flags) + body


def decode(body, make_dict=dict, shm=None, copy_shared=True, made=None):
    """(header, value) of one message ``body`` (bytes or bytearray, WITHOUT its ``HEAD``).
    Inline arrays are views of ``body`` (writable when it is a bytearray). ``make_dict(pairs)``
    builds each dict (the child uses an attribute-access namespace). ``shm``: (memoryview,
    start, end), the only part of the shared region arrays may lie in; ``copy_shared``: copy
    them out (True: the other side writes that region again with its next message) or keep
    views (``made``: a list that gets every array made on the region, to tell later whether
    any is still alive). Raises WireError, and only WireError, for anything malformed."""
    header, offset = _header(body)
    entries = header.pop("arrays", [])
    if type(entries) is not list or len(entries) > MAX_NODES:
        raise WireError("'arrays' is not a list")
    arrays = []
    for entry in entries:
        arr, offset = _array(entry, body, offset, shm, copy_shared, made)
        arrays.append(arr)
    if offset != len(body):
        raise WireError("trailing bytes after the last array")
    return header, _Tree(arrays, make_dict).build(header.pop("v", None), 0)


def _header(body):
    """(the JSON header as a dict, offset of the first inline array): bounded in bytes and in
    structure before ``json.loads`` allocates anything."""
    if len(body) < 4:
        raise WireError("message too short")
    (jlen,) = struct.unpack_from("<I", body, 0)
    if jlen > len(body) - 4:
        raise WireError("header length exceeds the message")
    if jlen > MAX_HEADER_BYTES:
        raise WireError(f"the header is larger than {MAX_HEADER_BYTES >> 20} MB")
    raw = bytes(body[4:4 + jlen])
    # Every value node costs at least one of these characters: a cheap upper bound of what
    # json.loads would build (strings holding them only make it stricter).
    if raw.count(b"[") + raw.count(b"{") + raw.count(b",") > 4 * MAX_NODES:
        raise WireError(f"the header holds more than {MAX_NODES} values")
    try:
        header = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError, MemoryError) as exc:
        raise WireError(f"bad header: {str(exc)[:200]}") from None
    if type(header) is not dict:
        raise WireError("the header is not a JSON object")
    return header, 4 + jlen


def _array(entry, body, offset, shm, copy_shared, made=None):
    """(the array an ``arrays`` entry describes, the next inline offset), every number checked."""
    if (type(entry) is not list or len(entry) != 4 or entry[0] not in DTYPES
            or type(entry[1]) is not list or len(entry[1]) > MAX_NDIM
            or type(entry[2]) is not int or type(entry[3]) is not int):
        raise WireError(f"bad array entry {str(entry)[:80]}")
    dtype, shape, nbytes, where = np.dtype(entry[0]), entry[1], entry[2], entry[3]
    count = 1
    for s in shape:
        if type(s) is not int or not 0 <= s < 1 << 40:
            raise WireError(f"bad array shape {str(shape)[:80]}")
        count *= s
    if count * dtype.itemsize != nbytes:
        raise WireError(f"array of shape {str(shape)[:80]} {dtype} does not match its "
                        f"{nbytes} bytes")
    if count == 0:
        arr = np.empty(0, dtype=dtype)
        offset += 0 if where != -1 else nbytes
    elif where == -1:
        if offset + nbytes > len(body):
            raise WireError("an array runs past the end of the message")
        arr = np.frombuffer(body, dtype=dtype, count=count, offset=offset)
        offset += nbytes
    else:
        if shm is None or where < shm[1] or where + nbytes > shm[2] or where % 64:
            raise WireError("an array lies outside the shared region it may use")
        arr = np.frombuffer(shm[0], dtype=dtype, count=count, offset=where)
        if copy_shared:
            arr = arr.copy()
        elif made is not None:
            made.append(arr)
    try:
        return arr.reshape(tuple(shape)), offset
    except (ValueError, TypeError, OverflowError, MemoryError) as exc:
        raise WireError(f"bad array shape {str(shape)[:80]}: {exc}") from None


class _Tree:
    """Builds the value tree of ``header["v"]``, bounded in depth and in nodes."""

    def __init__(self, arrays, make_dict):
        self.arrays, self.make_dict, self.nodes = arrays, make_dict, 0

    def build(self, node, depth):
        self.nodes += 1
        if depth > MAX_DEPTH or self.nodes > MAX_NODES:
            raise WireError("value tree too deep or too large")
        if node is None or type(node) in (bool, int, float, str):
            return node
        if type(node) is dict and len(node) == 1:
            ((tag, inner),) = node.items()
            if tag == "a" and type(inner) is int and 0 <= inner < len(self.arrays):
                return self.arrays[inner]
            if tag in ("l", "t") and type(inner) is list:
                items = [self.build(v, depth + 1) for v in inner]
                return items if tag == "l" else tuple(items)
            if tag == "d" and type(inner) is list:
                pairs = []
                for pair in inner:
                    if type(pair) is not list or len(pair) != 2 or type(pair[0]) is not str:
                        raise WireError("bad dict entry")
                    pairs.append((pair[0], self.build(pair[1], depth + 1)))
                return self.make_dict(pairs)
        raise WireError(f"bad value node {str(node)[:80]}")
