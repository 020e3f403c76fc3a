"""Two processes per frame: the faces, then the visible pixels, split with one worker process.

``render(..., processes=2)`` uses this module for rasterize + depth and for interpolate; the
other stages run in the calling process as always. Why processes and not threads: most of a
frame is ``np.take`` gathers and short NumPy calls, which hold the GIL (measured on this
project's 2-core machine: two threads of gathers ran 0.87x as fast as one), while two
processes each drawing part of a frame run side by side at ~1.05x their time alone.

Rasterize + depth (``rasterize``):

1. This process copies what the worker reads — per vertex the snapped X, Y and the window
   coordinates; the ids of the unclipped faces when some are clipped or off-screen; the faces,
   world positions and normals only when those arrays changed — into shared memory, and sends
   one message. For one mesh without a model transform the message goes before this
   process's vertex stage (``start_draw``), and the worker projects the vertices itself, with
   the same functions on the arrays it holds: the same numbers, nothing copied.
2. The worker draws the unclipped faces ``simple[h:]`` into its own depth buffer (in shared
   memory) while this process draws ``simple[:h]`` and the clipped faces' sub-triangles. Each
   share runs exactly the serial code (``render._rasterize_and_resolve``: set-up, pieces, the
   back faces last through hierarchical z against the share's own depth buffer).
3. This process reads the winners of both buffers merged (``DepthBuffer.merge_when_read``:
   the smaller key wins; the per-face flags are OR-ed). That is the buffer drawing every
   fragment in one process gives, because the depth test is order-independent (see
   depth.py): every buffer of the frame is identical to the serial frame's (tests check it;
   the coverage is counted only when read, from the merged flags).
   Only the counts that depend on the batching differ: ``chunks``, and
   ``hidden_z_rejected`` (each share's hierarchical z sees only its own depth buffer).

Interpolate (``Split``): the visible pixels (sorted) are cut in two runs; the worker
interpolates the second while this process interpolates the first. With the prefetch (below)
both write into the G-buffer's arrays themselves, a block of this process's pool (``_Pool``);
otherwise this process copies the worker's columns in. The request goes out as soon as this process has drawn its share, before the
worker's draw is answered: the worker then starts as soon as its own share is drawn. It merges
the two depth buffers itself (this process's is in shared memory; neither is written) and
finds its pixels, faces and attributes, by the same functions, while this process reads its
winners (``interpolate_merged``, the "prefetch"). Without that — a substituted stage, clipped
faces — the pixels and attributes are copied to it.

Fused (one mesh, phong, a frame from scratch): the interpolation's request carries the
lighting's too (``LightPlan``, and this process's back faces for two-sided lighting), so the
worker lights and shades its pixels as soon as it has interpolated them — no answer, no
request in between; the lighting stage takes its one answer (``Fused``).

Lighting (``light_factors``): when the shading sites are the visible pixels, the worker
computes the light factors at the pixels it interpolated, from the positions and normals it
kept (only the two-sided flip flags are sent), while this process does the others — for one
mesh, the shading stage's terms, colours and 8-bit words too. Both write their rows straight
into one block of this process's shared memory (``_Pool``), whose arrays are the results: no
copy of the worker's rows, no join after its answer. The block returns to the pool when the
frame's last array goes; while a frame is kept (a stage cache), its block is not reused.

Failures never reach the frame: if the worker raises, dies or does not answer within
``TIMEOUT`` seconds, its share is done in this process and a warning says why; a worker that
died or left a request unanswered is replaced on the next frame. One frame's requests at a
time (``_LOCK``): a thread that finds the worker busy renders in its own process. The worker
starts on first use (~1 s, once per process) and stops with the main process.
"""
from __future__ import annotations

import atexit
import collections
import itertools
import os
import queue
import sys
import threading
import time
import traceback
import warnings
import weakref
from importlib import import_module
from multiprocessing import get_context, shared_memory
from typing import NamedTuple

import numpy as np

#: Below this many faces ``render`` stays in one process: the messages and copies (~0.5 ms)
#: cost about what the second core saves. (Measured 2026-12-14, medians of 25 interleaved
#: frames, one process -> two: a 12-face cube at 128x128 2.0 -> 2.7 ms, at 512x512 14.5 ->
#: 14.0; the 912-face ant at 512x512 8.3 -> 7.9; spheres of 1,792 faces at 256x256 8.3 -> 7.0,
#: 19,200 faces at 512x512 31.6 -> 24.1, 98,560 faces 51 -> 36.)
MIN_FACES = 1500
#: The share of the unclipped faces, and of the visible pixels, that this process keeps at
#: first. Each frame then moves it towards the split that would have made both processes
#: finish together (``_Balance``): the worker is measurably slower on the same work (its
#: caches are cold when a message arrives), and this process also copies and merges.
MAIN_SHARE = 0.5
#: Seconds to wait for the worker's answer before drawing its share here.
TIMEOUT = 60.0
#: Per-face flags that set-up writes, merged from the worker.
FLAGS = ("back", "degenerate", "culled", "outside")


class WorkerError(RuntimeError):
    """The worker failed, died or did not answer (the message says which)."""


