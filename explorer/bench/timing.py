"""Timing for the benchmarks: medians of repeats, several callables timed round-robin, and the
progress bar of a long part.

The machine is shared and noisy: compare medians, and ratios of configurations timed
interleaved in the same run (slow drifts of the machine then hit them alike).
"""
from __future__ import annotations

import statistics
import sys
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


def progress_bar(total, desc, enabled):
    """A tqdm bar of ``total`` configurations on stderr, or one that shows nothing (``enabled``
    false, or no tqdm): ``update()``, ``set_postfix_str(s)``, ``close()``."""
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency of the benchmark
        tqdm = None
    if tqdm is None or not enabled:
        class _Null:
            def update(self, n=1):
                pass

            def set_postfix_str(self, s):
                pass

            def close(self):
                pass
        return _Null()
    return tqdm(total=total, desc=desc, unit="cfg", file=sys.stderr, dynamic_ncols=True,
                mininterval=1.0)
