"""Every buffer of every mode and option, bit for bit: this working tree against another commit,
or this tree's two fast paths against each other.

    python scripts/compare_buffers.py OLD_REV [--keep DIR] [--work]
    python scripts/compare_buffers.py --backends [--keep DIR]

OLD_REV's ``pipeline/`` is exported with ``git archive`` into a temporary folder; each tree renders
the same list of scenes and options in a fresh process and writes every buffer (colour, rgb8,
depth, face, mesh, coverage, bary, normal, position, front, every term, per-vertex and per-face
arrays, the stage records' names / counts / skip reasons, ``explain`` at some pixels) to an
``.npz``; then the two files are compared array by array with ``np.array_equal`` (NaN-aware).
Exit status 0 when everything is identical. Only the public API is used, so any two versions of
the engine can be compared. The counts that describe a backend's work rather than the frame
(triangles rasterized, fragments, chunks, back faces hierarchical z rejected: the compiled path
draws every kept triangle) are compared only with ``--work``.

``--backends``: this tree twice, in processes with ``PIPELINE_BACKEND=numpy`` and
``PIPELINE_BACKEND=compiled`` (the NumPy fast path and the compiled kernels, which must agree bit
for bit). For OLD_REV, both trees run with the environment's ``PIPELINE_BACKEND`` (default auto;
a tree from before the compiled backend runs NumPy).
"""
from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

DUMP = r'''
import sys, json
sys.path.insert(0, sys.argv[1])
import numpy as np, trimesh
import pipeline
assert pipeline.__file__.startswith(sys.argv[1]), pipeline.__file__
from pipeline import (Camera, DirectionalLight, Material, Mesh, PointLight, Scene, render)
from pipeline import depth as _depth, rasterize as _rz, shade as _shade

out = {}
ico = trimesh.creation.icosphere(subdivisions=4)
mat = Material(color=(0.8, 0.5, 0.3), ka=0.1, kd=0.6, ks=0.5, n=40)
mat2 = Material(color=(0.2, 0.6, 0.9), ka=0.2, kd=0.7, ks=0.3, n=12, specular_color=(1, .9, .8))

def scenes():
    s = Scene([Mesh(ico.vertices, ico.faces, normals=ico.vertices, material=mat)],
              [DirectionalLight((-0.4, -0.6, -0.7)), PointLight(position=(2, 3, 2))])
    yield "sphere", s, Camera.look_at(eye=(0, 0, 3), target=(0, 0, 0), fov=35)
    box = trimesh.creation.box()
    tr = np.eye(4); tr[:3, 3] = (0.6, 0.2, -0.5)
    s2 = Scene([Mesh(ico.vertices, ico.faces, material=mat),
                Mesh(box.vertices, box.faces, material=mat2, transform=tr, name="box")],
               [PointLight(position=(1, 2, 3), color=(1, .8, .6), attenuation=(0.5, 0.2, 0.1)),
                DirectionalLight((0.3, -1, -0.2), intensity=0.7),
                DirectionalLight((0, 0, -1), intensity=0.0)], ambient=(0.3, 0.3, 0.4),
               background=(0.1, 0.2, 0.3))
    yield "two", s2, Camera.look_at(eye=(1.5, 1.0, 2.5), target=(0, 0, 0), fov=40)
    # near-plane clipping: the camera inside the box
    big = trimesh.creation.box(extents=(4, 4, 4))
    s3 = Scene([Mesh(big.vertices, big.faces, material=mat2),
                Mesh(ico.vertices * 0.5, ico.faces, material=mat)],
               [PointLight(position=(0.5, 0.5, 0.5))])
    yield "inside", s3, Camera.look_at(eye=(0.3, 0.2, 1.9), target=(0, 0, 0), fov=70, near=0.2)
    yield "ortho", s, Camera.orthographic(eye=(0.5, 2, 3), target=(0, 0, 0), height=2.5)

# (indices 2 and 8 are the float32 renders)
OPTIONS = [dict(), dict(conventions="vtk"), dict(precision="float32"),
           dict(specular="phong"), dict(two_sided=True), dict(cull_backfaces=True),
           dict(tie_rule="bottom-left"), dict(unlit="face"),
           dict(conventions="vtk", precision="float32")]
OVERRIDES = {"raster": dict(overrides={"edge_function": _rz.edge_function,
                                       "depth_test": _depth.depth_test_less}),
             "shading": dict(overrides={"diffuse": _shade.diffuse,
                                        "specular_blinn": _shade.specular_blinn,
                                        "specular_phong": _shade.specular_phong}),
             "bary": dict(overrides={"perspective_barycentrics": _rz.perspective_barycentrics})}

WORK = ("rasterized", "fragments", "chunks", "hidden_z_rejected")

def dump(tag, f):
    out[tag + "/color"] = f.color
    out[tag + "/rgb8"] = np.ascontiguousarray(f.rgb8())
    for k in ("depth", "face", "mesh", "coverage", "bary", "normal", "position", "front"):
        out[f"{tag}/{k}"] = getattr(f, k)
    for k in f.terms:
        out[f"{tag}/terms/{k}"] = f.terms[k]
    for k, v in f.vertices.items():
        out[f"{tag}/vertices/{k}"] = v
    for k, v in f.triangles.items():
        out[f"{tag}/triangles/{k}"] = v
    recs = [(r.name, r.skipped, sorted((k, str(v)) for k, v in r.counts.items() if k not in WORK))
            for r in f.stages]
    out[tag + "/stages"] = np.array(json.dumps(recs))
    out[tag + "/work"] = np.array(json.dumps([(r.name, r.notes, sorted(
        (k, str(v)) for k, v in r.counts.items() if k in WORK)) for r in f.stages]))
    W, H = f.size
    vis = np.argwhere(f.face >= 0)
    picks = [(W // 2, H // 2), (0, 0)] + [(int(x), int(y)) for y, x in vis[:: max(1, len(vis) // 3)][:4]]
    for x, y in picks:
        out[f"{tag}/explain/{x},{y}"] = np.array(str(f.explain(x, y)))

for name, scene, cam in scenes():
    for mode in pipeline.MODES:
        for i, opt in enumerate(OPTIONS):
            if i and mode in ("minimal",) and i > 3:
                continue
            dump(f"{name}/{mode}/{i}", render(scene, cam, mode, (96, 72), cache=False, **opt))
        for key, opt in OVERRIDES.items():
            dump(f"{name}/{mode}/{key}", render(scene, cam, mode, (64, 48), cache=False, **opt))
# A bigger frame: hierarchical z at work (back faces rejected behind the front ones).
big = Scene([Mesh(trimesh.creation.icosphere(subdivisions=5).vertices,
                  trimesh.creation.icosphere(subdivisions=5).faces, material=mat)],
            [PointLight(position=(2, 3, 2))])
for mode in ("zbuffer", "gouraud", "phong"):
    for i, opt in enumerate((dict(), dict(conventions="vtk", precision="float32"))):
        f = render(big, Camera.look_at(eye=(0, 0, 3), target=(0, 0, 0), fov=40), mode,
                   (400, 300), cache=False, **opt)
        numpy_path = getattr(f.stage("rasterize"), "backend", None) in (None, "numpy")
        assert mode == "zbuffer" or not numpy_path or f.stage("rasterize").counts["hidden_z_rejected"] > 0
        dump(f"big/{mode}/{i}", f)
# The stage cache: a material change, a light move, a camera change, back again.
scene, cam = next(scenes())[1:]
for step in range(4):
    if step == 1:
        scene.meshes[0].material = mat2
    if step == 2:
        scene.lights[1] = PointLight(position=(-2, 1, 2))
    if step == 3:
        cam = Camera.look_at(eye=(0.2, 0.1, 3), target=(0, 0, 0), fov=35)
    for mode in ("flat", "gouraud", "phong"):
        dump(f"cache/{step}/{mode}", render(scene, cam, mode, (80, 60)))
np.savez_compressed(sys.argv[2], **out)
print(len(out))
'''