# -- shared memory: blocks of named arrays -------------------------------------------------------
def _layout(arrays: dict):
    """{name: (offset, shape, dtype)} of arrays packed in one block (64-byte aligned), and the
    block's size in bytes. ``arrays`` maps names to arrays (or (shape, dtype) pairs)."""
    spec, off = {}, 0
    for name, a in arrays.items():
        shape, dtype = (a.shape, a.dtype) if isinstance(a, np.ndarray) else a
        dtype = np.dtype(dtype)
        spec[name] = (off, tuple(shape), dtype.str)
        off += -(-int(np.prod(shape, dtype=np.int64)) * dtype.itemsize // 64) * 64
    return spec, max(off, 64)


def _views(buf, spec) -> dict:
    """The arrays of a block, as views of its buffer."""
    return {name: np.ndarray(shape, dtype=np.dtype(dt), buffer=buf, offset=off)
            for name, (off, shape, dt) in spec.items()}


class _Blocks:
    """Shared-memory blocks owned by one process, by purpose, grown when too small (a block is
    reused frame after frame: creating one and faulting its pages in costs more than a copy)."""

    def __init__(self):
        self.blocks: dict[str, shared_memory.SharedMemory] = {}
        self.attached: dict[str, shared_memory.SharedMemory] = {}

    def put(self, key: str, arrays: dict):
        """Copy ``arrays`` into block ``key``; returns the reference a reader passes to
        ``views``: (key, block name, spec)."""
        spec, nbytes = _layout(arrays)
        shm = self.block(key, nbytes)
        for name, dst in _views(shm.buf, spec).items():
            np.copyto(dst, arrays[name], casting="no")
        return key, shm.name, spec

    def block(self, key: str, nbytes: int) -> shared_memory.SharedMemory:
        """Block ``key`` of at least ``nbytes`` (``_new_block``: WorkerError if /dev/shm
        lacks the room)."""
        shm = self.blocks.get(key)
        if shm is None or shm.size < nbytes:
            if shm is not None:
                _close(shm)
                shm.unlink()
                del self.blocks[key]
            shm = _new_block(nbytes)
            self.blocks[key] = shm
        return shm

    def views_own(self, ref) -> dict:
        """The arrays of this process's own block ``ref`` = (key, name, spec)."""
        key, name, spec = ref
        return _views(self.blocks[key].buf, spec)

    def views(self, ref) -> dict:
        """The arrays of another process's block ``ref`` = (key, name, spec), attached once
        (and the previous block of that key, which its owner replaced, let go)."""
        key, name, spec = ref
        shm = self.attached.get(key)
        if shm is None or shm.name != name:
            if shm is not None:
                _close(shm)
            # The reader only attaches; the owner unlinks. (The worker, spawned by this
            # process, shares its resource tracker, so an attachment's registration is the
            # owner's own, and the owner's unlink clears it.)
            shm = shared_memory.SharedMemory(name=name)
            self.attached[key] = shm
        return _views(shm.buf, spec)

    def detach(self):
        """Let go of the other process's blocks (their views are all transient)."""
        for shm in self.attached.values():
            _close(shm)
        self.attached.clear()

    def close(self):
        self.detach()
        for shm in self.blocks.values():
            _close(shm)
            try:
                shm.unlink()
            except FileNotFoundError:
                pass
        self.blocks.clear()


def _new_block(nbytes: int) -> shared_memory.SharedMemory:
    """A new block of at least ``nbytes`` (1 MB or more). WorkerError if the shared-memory
    file system lacks the room: its pages are only allocated when written, and a write that
    finds /dev/shm full kills the process (SIGBUS) instead of raising (containers often give
    /dev/shm 64 MB)."""
    size = max(nbytes, 1 << 20)
    if os.path.isdir("/dev/shm"):
        st = os.statvfs("/dev/shm")
        if size > st.f_bavail * st.f_frsize // 2:
            raise WorkerError(f"/dev/shm has {st.f_bavail * st.f_frsize >> 20} MB "
                              f"free, too little for a {size >> 20} MB block")
    return shared_memory.SharedMemory(create=True, size=size)


def _close(shm) -> None:
    """Unmap a block. Only when no array views it: NumPy does not pin the buffer of an array
    made on a memoryview, so unmapping under a live view does not raise — the next access
    crashes the process."""
    try:
        shm.close()
    except BufferError:     # a view is still alive somewhere: the mapping goes at exit
        pass


class _Pool:
    """Blocks of this process's shared memory whose arrays are handed out as results: a
    frame's G-buffer positions and normals (``Split.outputs``) and its joined light factors,
    terms and colours (``light_factors``), whose rows the worker writes straight into —
    nothing copied out of its blocks. A block goes back to the pool
    when the last array made from it is garbage (``weakref.finalize`` on the array all the
    others are views of): in a run of frames, the same two blocks take turns (a new block
    faults its pages in again)."""

    KEEP = 4                            # free blocks kept; more are unlinked
    #: Bytes of blocks in use (arrays alive: a stage cache keeps a frame's) beyond which
    #: ``take`` declines, and the results are joined in this process's own memory instead.
    IN_USE = 96 << 20

    def __init__(self):
        # Blocks come back from ``weakref.finalize`` callbacks, which the garbage collector
        # may run in any thread, at any allocation — in the middle of ``take`` too: they only
        # ``put`` into a queue made for that (``SimpleQueue.put`` is reentrant), and ``take``
        # (called with the module's lock held) moves them to its own list.
        self.returned = queue.SimpleQueue()
        self.free: list = []
        self.made: list = []

    def take(self, nbytes: int):
        """(block, holder): a free block of at least ``nbytes`` and a (nbytes,) uint8 array on
        it to make the result arrays from (views of ``holder`` keep it alive) — or None when
        the blocks in use already hold ``IN_USE`` bytes, or /dev/shm lacks the room."""
        while not self.returned.empty():
            self.free.append(self.returned.get_nowait())
        free = {id(b) for b in self.free}
        if sum(b.size for b in self.made if id(b) not in free) + nbytes > self.IN_USE:
            return None
        shm = next((b for b in self.free if b.size >= nbytes), None)
        if shm is not None:
            self.free.remove(shm)
        while len(self.free) >= self.KEEP:      # (too small for this frame, or too many)
            self._drop(self.free.pop(0))
        if shm is None:
            try:
                shm = _new_block(nbytes + nbytes // 4)      # (room to grow a little)
            except WorkerError:
                return None
            self.made.append(shm)
        holder = np.ndarray((nbytes,), np.uint8, buffer=shm.buf)
        weakref.finalize(holder, self.returned.put, shm)
        return shm, holder

    def _drop(self, shm) -> None:
        _close(shm)
        try:
            shm.unlink()
        except FileNotFoundError:
            pass
        self.made.remove(shm)

    def close(self) -> None:
        for shm in list(self.made):
            self._drop(shm)
        self.free.clear()


def _pool_views(holder, spec) -> dict:
    """The arrays of a pool block (``_layout`` spec), as views of its holder — which they
    keep alive (``_views`` of the block's buffer would not: NumPy takes the mmap as base)."""
    out = {}
    for name, (off, shape, dt) in spec.items():
        dt = np.dtype(dt)
        size = int(np.prod(shape, dtype=np.int64)) * dt.itemsize
        out[name] = holder[off:off + size].view(dt).reshape(shape)
    return out


# -- the worker process ---------------------------------------------------------------------------
def _keep_freed_memory() -> None:
    """Make glibc's malloc keep freed memory for reuse instead of returning it to the system:
    a frame allocates and frees the same ~100 MB of temporaries, and giving them back made
    ~1,200 page faults per frame (measured: 36.7 -> 35.2 ms per two-process frame with
    neither process faulting). Only in the worker, which this module owns; the calling
    process's allocator is its own business (the same setting there is
    ``MALLOC_MMAP_THRESHOLD_=67108864 MALLOC_TRIM_THRESHOLD_=1073741824`` in the environment,
    see docs/performance.md). Anything but glibc: nothing to do."""
    try:
        import ctypes
        libc = ctypes.CDLL(None)
        libc.mallopt(-3, 64 << 20)       # M_MMAP_THRESHOLD: blocks below 64 MB from the heap
        libc.mallopt(-1, 1 << 30)        # M_TRIM_THRESHOLD: keep up to 1 GB of free heap
    except (OSError, AttributeError):
        pass


def _serve(conn) -> None:
    """The worker's loop: one message per request, one answer each; None stops it."""
    R = import_module("pipeline.render")       # (the package's ``render`` is the function)
    from . import shade
    from .clip import ClipOut, run_clip
    from .depth import EMPTY, merged_best, winner_keys
    from .project import Projected, run_project
    from .vertex import VertexOut, clip_coordinates

    _keep_freed_memory()
    blocks = _Blocks()
    state = {"faces_cm": None, "every": None, "world": None, "normal": None, "pinned": None}

    def geometry(msg):
        if msg.get("faces") is not None:
            state["faces_cm"] = blocks.views(msg["faces"])["faces_cm"].copy()
        if msg.get("vertices") is not None:     # world positions and normals, when new
            v = blocks.views(msg["vertices"])
            state["world"], state["normal"] = v["world"].copy(), v["normal"].copy()
            for a in (state["world"], state["normal"]):     # (read-only, as the mesh's are:
                a.flags.writeable = False                   # their float32 copies are kept)
        fc = state["faces_cm"]
        vert = VertexOut(world=None, normal=None, clip=None, faces=fc.T, face_offsets=None)
        vert.__dict__["faces_cm"] = fc           # (a cached_property: set, not computed)
        return vert

    def project(msg, vert):
        """The vertex, clip and project stages of the one mesh it holds (``start_draw``): the
        calling process's functions on the same arrays, so the same numbers. Returns (the
        unclipped faces, the projection); the share of the faces as the caller computes it."""
        early = msg["early"]
        size = tuple(msg["size"])
        clip = clip_coordinates(state["world"], np.asarray(early["view_proj"]))
        simple = run_clip(clip, vert.faces).simple
        proj = run_project(clip, size)
        state["proj"] = proj
        n = len(simple)
        return simple, proj, (int(round(n * early["share"])), n)

    def draw(msg):
        state["depth"] = state["back"] = None   # (of this frame only once drawn)
        vert = geometry(msg)
        nf = vert.faces.shape[0]
        if msg.get("early") is not None:
            simple, proj, share = project(msg, vert)
        else:
            v = blocks.views(msg["inputs"])
            if "simple" in v:
                simple = v["simple"]
            else:
                if state["every"] is None or len(state["every"]) != nf:
                    state["every"] = np.arange(nf, dtype=np.int64)
                simple = state["every"]
            proj = Projected(window=v["window_cm"].T, X=v["X"], Y=v["Y"], inv_w=None)
            share = tuple(msg["share"])
        none = np.zeros(0, dtype=np.int64)
        clip_out = ClipOut(simple, np.zeros(nf, bool), np.zeros(nf, bool), np.zeros((0, 3, 4)),
                           np.zeros((0, 3, 3)), none, none)
        width, height = msg["size"]
        shm = blocks.block("depth", 8 * width * height)
        out_spec, _ = _layout({"best": ((width * height,), np.int64)})
        out = _views(shm.buf, out_spec)
        flags, counts, hidden, ms = R._rasterize_and_resolve(
            vert, clip_out, proj, tuple(msg["size"]), msg["tie_rule"], msg["z_test"],
            msg["cull"], None, False, later_wins_ties=msg["later_wins_ties"],
            share=share, buffers=(out["best"],), resolve=False)
        state["depth"], state["back"] = out["best"], flags["back"]
        return {"out": ("depth", shm.name, out_spec), "hidden": hidden, "ms": ms,
                "share": share, "flags": {k: np.packbits(flags[k]) for k in FLAGS},
                "counts": {k: counts[k] for k in ("rasterized", "fragments", "chunks")}}

    into_blocks: collections.OrderedDict = collections.OrderedDict()

    def into(ref, pin=False) -> dict:
        """The arrays of the calling process's pool block ``ref`` = (name, spec), attached
        once (its pool's few blocks take turns: the 4 most recent stay attached, and the one
        whose rows are the pixels it holds, ``pin``: they are views of it)."""
        name, spec = ref
        shm = into_blocks.pop(name, None) or shared_memory.SharedMemory(name=name)
        into_blocks[name] = shm
        if pin:
            state["pinned"] = name
        for old in [k for k in into_blocks if k != state.get("pinned")][:-4]:
            _close(into_blocks.pop(old))
        return _views(shm.buf, spec)

    def flipped(normal, flip):
        """(3, k) normals with those of back-facing pixels (``flip``) negated: two-sided
        lighting."""
        return normal * np.where(flip, -1, 1).astype(normal.dtype) if flip.any() else normal

    def fused_light(L, n, m, face, out, nf):
        """Light and shade the pixels just interpolated (``Fused``): written into the caller's
        joined arrays from row m on, when its block holds them (else None: not done)."""
        dtype = out["position"].dtype
        layout, need = _light_layout(len(L["lights"]), n, dtype, True)
        if need > L["into"][1]:
            return None
        normal = out["normal"]
        if L["back"] is not None:       # two-sided: this process's back faces, and its own
            back = np.unpackbits(L["back"], count=nf).view(bool) | state["back"]
            normal = flipped(normal, back.take(face))
        factors = shade.light_factors(out["position"].T, normal.T, L["eye"], L["forward"],
                                      L["lights"], L["specular"], dtype.type)
        shaded = shaded_part(factors, ShadeSpec(*L["shade"]), n - m)
        return _write_part(into((L["into"][0], layout)), factors, shaded, slice(m, None))

    def interpolate_into_block(vert, attrs, pix, face, top_row, size, token, weights):
        """``interpolate_pixels`` into this worker's "gbuffer" block (the weights only if
        ``weights``), kept as the pixels it holds (for ``light``); returns the block's
        reference for the answer."""
        n, dtype = len(pix), attrs["wx"].dtype
        keys = ("position", "normal", "weights") if weights else ("position", "normal")
        shm = blocks.block("gbuffer", 9 * n * dtype.itemsize + 3 * 64)
        out_spec, _ = _layout({k: ((3, n), dtype) for k in keys})
        out = _views(shm.buf, out_spec)
        R.interpolate_pixels(vert, attrs, pix, face, top_row, size, out["position"],
                             out["normal"], out.get("weights"))
        state["pixels"] = (token, out["position"], out["normal"])
        return ("gbuffer", shm.name, out_spec)

    def interpolate(msg):
        state["pixels"] = state["pinned"] = None    # (views of blocks about to be replaced)
        v = blocks.views(msg["inputs"])
        return {"out": interpolate_into_block(geometry(msg), v, v["pix"], v["face"],
                                              v["top_row"], tuple(msg["size"]), msg["token"],
                                              msg["weights"])}

    def interpolate_merged(msg):
        """The last visible pixels of the frame: this worker finds them itself — the same
        pixels, faces, rows and attributes as the calling process computes, by the same
        functions — from that process's depth buffer (``msg["best"]``) merged with its own
        (drawn by the request before this one), so that it starts as soon as both have
        drawn. Neither buffer is written (the other process reads them too)."""
        state["pixels"] = state["pinned"] = None    # (views of blocks about to be replaced)
        own = state.get("depth")
        if msg.get("light") is not None and state.get("back") is None:
            raise RuntimeError("its own share's back faces are not of this frame")
        if own is None:
            raise RuntimeError("its own share of the depth buffer was not drawn")
        best = merged_best(blocks.views(msg["best"])["best"], own, msg["z_test"])
        vert = geometry(msg)
        vert = VertexOut(world=state["world"], normal=state["normal"], clip=None,
                         faces=vert.faces,
                         face_offsets=None)
        vert.__dict__["faces_cm"] = state["faces_cm"]
        if msg["inputs"] is None:       # (it projected the vertices itself)
            proj = state["proj"]
        else:
            v = blocks.views(msg["inputs"])
            proj = Projected(window=v["window_cm"].T, X=v["X"], Y=v["Y"], inv_w=v["inv_w"])
        size = tuple(msg["size"])
        width, height = size
        # Its pixels are the last visible ones: counted per row over the whole buffer, the
        # winners read only from the row of the first of them on.
        visible = (best != EMPTY) if msg["z_test"] else (best >= 0)
        per_row = np.count_nonzero(visible.reshape(height, width), axis=1)
        cum = np.cumsum(per_row)
        n = int(cum[-1])
        m = int(round(n * msg["share"]))
        r0 = int(np.searchsorted(cum, m, side="right"))     # the row holding pixel m
        skip = m - (int(cum[r0 - 1]) if r0 else 0)          # its visible pixels before m
        winner = winner_keys(best[r0 * width:], msg["key_bits"], msg["z_test"], msg["flip"])
        mine = np.flatnonzero(winner >= 0)[skip:]
        face = winner.take(mine) >> R.SUB_SHIFT
        mine = mine + r0 * width
        top_row = np.repeat(np.arange(r0, height, dtype=np.int32), per_row[r0:])[skip:]
        attrs = R.interpolation_inputs(vert, proj, np.dtype(msg["dtype"]).type)
        if msg.get("into") is not None:     # straight into the caller's G-buffer arrays
            name, nbytes = msg["into"]
            layout, need = _gbuffer_layout(n, attrs["wx"].dtype, msg["weights"])
            if need <= nbytes:
                out = {k: v[:, m:] for k, v in into((name, layout), pin=True).items()}
                R.interpolate_pixels(vert, attrs, mine, face, top_row, size, out["position"],
                                     out["normal"], out.get("weights"))
                state["pixels"] = (msg["token"], out["position"], out["normal"])
                answer = {"into": True, "n": n, "m": m}
                if msg.get("light") is not None:        # and light them at once (Fused)
                    answer["light"] = fused_light(msg["light"], n, m, face, out,
                                                  len(vert.faces))
                return answer
        return {"out": interpolate_into_block(vert, attrs, mine, face, top_row, size,
                                              msg["token"], msg["weights"]), "n": n, "m": m}

    def held(kind, token):
        if (state.get(kind) or (None,))[0] != token:
            raise RuntimeError(f"the worker no longer holds {kind} {token}")
        return state[kind][1:]

    def light(msg):
        """light_factors at this worker's pixels (its share of the last interpolation), from
        the ``start``-th on — and with ``shade`` the terms and colours there (one mesh) —
        written into the calling process's joined arrays (``into``) from row ``at`` on."""
        P, n = held("pixels", msg["token"])
        P, n = P[:, msg["start"]:], n[:, msg["start"]:]
        if msg["flip"] is not None:          # two-sided lighting
            n = flipped(n, blocks.views(msg["flip"])["flip"])
        factors = shade.light_factors(P.T, n.T, msg["eye"], msg["forward"], msg["lights"],
                                      msg["specular"], P.dtype.type)
        shaded = (None if msg.get("shade") is None else
                  shaded_part(factors, ShadeSpec(*msg["shade"]), len(P.T)))
        if msg["into"] is not None:
            return {"wrote": _write_part(into(msg["into"]), factors, shaded,
                                         slice(msg["at"], None))}
        # (its pool full, the caller copies the rows out of this worker's block)
        layout, nbytes = msg["layout"]
        shm = blocks.block("light", nbytes)
        return {"wrote": _write_part(_views(shm.buf, layout), factors, shaded,
                                     slice(msg["at"], None)),
                "out": ("light", shm.name, layout)}

    ops = {"draw": draw, "interpolate": interpolate, "interpolate_merged": interpolate_merged,
           "light": light}
    try:
        while True:
            msg = conn.recv()
            if msg is None:
                break
            t0 = time.perf_counter()
            try:
                answer = ops[msg["op"]](msg)
                answer.update(ok=True, worker_ms=(time.perf_counter() - t0) * 1e3,
                              t_done=time.perf_counter())
            except Exception as exc:      # reported: the main process does the share itself
                answer = {"ok": False, "error": f"{type(exc).__name__}: {exc}",
                          "trace": traceback.format_exc()}
            conn.send(answer)
    except (EOFError, OSError, KeyboardInterrupt):     # the main process went away
        pass
    finally:
        blocks.close()
        for shm in into_blocks.values():
            _close(shm)


class Worker:
    """The worker process and this process's side of the conversation."""

    def __init__(self):
        ctx = get_context("spawn")
        # "spawn", not fork: this process may hold threads (the app's server, VTK) that a
        # forked child would inherit half-way. The worker's BLAS is single-threaded: two
        # processes' BLAS threads otherwise spin against each other (measured: 75 instead of
        # ~50 ms per frame).
        env = {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                              "MKL_NUM_THREADS")}
        os.environ.update({k: "1" for k in env})
        # A spawned child re-runs the parent's main script unless it cannot find it: the
        # worker needs nothing from it, and a user's script without an
        # ``if __name__ == "__main__"`` guard would otherwise run again inside the worker.
        main = sys.modules.get("__main__")
        saved = {}
        if main is not None:
            saved = {k: main.__dict__[k] for k in ("__file__", "__spec__") if k in main.__dict__}
            main.__dict__.pop("__file__", None)
            main.__dict__["__spec__"] = None
        try:
            self.conn, child = ctx.Pipe()
            self.process = ctx.Process(target=_serve, args=(child,), daemon=True,
                                       name="pipeline-worker")
            self.process.start()
            child.close()
        finally:
            for k, value in env.items():
                if value is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = value
            if main is not None:
                main.__dict__.update(saved)
                if "__spec__" not in saved:
                    main.__dict__.pop("__spec__", None)
        # This process's blocks outlive any one worker (a frame may still be using its depth
        # buffer when a failing worker is stopped); they go at exit.
        self.blocks = _MAIN_BLOCKS
        self.faces_sent = None          # the faces array whose copy the worker holds
        self.vertices_sent = (None, None)   # and the world positions and normals
        self.pending = False
        # The ``Prefetch`` of an unanswered "interpolate_merged" request (or, while the
        # lighting stage has yet to take it, its ``Fused`` answer): the stage that follows may
        # take its answer; any other request first takes (and drops) it.
        self.prefetch = None
        # The Early of an unanswered draw request sent before this process's vertex stage
        # (``start_draw``): the frame's rasterize takes it; any other request first takes
        # (and drops) its answer.
        self.early = None
        # The token of the worker's share of the last interpolation (see ``light_factors``).
        self.pixels_token = None

    def alive(self) -> bool:
        return self.process.is_alive()

    def send(self, msg: dict, vert=None, vertices=False) -> None:
        """Send a request; the faces go with it when the worker does not hold these (and the
        world positions and normals, with ``vertices``)."""
        self.drain()                        # an unclaimed prefetch: take and drop it
        if msg["op"] in ("interpolate", "interpolate_merged"):
            self.pixels_token = None        # the pixels it holds are about to be replaced
        # The same faces array is the same faces: a mesh's arrays are read-only, and assigning
        # new ones makes new arrays. (One mesh: ``vert.faces`` is the mesh's own array, so a
        # frame from scratch does not send them again.)
        if vert is not None and vert.faces is not self.faces_sent:
            msg["faces"] = self.blocks.put("faces", {"faces_cm": vert.faces_cm})
            self.faces_sent = vert.faces
        if vertices and not (vert.world is self.vertices_sent[0] and
                             vert.normal is self.vertices_sent[1]):
            msg["vertices"] = self.blocks.put("vertices", {"world": vert.world,
                                                           "normal": vert.normal})
            self.vertices_sent = (vert.world, vert.normal)
        self.conn.send(msg)
        self.pending = True

    def answer(self) -> dict:
        """The answer to the last request; WorkerError if there is none in TIMEOUT s."""
        try:
            if not self.conn.poll(TIMEOUT):     # (still pending: it will be stopped)
                raise WorkerError(f"the worker did not answer within {TIMEOUT:g} s")
            a = self.conn.recv()
        except (EOFError, OSError) as exc:
            raise WorkerError(f"the worker process died ({type(exc).__name__}; exit code "
                              f"{self.process.exitcode})") from None
        self.pending = False
        self.prefetch = None
        if not a["ok"]:
            raise WorkerError(f"the worker raised {a['error']}\n{a['trace']}")
        return a

    def stop(self) -> None:
        try:
            self.conn.send(None)
        except (OSError, EOFError):
            pass
        self.process.join(timeout=2)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=2)
        self.conn.close()
        self.blocks.detach()

    def drain(self) -> None:
        """Take and drop the answer of an unclaimed prefetch or early draw (before this
        process rewrites the blocks that request reads, or sends another)."""
        if self.prefetch is not None or self.early is not None:
            self.early = None
            try:
                self.answer()
            except WorkerError:
                if self.pending:    # no answer (it died, or is silent): the caller finds out
                    raise
                # (an error answer to a request nobody wants any more: dropped with it)


