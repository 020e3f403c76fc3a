"""Paired runs: is a change faster? The headline frame, timed alternately at another commit and
in this working tree, each run in a fresh process.

    python scripts/paired_runs.py OLD_REV [--rounds 6] [--mode phong] [--material]
    python scripts/paired_runs.py OLD_REV --same-process [--frames 200]

Each run: the benchmark's headline scene (98,560-face sphere, one point light, 512x512, phong,
float32, ``conventions="vtk"``, ``rgb8`` included), 10 warm-up frames, then the median of 30
frames — full frames (``cache=False``), or with ``--material`` material-only updates (the stage
cache keeps everything up to lighting; a new k_s each frame). Old and new alternate
``--rounds`` times, so that the machine's drifts hit both; the figures are the medians per side,
their ratio, and the mean of the paired differences (new - old). OLD_REV's files are exported
with ``git archive`` into a temporary folder (its ``pipeline/`` and ``explorer/``).

``--same-process``: on a loaded machine, fresh processes minutes apart see different machines.
This imports OLD_REV's engine as the package ``pipeline_old`` next to this tree's ``pipeline``
in ONE process and alternates their full frames one by one (the same scene, rebuilt with each
package's classes), so every drift hits both alike; it prints both medians and the median of
the per-pair ratios new/old.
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
try:
    from explorer.bench.scene import sphere_scene
except ImportError:  # a revision from before explorer/ was laid out by part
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


SAME = r"""
import sys, time, statistics
sys.path.insert(0, sys.argv[1]); sys.path.insert(0, sys.argv[2])
import numpy as np
import pipeline, pipeline_old
from dataclasses import asdict
try:
    from explorer.bench.scene import sphere_scene
except ImportError:  # a revision from before explorer/ was laid out by part
    from explorer.bench import sphere_scene
new_scene, cam = sphere_scene(112)
m, L = new_scene.meshes[0], new_scene.lights[0]
P = pipeline_old
old_scene = P.Scene([P.Mesh(m.vertices, m.faces, normals=m.normals,
                            material=P.Material(**asdict(m.material)))],
                    [P.PointLight(position=L.position, color=L.color, intensity=L.intensity)],
                    ambient=new_scene.ambient, background=new_scene.background)
old_cam = P.Camera.look_at(cam.eye, cam.target, cam.up, fov=cam.fov, near=cam.near, far=cam.far)
kw = dict(cache=False, precision="float32", conventions="vtk", specular="phong")
mode, n = sys.argv[3], int(sys.argv[4])
a = P.render(old_scene, old_cam, mode, (512, 512), **kw).rgb8()
b = pipeline.render(new_scene, cam, mode, (512, 512), **kw).rgb8()
assert np.array_equal(a, b), "the two engines draw different frames"
told, tnew = [], []
for i in range(n + 10):
    for eng, sc, c, out in ((P, old_scene, old_cam, told), (pipeline, new_scene, cam, tnew))[::1 if i % 2 else -1]:
        t0 = time.perf_counter()
        eng.render(sc, c, mode, (512, 512), **kw).rgb8()
        if i >= 10:
            out.append((time.perf_counter() - t0) * 1e3)
r = [b / a for a, b in zip(told, tnew)]
print(f"{n} alternating pairs: median old {statistics.median(told):.2f} ms, new "
      f"{statistics.median(tnew):.2f} ms; median of the per-pair ratios new/old "
      f"{statistics.median(r):.3f} (quartiles {np.percentile(r, 25):.3f}-{np.percentile(r, 75):.3f})")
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
    ap.add_argument("--same-process", action="store_true",
                    help="both engines in one process, frames alternating (see above)")
    ap.add_argument("--frames", type=int, default=200, help="pairs timed with --same-process")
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
        if args.same_process:
            (old / "pipeline").rename(old / "pipeline_old")
            run = subprocess.run([sys.executable, "-c", SAME, str(here), str(old), args.mode,
                                  str(args.frames)], capture_output=True, text=True, cwd=here)
            print(run.stdout.strip() or run.stderr[-2000:])
            return run.returncode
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