def dump(tree: Path, target: Path, backend: str | None = None) -> int:
    env = dict(os.environ)
    if backend:
        env["PIPELINE_BACKEND"] = backend
    run = subprocess.run([sys.executable, "-c", DUMP, str(tree), str(target)],
                         capture_output=True, text=True, cwd=tree, env=env)
    if run.returncode:
        sys.exit(f"{tree}: the dump failed:\n{run.stderr[-3000:]}")
    return int(run.stdout.split()[-1])


def main(argv=None) -> int:
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", nargs="?", help="the commit to compare with (any git revision)")
    ap.add_argument("--backends", action="store_true",
                    help="compare this tree's NumPy and compiled backends instead")
    ap.add_argument("--keep", help="folder to keep the two .npz files in")
    ap.add_argument("--work", action="store_true",
                    help="also compare the counts of the backends' work (see above)")
    args = ap.parse_args(argv)
    if bool(args.old) == args.backends:
        ap.error("give OLD_REV or --backends (one of them)")
    here = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        old, files = Path(tmp) / "old", Path(args.keep or tmp)
        old.mkdir()
        files.mkdir(parents=True, exist_ok=True)
        if args.backends:
            dump(here, files / "old.npz", "numpy")
            dump(here, files / "new.npz", "compiled")
        else:
            tar = subprocess.run(["git", "archive", args.old, "pipeline"], cwd=here,
                                 capture_output=True, check=True).stdout
            tarfile.open(fileobj=io.BytesIO(tar)).extractall(old)
            dump(old, files / "old.npz")
            dump(here, files / "new.npz")
        a, b = np.load(files / "old.npz"), np.load(files / "new.npz")
        bad = sorted(set(a.files) ^ set(b.files))
        for k in sorted(set(a.files) & set(b.files)):
            if k.endswith("/work") and not args.work:
                continue
            x, y = a[k], b[k]
            same = x.shape == y.shape and x.dtype == y.dtype and (
                np.array_equal(x, y, equal_nan=x.dtype.kind == "f"))
            if not same:
                bad.append(k)
        for k in bad[:40]:
            print("DIFFERENT:", k)
        groups = sorted({k.rsplit("/", 1)[0].split("/terms")[0].split("/explain")[0]
                         .split("/vertices")[0].split("/triangles")[0] for k in bad})
        if groups:
            print("renders that differ:", ", ".join(groups))
        print(f"{len(a.files)} arrays compared, {len(bad)} differ")
        return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
