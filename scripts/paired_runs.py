"""Paired runs: is a change faster? The headline frame, timed alternately at another commit and
in this working tree, each run in a fresh process.

    python scripts/paired_runs.py OLD_REV [--rounds 6] [--processes 2]

Each run: the benchmark's headline scene (98,560-face sphere, one point light, 512x512, phong,
float32, ``conventions="vtk"``, ``cache=False``, ``rgb8`` included), 10 warm-up frames, then
the median of 30 frames. Old and new alternate ``--rounds`` times, so that the machine's drifts
hit both; the mean of the paired differences (new - old) is the figure the performance page
quotes for single changes. OLD_REV is checked out in a temporary ``git worktree``.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

FRAME = r"""
import sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
import pipeline
assert pipeline.__file__.startswith(sys.argv[1]), pipeline.__file__
from explorer.bench import sphere_scene
from pipeline import render
scene, cam = sphere_scene(112)
kw = dict(cache=False, precision="float32", conventions="vtk", specular="phong",
          processes=int(sys.argv[2]))
for _ in range(10):
    render(scene, cam, "phong", (512, 512), **kw).rgb8()
t = []
for _ in range(30):
    t0 = time.perf_counter()
    render(scene, cam, "phong", (512, 512), **kw).rgb8()
    t.append((time.perf_counter() - t0) * 1e3)
print(np.median(t))
"""


def frame_ms(tree: Path, processes: int) -> float:
    out = subprocess.run([sys.executable, "-c", FRAME, str(tree), str(processes)],
                         capture_output=True, text=True, check=True, cwd=tree)
    return float(out.stdout.split()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", help="the commit to compare with (any git revision)")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--processes", type=int, choices=(1, 2), default=2)
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error("--rounds must be >= 1")
    here = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        made = subprocess.run(["git", "worktree", "add", "-q", "--detach", str(old), args.old],
                              cwd=here, capture_output=True, text=True)
        if made.returncode:
            ap.error(f"cannot check out {args.old!r}: {made.stderr.strip()}")
        try:
            diffs = []
            for i in range(args.rounds):
                a, b = frame_ms(old, args.processes), frame_ms(here, args.processes)
                diffs.append(b - a)
                print(f"round {i + 1}: old {a:.2f} ms  new {b:.2f} ms  ({b - a:+.2f})",
                      flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old)], cwd=here)
    wins = sum(d < 0 for d in diffs)
    print(f"mean new - old: {statistics.mean(diffs):+.2f} ms; new faster in {wins} of "
          f"{len(diffs)} rounds")
    return 0


if __name__ == "__main__":
    sys.exit(main())
