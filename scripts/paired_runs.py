"""Paired runs: is a change faster? The headline frame, timed alternately at another commit and
in this working tree, each run in a fresh process.

    python scripts/paired_runs.py OLD_REV [--rounds 6] [--mode phong] [--material]

Each run: the benchmark's headline scene (98,560-face sphere, one point light, 512x512, phong,
float32, ``conventions="vtk"``, ``rgb8`` included), 10 warm-up frames, then the median of 30
frames — full frames (``cache=False``), or with ``--material`` material-only updates (the stage
cache keeps everything up to lighting; a new k_s each frame). Old and new alternate
``--rounds`` times, so that the machine's drifts hit both; the figures are the medians per side,
their ratio, and the mean of the paired differences (new - old). OLD_REV's files are exported
with ``git archive`` into a temporary folder (its ``pipeline/`` and ``explorer/``).
"""
from __future__ import annotations

import argparse
import io
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

FRAME = r"""
import sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
import pipeline
assert pipeline.__file__.startswith(sys.argv[1]), pipeline.__file__
from dataclasses import replace
from explorer.bench import sphere_scene
from pipeline import render
scene, cam = sphere_scene(112)
mode, material = sys.argv[2], sys.argv[3] == "1"
kw = dict(cache=material, precision="float32", conventions="vtk",
          specular="phong")
mat = scene.meshes[0].material
def frame(i):
    if material:
        scene.meshes[0].material = replace(mat, ks=0.2 + 0.01 * (i % 50))
    return render(scene, cam, mode, (512, 512), **kw).rgb8()
for i in range(10):
    frame(i)
t = []
for i in range(30):
    t0 = time.perf_counter()
    frame(i)
    t.append((time.perf_counter() - t0) * 1e3)
print(np.median(t))
"""


def frame_ms(tree: Path, mode: str, material: bool) -> float:
    out = subprocess.run([sys.executable, "-c", FRAME, str(tree), mode, "1" if material else "0"],
                         capture_output=True, text=True, check=True, cwd=tree)
    return float(out.stdout.split()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", help="the commit to compare with (any git revision)")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--mode", default="phong", choices=("minimal", "zbuffer", "flat", "gouraud",
                                                        "phong"))
    ap.add_argument("--material", action="store_true",
                    help="time material-only updates instead of full frames")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error("--rounds must be >= 1")
    here = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        old.mkdir()
        made = subprocess.run(["git", "archive", args.old, "pipeline", "explorer"], cwd=here,
                              capture_output=True)
        if made.returncode:
            ap.error(f"cannot export {args.old!r}: {made.stderr.decode().strip()}")
        tarfile.open(fileobj=io.BytesIO(made.stdout)).extractall(old)
        olds, news, diffs = [], [], []
        for i in range(args.rounds):
            a = frame_ms(old, args.mode, args.material)
            b = frame_ms(here, args.mode, args.material)
            olds.append(a)
            news.append(b)
            diffs.append(b - a)
            print(f"round {i + 1}: old {a:.2f} ms  new {b:.2f} ms  ({b - a:+.2f})", flush=True)
    wins = sum(d < 0 for d in diffs)
    mo, mn = statistics.median(olds), statistics.median(news)
    print(f"median old {mo:.2f} ms, new {mn:.2f} ms: new/old {mn / mo:.3f}; mean new - old "
          f"{statistics.mean(diffs):+.2f} ms; new faster in {wins} of {len(diffs)} rounds")
    return 0


if __name__ == "__main__":
    sys.exit(main())
