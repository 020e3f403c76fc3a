"""Timing for the benchmarks: medians of repeats, and several callables timed round-robin.

The machine is shared and noisy: compare medians, and ratios of configurations timed
interleaved in the same run (slow drifts of the machine then hit them alike).
"""
from __future__ import annotations

import statistics
import time


def median_ms(fn, repeats: int, warmup: int = 0):
    """Run ``fn`` ``warmup`` times untimed, then ``repeats`` times; (median ms, list of ms)."""
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(ts), ts


def interleaved(fns: dict, repeats: int, warmup: int = 1):
    """Time several callables round-robin (so slow drifts of a shared machine hit all alike).
    Returns {name: (median ms, [ms...])}."""
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    out = {k: [] for k in fns}
    for _ in range(max(1, repeats)):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            out[k].append((time.perf_counter() - t0) * 1e3)
    return {k: (statistics.median(v), v) for k, v in out.items()}