_MAIN_BLOCKS = _Blocks()
_POOL = _Pool()
_WORKER: Worker | None = None
#: Held while one frame's request is out (a request and its answer must not interleave with
#: another thread's). A thread that finds it taken does its work in its own process.
#: Re-entrant, so that a thread may hold it across frames to keep the worker to itself (the
#: tests do, beside the app's server threads).
_LOCK = threading.RLock()


class _Balance:
    """This process's share of some work, learned from the times of both processes: after
    each frame (the first: all the way), half-way towards the share at which this process
    would have finished just as the worker's answer arrived (``lag`` ms after the worker
    finished: the answer's way here, learned from the frames where this process was waiting
    for it). (Any share gives the same buffers; only the time changes.)"""

    def __init__(self):
        self.share = MAIN_SHARE
        self.lag = 0.0
        self.pixels = 0         # (the visible pixels of the last frame: the G-buffer's size)
        self.measured = False

    def update(self, mine_ms: float, mine_n: int, theirs_ms: float, theirs_n: int,
               lag_ms: float | None = None) -> None:
        if lag_ms is not None and 0 <= lag_ms < 10:
            self.lag = 0.5 * self.lag + 0.5 * lag_ms
        if min(mine_ms, theirs_ms) <= 0 or min(mine_n, theirs_n) <= 0:
            return
        r_mine, r_theirs = mine_ms / mine_n, theirs_ms / theirs_n     # time per item
        best = (r_theirs + self.lag / (mine_n + theirs_n)) / (r_mine + r_theirs)
        # The first measurement is taken as it is (the start, MAIN_SHARE, is only a guess:
        # ~4 frames of a new kind were unbalanced), later ones half-way (they are noisy).
        step = 0.5 if self.measured else 1.0
        self.measured = True
        self.share = min(0.7, max(0.3, (1 - step) * self.share + step * best))


