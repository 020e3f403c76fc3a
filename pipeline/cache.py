"""The stage cache: a stage whose inputs did not change is not run again.

Every stage's output is stored with a key made of exactly the inputs it depends on (meshes and
their versions, camera, size, options, lights, materials, the shader...). When the key is unchanged
the stored output is reused and the stage record says ``skipped='cached: ...'``. So a k_s slider
re-runs ``shade`` and ``output`` only; moving a light re-runs ``lighting`` too (the G-buffer —
visible face, position and normal per pixel — is kept: deferred shading); a new shader function
re-runs ``shade`` only (functions are keys by identity: the same function object is the same
shader). The cache lives on the Scene object (the last two keys per stage), so separate scenes
(e.g. separate app sessions) never share.
"""
from __future__ import annotations

import time

from .frame import StageRecord


class StageCache:
    """Stage outputs with the keys they were computed from: the last ``keep`` keys per stage
    (2: switching back and forth — minimal vs zbuffer, textbook vs vtk conventions, two
    cameras — finds both cached)."""

    def __init__(self, keep: int = 2):
        self.keep = keep
        self.entries: dict = {}           # stage name -> list of (key, value), newest last

    def has(self, name, key) -> bool:
        """Whether stage ``name`` holds an output for ``key`` (``run`` would reuse it)."""
        return any(k == key for k, _ in self.entries.get(name, ()))

    def run(self, name, key, compute, records, counts=None):
        """The output of stage ``name`` for ``key``: the stored one, or ``compute()`` (timed);
        appends the stage's record to ``records`` (``counts(output)`` its numbers)."""
        slot = self.entries.setdefault(name, [])
        for i, (k, value) in enumerate(slot):
            if k == key:
                slot.append(slot.pop(i))  # most recently used last
                records.append(StageRecord(name, 0.0, counts(value) if counts else {},
                                           "cached: its inputs did not change since the last "
                                           "render"))
                return value
        t0 = time.perf_counter()
        value = compute()
        ms = (time.perf_counter() - t0) * 1e3
        records.append(StageRecord(name, ms, counts(value) if counts else {}, None))
        slot.append((key, value))
        del slot[:-self.keep]
        return value


def scene_cache(scene) -> StageCache:
    """The scene's own StageCache (made on first use)."""
    cache = scene.__dict__.get("_stage_cache")
    if cache is None:
        cache = StageCache()
        scene.__dict__["_stage_cache"] = cache
    return cache
