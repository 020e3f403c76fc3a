"""Both cores: independent blocks of one stage run in two threads.

NumPy releases the GIL inside its loops (arithmetic, ``take``, ``flatnonzero``, sorting), so two
threads working on different blocks of the same stage really run at once — the same two cores
that Mesa's llvmpipe uses for the reference renders. Every parallel stage is written so that the
result does not depend on the order in which blocks finish: blocks write disjoint slices of
preallocated outputs, or return values that the caller combines in block order. A frame is
therefore bit-identical with 1 or 2 threads (tests check it).

- ``threads()``: how many threads the engine uses: the ``PIPELINE_THREADS`` environment variable
  if set (1 turns threading off), else min(2, cores). ``set_threads(k)`` changes it at run time.
- ``map_ordered(fn, items)``: ``[fn(x) for x in items]``, in parallel when there is more than one
  item and more than one thread; results in item order.
- ``imap_ordered(fn, items, ahead)``: the same as a generator that keeps at most ``ahead`` items in
  flight, so big per-item results (fragments) never all exist at once.

If the process cannot start threads (a sandbox with a tight address-space limit), everything runs
in the calling thread.
"""
from __future__ import annotations

import os
import threading
from collections import deque
from concurrent.futures import ThreadPoolExecutor


def _default_threads() -> int:
    env = os.environ.get("PIPELINE_THREADS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            raise ValueError(f"PIPELINE_THREADS must be a positive integer, got {env!r}") from None
    return max(1, min(2, os.cpu_count() or 1))


_threads = _default_threads()
_pool: ThreadPoolExecutor | None = None
_lock = threading.Lock()


def threads() -> int:
    """Number of threads the engine's parallel stages use."""
    return _threads


def set_threads(k: int) -> int:
    """Use ``k`` (>= 1) threads from now on; returns the previous setting."""
    global _threads, _pool
    if int(k) < 1:
        raise ValueError(f"threads must be >= 1, got {k!r}")
    with _lock:
        old, _threads = _threads, int(k)
        if _pool is not None and _pool._max_workers != _threads:
            _pool.shutdown(wait=False)
            _pool = None
    return old


def _get_pool() -> ThreadPoolExecutor | None:
    global _pool, _threads
    if _threads < 2:
        return None
    with _lock:
        if _pool is None:
            try:
                _pool = ThreadPoolExecutor(_threads, thread_name_prefix="pipeline")
                _pool.submit(int).result()    # make sure a worker thread really starts
            except RuntimeError:              # "can't start new thread": stay serial
                _pool, _threads = None, 1
        return _pool


def map_ordered(fn, items) -> list:
    """``[fn(x) for x in items]``, computed by the pool when that can help."""
    items = list(items)
    pool = _get_pool() if len(items) > 1 else None
    if pool is None:
        return [fn(x) for x in items]
    return list(pool.map(fn, items))


def imap_ordered(fn, items, ahead: int | None = None):
    """Yield ``fn(x)`` for each item in order, with at most ``ahead`` (default: threads + 1)
    computed in advance."""
    pool = _get_pool()
    if pool is None:
        for x in items:
            yield fn(x)
        return
    ahead = ahead or _threads + 1
    pending: deque = deque()
    for x in items:
        pending.append(pool.submit(fn, x))
        if len(pending) >= ahead:
            yield pending.popleft().result()
    while pending:
        yield pending.popleft().result()