#: The balances learned per kind of frame — (faces, size, culling, z test) for the faces,
#: (faces, size) for the pixels: the best share differs between them (culling halves the
#: faces drawn), and the app and the benchmarks switch between such frames all the time.
_FACES: dict = {}
_PIXELS: dict = {}
_LIGHT: dict = {}       # (the light factors' split: its own, per number of pixels)


def _balance(table: dict, key) -> _Balance:
    """The balance of ``key`` in ``table`` (the 16 most recent kinds are kept)."""
    bal = table.pop(key, None) or _Balance()
    table[key] = bal                    # (most recent last)
    while len(table) > 16:
        del table[next(iter(table))]
    return bal


def _lag(t_wait: float, answer: dict) -> float | None:
    """ms from the worker finishing to its answer being here, when this process was already
    waiting for it at ``t_wait`` (else unknown: None)."""
    return (time.perf_counter() - answer["t_done"]) * 1e3 if t_wait < answer["t_done"] else None


def _since(t_sent: float, answer: dict) -> float:
    """ms from sending a request to the worker finishing it, messages included: both processes'
    ``perf_counter`` is the system's monotonic clock on Linux. (Elsewhere, if the clocks
    disagree, the worker's own time.)"""
    ms = (answer["t_done"] - t_sent) * 1e3
    return ms if answer["worker_ms"] <= ms < answer["worker_ms"] + 1e3 else answer["worker_ms"]


def worker() -> Worker:
    """The worker, started on first use, restarted if it died or was left mid-request."""
    global _WORKER
    if _WORKER is not None and _WORKER.early is not None:
        try:
            _WORKER.drain()
        except WorkerError:
            pass
    if _WORKER is not None and (not _WORKER.alive() or
                                (_WORKER.pending and _WORKER.prefetch is None)):
        stop()
    if _WORKER is None:
        try:
            _WORKER = Worker()
        except Exception as exc:      # (an embedded interpreter, no fork/spawn, limits...)
            raise WorkerError(f"could not start the worker process: "
                              f"{type(exc).__name__}: {exc}") from exc
    return _WORKER


def stop() -> None:
    """Stop the worker (it restarts on next use)."""
    global _WORKER
    if _WORKER is not None:
        _WORKER.stop()
        _WORKER = None


def _at_exit() -> None:
    stop()
    _MAIN_BLOCKS.close()
    _POOL.close()


atexit.register(_at_exit)


def _failed(what: str, exc: Exception) -> None:
    """Warn; stop the worker if its state is unknown (dead, or a request unanswered). A worker
    that reported an error (or a block that found no room) stays: it is ready for the next
    request, and starting a new one costs ~1 s."""
    warnings.warn(f"pipeline.parallel: {exc}; {what} in this process instead", RuntimeWarning,
                  stacklevel=3)
    if _WORKER is not None and ((_WORKER.pending and _WORKER.prefetch is None) or
                                not _WORKER.alive()):
        stop()


# -- rasterize + depth ----------------------------------------------------------------------------
class Early(NamedTuple):
    """A draw request sent before this process's vertex stage (``start_draw``)."""

    w: "Worker"
    share: float            # this process's share of the unclipped faces, as sent
    t_sent: float


def start_draw(mesh, view_proj, size, tie_rule, z_test, cull, later_wins_ties):
    """Send the worker its share of the faces before this process runs the vertex stage: for
    a frame of one mesh without a model transform, whose positions and normals (the mesh's own
    read-only arrays) it holds — it projects them itself, with the vertex, clip and project
    stages' functions, and starts drawing while this process projects them too. Returns the
    ``Early`` that ``rasterize`` takes, or None (then it sends the projection itself). The
    lock is held until then: ``release`` lets it go if the frame did not get there."""
    from .vertex import VertexOut
    if not _LOCK.acquire(blocking=False):
        return None
    try:
        w = worker()
        w.drain()
        vert = VertexOut(world=mesh.vertices, normal=mesh.vertex_normals, clip=None,
                         faces=mesh.faces, face_offsets=None)
        share = _balance(_FACES, (len(mesh.faces), tuple(size), cull, z_test)).share
        w.send({"op": "draw", "early": {"view_proj": np.asarray(view_proj), "share": share},
                "size": size, "tie_rule": tie_rule, "z_test": z_test, "cull": cull,
                "later_wins_ties": later_wins_ties}, vert, vertices=True)
        early = Early(w, share, time.perf_counter())
        w.early = early
        return early
    except (OSError, WorkerError) as exc:
        _failed("the frame is drawn", exc)
    except BaseException:
        _LOCK.release()
        raise
    _LOCK.release()
    return None


def release(early) -> None:
    """After the frame's rasterize: an ``Early`` it did not take (an error on the way, or a
    raster found in the cache after all) has its answer dropped and the lock released."""
    if early is None or early.w.early is not early:
        return
    try:
        early.w.drain()
    except WorkerError:
        pass
    finally:
        _LOCK.release()


def rasterize(vert, clip_out, proj, size, tie_rule, z_test, cull, later_wins_ties,
              prefetch=None, weights=True, early=None, light=None):
    """Stages 4 and 5 with the unclipped faces split between this process and the worker: the
    RasterOut of ``render._rasterize_and_resolve`` (same buffers; see the module docstring).

    ``prefetch``: the shading dtype when the fast interpolation will follow. Then, as soon as
    the depth buffers are merged, the worker starts interpolating its share of the visible
    pixels from the merged buffer (``RasterOut.prefetch``; ``Split`` takes the answer), and
    keeps their barycentric weights when ``weights``. ``early``: the ``start_draw`` of this
    frame, whose request the worker is already drawing (the lock is held since). ``light``:
    the ``LightPlan`` of a one-mesh phong frame whose lighting will follow: the worker then
    lights and shades the pixels it interpolates in the same request (``Fused``)."""
    R = import_module("pipeline.render")
    nf = len(vert.faces)
    n = len(clip_out.simple)
    if clip_out.clipped.any():      # pixels of sub-triangles: the readable path, here
        prefetch = None
    if early is not None and early.w.early is early:
        early.w.early = None        # (taken: its answer is this frame's)
        try:
            return _rasterize(R, vert, clip_out, proj, size, tie_rule, z_test, cull,
                              later_wins_ties, None, nf, n, int(round(n * early.share)),
                              prefetch, weights, early, light)
        finally:
            _LOCK.release()
    h = int(round(n * _balance(_FACES, (nf, tuple(size), cull, z_test)).share))
    inputs = {"X": proj.X, "Y": proj.Y, "window_cm": proj.window.T}   # (window: (3, V) rows)
    if n != nf:
        inputs["simple"] = clip_out.simple
    if prefetch is not None:        # what the worker's interpolation reads (and the world
        inputs["inv_w"] = proj.inv_w    # positions and normals when it does not hold them)
    if not _LOCK.acquire(blocking=False):      # another thread's frame has the worker
        return R._rasterize_and_resolve(vert, clip_out, proj, size, tie_rule, z_test, cull,
                                        None, False, later_wins_ties=later_wins_ties)
    try:
        return _rasterize(R, vert, clip_out, proj, size, tie_rule, z_test, cull,
                          later_wins_ties, inputs, nf, n, h, prefetch, weights, None, light)
    finally:
        _LOCK.release()


def _rasterize(R, vert, clip_out, proj, size, tie_rule, z_test, cull, later_wins_ties, inputs,
               nf, n, h, prefetch, weights, early=None, light=None):
    width, height = size
    try:
        if early is None:
            w = worker()
            w.drain()       # (an unclaimed prefetch still reads the blocks rewritten here)
            inputs_ref = w.blocks.put("draw", inputs)
            msg = {"op": "draw", "inputs": inputs_ref, "share": (h, n),
                   "size": size, "tie_rule": tie_rule, "z_test": z_test, "cull": cull,
                   "later_wins_ties": later_wins_ties}
            w.send(msg, vert, vertices=prefetch is not None)
        else:               # sent before the vertex stage: it projects the vertices itself
            w, inputs_ref = early.w, None
        # This process's depth buffer in shared memory, for the prefetched interpolation.
        best_ref = ("best", w.blocks.block("best", 8 * width * height).name,
                    _layout({"best": ((width * height,), np.int64)})[0])
        buffers = (w.blocks.views_own(best_ref)["best"],)
    except (OSError, WorkerError) as exc:      # no worker, or no shared memory: one process
        _failed("the frame is drawn", exc)
        if early is not None:       # its request is out: take (and drop) the answer
            w.early = early
            try:
                w.drain()
            except WorkerError:
                pass
        return R._rasterize_and_resolve(vert, clip_out, proj, size, tie_rule, z_test, cull,
                                        None, False, later_wins_ties=later_wins_ties)
    t_sent = time.perf_counter() if early is None else early.t_sent

    def join(buf, flags, counts):
        """Send the worker the interpolation of its pixels (``prefetch``: it merges the two
        depth buffers itself, and starts as soon as its own share is drawn), then merge its
        share into this process's depth buffer (when the winners are read: the worker reads
        this one meanwhile), flags and counts."""
        t0 = time.perf_counter()
        interp = None
        if prefetch is not None:
            token, bal = next(_TOKENS), _balance(_PIXELS, (nf, tuple(size), light is not None))
            # The G-buffer's arrays, in a block of the pool that the worker writes its rows
            # into (sized for the visible pixels of the last such frame, and a quarter more).
            guess = min(width * height, bal.pixels + bal.pixels // 4 + 64 if bal.pixels
                        else width * height)
            taken = _POOL.take(_gbuffer_layout(guess, np.dtype(prefetch), weights)[1])
            fused = None
            if light is not None and taken is not None:
                # ... and the lighting's: the worker lights and shades its pixels right away
                lit = _POOL.take(_light_layout(len(light.lights), guess, prefetch, True)[1])
                if lit is not None:
                    fused = Fused(light, lit, bal)
            try:
                w.send({"op": "interpolate_merged", "inputs": inputs_ref, "best": best_ref,
                        "key_bits": buf.key_bits, "flip": buf.flip, "z_test": buf.z_test,
                        "share": bal.share, "dtype": np.dtype(prefetch).str, "size": size,
                        "token": token, "weights": weights,
                        "into": None if taken is None else (taken[0].name, len(taken[1])),
                        "light": None if fused is None else fused.message(flags)})
                interp = Prefetch(token, bal.share, np.dtype(prefetch).str,
                                  time.perf_counter(), weights, taken, fused)
            except (OSError, WorkerError):  # then the interpolation asks the worker itself
                pass
        try:
            try:
                a = w.answer()
            finally:
                if interp is not None and not w.pending:
                    # The draw was answered (well or not): the interpolation request is still
                    # out, for the interpolation stage to take — or for the next request to
                    # take and drop.
                    w.pending, w.prefetch = True, interp
            if tuple(a["share"]) != (h, n):     # (projected there: it must agree)
                raise WorkerError(f"the worker drew faces {tuple(a['share'])} of the "
                                  f"unclipped ones, this process expected {(h, n)}")
            _balance(_FACES, (nf, tuple(size), cull, z_test)).update(
                (t0 - t_sent) * 1e3, h, _since(t_sent, a), n - h, _lag(t0, a))
            buf.merge_when_read(w.blocks.views(a["out"])["best"])
            for k in FLAGS:
                flags[k] |= np.unpackbits(a["flags"][k], count=nf).view(bool)
            for k, value in a["counts"].items():
                counts[k] += value
            hidden = a["hidden"]
            counts["worker_ms"] = a["worker_ms"]
            if interp is not None:
                sent.append(interp)
        except WorkerError as exc:
            _failed("its share of the faces is drawn", exc)
            best = np.empty_like(buf.best)
            f2, c2, hidden, _ = R._rasterize_and_resolve(
                vert, clip_out, proj, size, tie_rule, z_test, cull, None, False,
                later_wins_ties=later_wins_ties, share=(h, n), buffers=(best,),
                resolve=False)
            # (not into this process's buffer, which the worker may be reading for the
            # interpolation whose answer will be dropped)
            buf.merge_when_read(best)
            for k in FLAGS:
                flags[k] |= f2[k]
            for k in ("rasterized", "fragments", "chunks"):
                counts[k] += c2[k]
        counts["join_ms"] = (time.perf_counter() - t0) * 1e3
        counts["worker_faces"] = n - h
        return hidden

    sent = []
    try:
        raster = R._rasterize_and_resolve(vert, clip_out, proj, size, tie_rule, z_test, cull,
                                          None, False, later_wins_ties=later_wins_ties,
                                          share=(0, h), buffers=buffers, join=join)
    finally:
        if w.pending and w.prefetch is None:   # this process failed mid-frame: the answer
            stop()                             # would be stale
    raster.counts["processes"] = 2
    raster.prefetch = sent[0] if sent else None
    return raster


# -- interpolate ----------------------------------------------------------------------------------
_TOKENS = itertools.count(1)


class Prefetch(NamedTuple):
    """An interpolation request sent as soon as this process drew its share (``_rasterize``),
    for ``Split`` to take (``RasterOut.prefetch``)."""

    token: int
    share: float            # this process's share of the visible pixels, as sent
    dtype: str              # the shading dtype it interpolates in
    t_sent: float
    weights: bool           # whether it keeps the barycentric weights
    taken: tuple | None     # (block, holder) of the pool block it writes its columns into
    fused: "Fused | None"   # the lighting it does in the same request


class Split:
    """The ``split`` of ``render._interpolate_fast``: the last visible pixels go to the
    worker."""

    def __init__(self, vert, size, raster=None):
        self.vert, self.size, self.raster = vert, size, raster
        self.w = self.held = None       # (not started: some face is clipped)
        self.locked = self.prefetched = False
        # The pool block of the prefetched interpolation (``outputs``), and its arrays; the
        # ``Fused`` lighting of its request.
        self.taken = self.pooled = self.fused = None

    def balance(self) -> _Balance:
        """The balance this split's share came from (a fused request's has its own kind)."""
        if self.fused is not None:
            return self.fused.bal
        return _balance(_PIXELS, (len(self.vert.faces), tuple(self.size), False))

    def start(self, attrs, pix, face, top_row, weights=True) -> int:
        n = len(pix)
        pf = getattr(self.raster, "prefetch", None)
        share = pf.share if pf is not None else self.balance().share
        self.n, self.m = n, (m := int(round(n * share)))
        self.rest = (attrs, pix[m:], face[m:], top_row[m:])
        self.token = next(_TOKENS)
        if not _LOCK.acquire(blocking=False):   # another thread's frame has the worker
            return n
        self.locked = True
        w = _WORKER
        if (pf is not None and w is not None and w.prefetch is pf
                and pf.dtype == attrs["wx"].dtype.str and pf.weights == weights):
            # The worker has been at it since the depth buffers were merged.
            self.w, self.token, self.t_sent, self.prefetched = w, pf.token, pf.t_sent, True
            self.taken, self.fused = pf.taken, pf.fused
            return m
        try:
            w = worker()
            inputs = dict(attrs, pix=pix[m:], face=face[m:], top_row=top_row[m:])
            w.send({"op": "interpolate", "inputs": w.blocks.put("interpolate", inputs),
                    "size": self.size, "token": self.token, "weights": weights}, self.vert)
            self.w = w
            self.t_sent = time.perf_counter()
        except (OSError, WorkerError) as exc:
            _failed("the pixels are interpolated", exc)
        return m

    def outputs(self, n: int, dtype, weights: bool):
        """The (3, n) position, normal and weights (or None) arrays to interpolate into: views
        of the pool block the worker writes its columns into, when it was sent one that holds
        them — else None (the caller makes its own; the worker's columns are copied in)."""
        if self.taken is None:
            return None
        layout, need = _gbuffer_layout(n, dtype, weights)
        if need > len(self.taken[1]):
            return None
        self.pooled = _pool_views(self.taken[1], layout)
        return tuple(self.pooled.get(k) for k in ("position", "normal", "weights"))

    def finish(self, position, normal, weights) -> None:
        """Fill the columns from m on (called also when this process's part failed: the
        worker's answer must be taken and the lock released); ``weights`` None: not kept."""
        if not self.locked:
            return
        m = self.m
        mine = (position[:, m:], normal[:, m:], None if weights is None else weights[:, m:])
        if (self.fused is not None and self.pooled is not None and
                self.pooled["position"] is position):
            # The worker is lighting its pixels too: its answer is the lighting stage's to
            # take (``light_factors``; ``settle`` if that does not come), the lock held since.
            self.fused.defer(self, mine)
            self.w.pixels_token = None
            self.held = (self.token, m, self.fused)
            return
        try:
            self._finish(position, mine)
        finally:
            self.locked = False
            _LOCK.release()

    def _finish(self, position, mine) -> None:
        m = self.m
        if self.w is not None:
            try:
                t0 = time.perf_counter()
                a = self.w.answer()
                if self.prefetched and (a["n"], a["m"]) != (self.n, m):
                    raise WorkerError(f"the worker found {a['n']} visible pixels and split at "
                                      f"{a['m']}, this process {self.n} and {m}")
                bal = self.balance()
                bal.update((t0 - self.t_sent) * 1e3, m, _since(self.t_sent, a), self.n - m,
                           _lag(t0, a))
                bal.pixels = self.n
                if not a.get("into"):
                    out = self.w.blocks.views(a["out"])
                elif self.pooled is None or self.pooled["position"] is not position:
                    # (written into the pool block, whose arrays these are not)
                    out = {k: v[:, m:] for k, v in _pool_views(self.taken[1], _gbuffer_layout(
                        self.n, position.dtype, mine[2] is not None)[0]).items()}
                else:
                    out = None                  # (written into these very arrays)
                for dst, k in zip(mine, ("position", "normal", "weights")):
                    if dst is not None and out is not None:
                        np.copyto(dst, out[k])
                self.w.pixels_token = self.token
                self.held = (self.token, m, None)   # the worker holds pixels m.. (GBuffer.split)
                return
            except WorkerError as exc:
                if self.w.pending:      # no answer (hung or dead): the worker is replaced
                    self.w.prefetch = None
                _failed("the pixels are interpolated", exc)
        self.interpolate_here(mine)

    def interpolate_here(self, mine) -> None:
        """The worker's pixels (from m on) interpolated in this process, into ``mine``."""
        attrs, pix, face, top_row = self.rest
        R = import_module("pipeline.render")
        R.interpolate_pixels(self.vert, attrs, pix, face, top_row, self.size, *mine)


class LightPlan(NamedTuple):
    """What the lighting stage of a one-mesh phong frame will ask (``light_factors``), known
    before the frame is drawn: with it, the worker lights and shades the pixels it
    interpolates in the same request (``Fused``)."""

    eye: tuple
    forward: tuple | None
    lights: tuple
    specular: str
    dtype: str
    shade: "ShadeSpec"
    two_sided: bool


class Fused:
    """The lighting part of a prefetched interpolation: the worker lights and shades its
    pixels as soon as it has interpolated them — no request between the two stages — writing
    into a pool block (``lit``) that the lighting stage joins its own rows to. Its answer is
    taken by the lighting stage (``light_factors``), or by ``settle``; the lock is held until
    then, and the G-buffer's worker columns are final only then."""

    def __init__(self, plan: LightPlan, lit, bal):
        self.plan, self.lit, self.bal = plan, lit, bal
        self.split = self.mine = None   # (set while its answer is out: ``defer``)

    def message(self, flags) -> dict:
        p = self.plan
        return {"eye": p.eye, "forward": p.forward, "lights": p.lights, "specular": p.specular,
                "shade": tuple(p.shade), "into": (self.lit[0].name, len(self.lit[1])),
                # (this process's share of the back faces: the worker ORs its own in)
                "back": np.packbits(flags["back"]) if p.two_sided else None}

    def defer(self, split, mine) -> None:
        self.split, self.mine = split, mine
        split.w.prefetch = self         # (any other request takes and drops the answer first)
        _PENDING.fused = self           # (``settle``: this thread's, until taken)

    @property
    def pending(self) -> bool:
        return self.split is not None

    def complete(self):
        """Take the worker's answer; if it failed, interpolate its pixels here. Returns the
        names of the lighting arrays it wrote (None: its lighting is not there). Releases
        the lock."""
        sp = self.split
        try:
            t0 = time.perf_counter()
            try:
                if sp.w.prefetch is not self:
                    raise WorkerError("the worker's answer was taken by another request")
                a = sp.w.answer()
                if (a["n"], a["m"]) != (sp.n, sp.m) or not a.get("into"):
                    raise WorkerError(f"the worker found {a['n']} visible pixels and split at "
                                      f"{a['m']}, this process {sp.n} and {sp.m}")
                self.bal.update((t0 - sp.t_sent) * 1e3, sp.m, _since(sp.t_sent, a),
                                sp.n - sp.m, _lag(t0, a))
                self.bal.pixels = sp.n
                sp.w.pixels_token = sp.token
                return a.get("light")
            except WorkerError as exc:
                if sp.w.pending:        # no answer (hung or dead): the worker is replaced
                    sp.w.prefetch = None
                _failed("the pixels are interpolated and lit", exc)
                sp.interpolate_here(self.mine)
                sp.held = None
                return None
        finally:
            sp.locked = False
            # (no reference cycle left: the frame's pool blocks go with its arrays)
            sp.fused, self.split, self.mine, self.lit = None, None, None, None
            _PENDING.fused = None
            _LOCK.release()


#: The ``Fused`` answer this thread's frame left out (``settle``).
_PENDING = threading.local()


def settle() -> None:
    """After the lighting stage of a frame, and when a frame ends (an error on the way
    included): the ``Fused`` answer that this thread left out, if that stage did not take it,
    is taken now — the G-buffer's worker columns are then final, the lock released."""
    fused = getattr(_PENDING, "fused", None)
    if fused is not None and fused.pending:
        fused.complete()


# -- lighting -------------------------------------------------------------------------------------
def _holds(w, token) -> bool:
    """The worker is idle, alive and still holds the pixels of interpolation ``token``."""
    return (w is not None and token is not None and w.pixels_token == token
            and not w.pending and w.alive())


class ShadeSpec(NamedTuple):
    """What a one-mesh scene's terms and colours depend on besides the light factors: the
    material, I_a and the shading precision."""

    material: object
    ambient: tuple
    dtype: str


def shaded_part(factors, spec: ShadeSpec, count: int):
    """The shading stage's terms at some pixels (``shade.combine``), their colours
    (``output.compose``) and 8-bit words (``output.pack_rgb8``), and combine's notes: pixel
    by pixel the numbers the shade stage and the Frame compute from all the factors."""
    from . import output, shade
    notes = []
    terms = shade.combine(factors, spec.material, spec.ambient, count,
                          np.dtype(spec.dtype).type, notes)
    lit = output.compose(terms)
    return terms, lit, output.pack_rgb8(lit), notes


def light_factors(held, P, n, flip, eye, forward, lights, specular, dtype, shade=None):
    """``shade.light_factors(P, n, ...)`` at every visible pixel, the worker computing it at
    the pixels it interpolated (``held`` = GBuffer.split: (token, m, fused), it holds pixels
    m..) from the positions and normals it kept — nothing is copied to it but ``flip``, the
    two-sided flags of its pixels (``n`` here is already flipped). The same arrays as one
    call. ``fused``: the ``Fused`` of the interpolation's request, in which the worker lit
    them already (its answer is taken here), or None.

    ``shade``: the ``ShadeSpec`` of a one-mesh scene. Each process then also computes the
    shading stage's terms, colours and 8-bit words at its pixels (the worker in the same
    request): returns (factors, (spec, joined terms with "composed", notes)) — the terms for
    ``render._combine`` to take if the material is still that one — else (factors, None)."""
    from . import shade as shading
    token, m, fused = held
    w = _WORKER
    if fused is not None and fused.pending:
        plan = fused.plan
        forward_key = None if forward is None else tuple(float(f) for f in forward)
        # (what the worker lit with: the flip is the plan's own back faces)
        if (shade is not None and plan[:6] == (tuple(eye), forward_key, tuple(lights), specular,
                                               np.dtype(dtype).str, shade)
                and m == fused.split.m and len(P) == fused.split.n):
            return _fused_factors(fused, P, n, eye, forward, lights, specular, dtype, shade)
        fused.complete()                # (not what is asked: taken, then asked anew)
    if not _holds(w, token) or m == 0 or m == len(P) or \
            not _LOCK.acquire(blocking=False):
        return shading.light_factors(P, n, eye, forward, lights, specular, dtype), None
    try:
        return _light_factors(w, token, m, P, n, flip, eye, forward, lights, specular, dtype,
                              shade)
    finally:
        _LOCK.release()


def _fused_factors(fused, P, n, eye, forward, lights, specular, dtype, spec):
    """``light_factors`` when the worker lit its pixels in the interpolation's request
    (``Fused``): this process lights and shades its own (:m) into the same pool block."""
    from . import shade
    total, m = len(P), fused.split.m
    if m == 0 or m == total:    # (one visible pixel: nothing to join — all of it here)
        fused.complete()
        return shade.light_factors(P, n, eye, forward, lights, specular, dtype), None
    layout, need = _light_layout(len(lights), total, dtype, True)
    views = (_pool_views(fused.lit[1], layout) if need <= len(fused.lit[1]) else
             _pool_views(np.empty(need, np.uint8), layout))     # (the worker did not light)
    own = shade.light_factors(P[:m], n[:m], eye, forward, lights, specular, dtype)
    own_shaded = shaded_part(own, spec, m)
    mine = _write_part(views, own, own_shaded, slice(0, m))
    if fused.complete() != mine:        # (its G-buffer columns are there now in any case)
        rest = shade.light_factors(P[m:], n[m:], eye, forward, lights, specular, dtype)
        _write_part(views, rest, shaded_part(rest, spec, total - m), slice(m, total))
    return _joined(views, own, own_shaded, total, spec)


def _joined(views, own, own_shaded, total, spec):
    """(factors, (spec, terms with "composed", notes)) of the joined arrays ``views``."""
    from . import shade
    factors = [None if f is None else
               {k: (views[f"{k}{i}"] if k in _FACTOR_KEYS and v is not None else v)
                for k, v in f.items()} for i, f in enumerate(own)]
    if own_shaded is None:
        return factors, None
    terms, _, _, notes = own_shaded
    # combine's ambient is one colour, broadcast: the same over all the pixels (m >= 1)
    joined = {"ambient": np.broadcast_to(terms["ambient"][0], (total, 3))}
    for key in ("diffuse", "specular"):
        joined[key] = [None if t is None else shade.ScaledColor(views[f"{key}{i}"], t.rgb)
                       for i, t in enumerate(terms[key])]
    joined["composed"] = (views["lit"].T, views["words"])
    return factors, (spec, joined, notes)


def _light_factors(w, token, m, P, n, flip, eye, forward, lights, specular, dtype, spec):
    from . import shade
    # This process lights (and shades) pixels :cut, the worker cut.. of those it holds (m..):
    # the split has its own balance (the worker is slower per pixel here).
    total = len(P)
    bal = _balance(_LIGHT, (total, spec is not None))
    cut = max(m, min(total - 1, int(round(total * bal.share))))
    try:
        # The joined results, in a block of this process's pool: the worker writes its rows
        # cut.. there, this process its rows :cut (nothing is copied out of the worker's).
        layout, nbytes = _light_layout(len(lights), total, dtype, spec is not None)
        taken = _POOL.take(nbytes)
        if taken is not None:
            views = _pool_views(taken[1], layout)
        else:   # (the pool is full: joined here, the worker's rows copied out of its block)
            views = _pool_views(np.empty(nbytes, np.uint8), layout)
        msg = {"op": "light", "token": token, "eye": tuple(float(e) for e in eye),
               "forward": forward, "lights": tuple(lights), "specular": specular,
               "start": cut - m,
               "flip": (w.blocks.put("flip", {"flip": flip[cut:]})
                        if flip is not None and flip[cut:].any() else None),
               "shade": None if spec is None else tuple(spec),
               "into": None if taken is None else (taken[0].name, layout),
               "layout": (layout, nbytes), "at": cut}
        w.send(msg)
        t_sent = time.perf_counter()
    except (OSError, WorkerError) as exc:
        _failed("the light factors are computed", exc)
        return shade.light_factors(P, n, eye, forward, lights, specular, dtype), None
    m = cut                             # (from here on: this process's share)
    own = shade.light_factors(P[:m], n[:m], eye, forward, lights, specular, dtype)
    own_shaded = None if spec is None else shaded_part(own, spec, m)    # (while it works)
    mine = _write_part(views, own, own_shaded, slice(0, m))
    try:
        t0 = time.perf_counter()
        a = w.answer()
        bal.update((t0 - t_sent) * 1e3, m, _since(t_sent, a), total - m, _lag(t0, a))
        if a["wrote"] != mine:
            raise WorkerError(f"the worker wrote {a['wrote']}, this process {mine}")
        if taken is None:
            theirs = w.blocks.views(a["out"])
            for name in mine:
                views[name][..., m:] = theirs[name][..., m:]
    except WorkerError as exc:
        _failed("the light factors are computed", exc)
        rest = shade.light_factors(P[m:], n[m:], eye, forward, lights, specular, dtype)
        _write_part(views, rest, None if spec is None else shaded_part(rest, spec, total - m),
                    slice(m, total))
    return _joined(views, own, own_shaded, total, spec)


def _gbuffer_layout(n: int, dtype, weights: bool):
    """``_layout`` of the fast interpolation's (3, n) position, normal (and weights) arrays:
    a function of n, so that both processes find the same arrays in a pool block."""
    keys = ("position", "normal", "weights") if weights else ("position", "normal")
    return _layout({k: ((3, n), np.dtype(dtype)) for k in keys})


#: The per-pixel arrays of one light's ``shade.light_factors`` (the rest are per light).
_FACTOR_KEYS = ("nl", "log_base", "att")


def _light_layout(n_lights: int, total: int, dtype, shaded: bool):
    """``_layout`` of the joined lighting results of ``total`` pixels: every per-pixel
    factor of every light (those a frame does not have — a light of intensity 0, no
    attenuation — are not written), and with ``shaded`` each light's diffuse and specular
    scale, the colours (3, total) and the 8-bit words."""
    arrays = {}
    for i in range(n_lights):
        for k in _FACTOR_KEYS + (("diffuse", "specular") if shaded else ()):
            arrays[f"{k}{i}"] = ((total,), dtype)
    if shaded:
        arrays["lit"] = ((3, total), dtype)
        arrays["words"] = ((total,), "<u4")
    return _layout(arrays)


def _write_part(views, factors, shaded, rows: slice) -> list:
    """Write one process's light factors (and ``shaded_part``) for pixels ``rows`` into the
    joined arrays ``views``; returns the names written (both processes write the same)."""
    names = []
    for i, f in enumerate(factors):
        for k in _FACTOR_KEYS:
            if f is not None and f[k] is not None:
                views[f"{k}{i}"][rows] = f[k]
                names.append(f"{k}{i}")
    if shaded is not None:
        terms, lit, words, _ = shaded
        for key in ("diffuse", "specular"):
            for i, t in enumerate(terms[key]):
                if t is not None:
                    views[f"{key}{i}"][rows] = t.scale
                    names.append(f"{key}{i}")
        views["lit"][:, rows] = lit.T
        views["words"][rows] = words
        names += ["lit", "words"]
    return names
