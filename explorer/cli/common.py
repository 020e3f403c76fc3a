"""What every ``explorer`` subcommand shares: the options of the commands that render a catalog
scene (``add_scene_options``, ``add_out_option``, ``parse_size``, ``positive_int``) and the checks
that turn bad input into a one-line error before any work starts: the output folder must exist
(``check_out``), the scene must be a catalog name or a mesh file (not a folder), ``--size`` must
fit the engine's limit, everything that scales memory — the image size, the number of frames and
panels, ``--scale`` (the picture's size) and the triangles (``--tessellation``, a big mesh) —
must fit the memory of this machine (``check_budget``; ``progress`` checks it and reports a long
render on stderr), and ``--tessellation`` must suit the scene (``TESSELLATION``). A new option for
several commands goes into ``add_scene_options``; one for a single command next to its parser.

A leaf: it imports no subcommand, so every subcommand can import it.
"""
from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

from pipeline import MAX_IMAGE_SIDE

#: What one output pixel costs, measured with ``/usr/bin/time -f "%e s %M KB"`` on the
#: catalog sphere in phong mode (the costliest mode) on 2 cores, per pixel of one panel: peak
#: resident memory (bytes) and wall time (seconds) of the whole command. A strip keeps its
#: five frames; compare adds VTK's render and read-back; grid's figure is for its default 12
#: panels (time grows with the panel count). See docs/deploy.md, "Image size".
COST_PER_PIXEL = {          # command: (bytes, seconds)
    "render": (127, 0.37e-6),
    "strip": (425, 1.6e-6),
    "compare": (360, 1.7e-6),
    "grid": (235, 1.5e-6),
}
#: Fixed memory of the process (Python, NumPy, the scene), bytes.
BASE_MEMORY = 150 * 2**20
#: What one triangle of the scene costs (bytes), measured the same way on the sphere, torus and
#: icosphere at their largest tessellations (~200 B for the engine's per-triangle arrays; VTK
#: keeps its own copies in compare).
COST_PER_TRIANGLE = {"render": 200, "strip": 200, "grid": 200, "compare": 900}
SECONDS_PER_TRIANGLE = 1.0e-6
#: What one pixel of a picture costs (strip, compare, grid: the sheet, each enlarged panel and
#: the copy Pillow encodes; measured 4.3-5.1 B at --scale 16 and 32).
COST_PER_PICTURE_PIXEL = 6
#: Panels per picture (a grid's are its rows x columns).
PANELS = {"render": 0, "strip": 5, "compare": 3, "grid": 12}
#: Renders expected to take longer than this (seconds) print progress on stderr.
PROGRESS_AFTER = 3.0
#: ... and then the elapsed time every this many seconds.
PROGRESS_EVERY = 5.0

#: Scenes with a tessellation parameter: (what it counts, smallest, largest). The largest keep
#: a render of the default 512x512 under ~1 GB and ~10 s (sphere 512: ~2.1M triangles).
TESSELLATION = {
    "sphere": ("latitude bands (2x as many longitude segments)", 3, 512),
    "torus": ("segments around the ring (half as many around the tube)", 3, 1024),
    "icosphere": ("subdivisions of the icosahedron", 1, 7),
}


def parse_size(text: str) -> tuple[int, int]:
    """'WxH' -> (W, H) pixels, each side in 1..MAX_IMAGE_SIDE."""
    try:
        w, h = (int(p) for p in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 640x480, got {text!r}") from None
    if not (1 <= w <= MAX_IMAGE_SIDE and 1 <= h <= MAX_IMAGE_SIDE):
        raise argparse.ArgumentTypeError(
            f"size {w}x{h}: each side must be 1..{MAX_IMAGE_SIDE} pixels")
    return w, h


def parse_vec(text: str) -> tuple[float, float, float]:
    try:
        v = tuple(float(c) for c in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y,z, got {text!r}") from None
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"expected 3 comma-separated numbers, got {text!r}")
    return v


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def size_help(default: str, command: str) -> str:
    side = MAX_IMAGE_SIDE
    need, seconds = estimate((side, side), command)
    what = "each panel's size" if command in ("strip", "compare", "grid") else "image size"
    return (f"{what} WxH in pixels (default {default}); each side at most {side}, which costs "
            f"about {need / 1e9:.1f} GB of memory and {seconds:.0f} s for the sphere on 2 "
            "cores (docs/deploy.md); refused up front when this machine lacks the memory")


SCENE_HELP = ("catalog name (quad, cube, cube-60, sphere, icosphere, torus, overlap, ant, "
              "airplane, nut) or a mesh file path")


def add_scene_options(p: argparse.ArgumentParser, default_size="512x512",
                      command: str = "render", default_scene: str | None = None) -> None:
    """Options shared by every command that renders a catalog scene (``default_scene``: help
    text of an optional SCENE's default; the command then fills it in)."""
    if default_scene is None:
        p.add_argument("scene", help=SCENE_HELP)
    else:
        p.add_argument("scene", nargs="?", default=None,
                       help=f"{SCENE_HELP} (default: {default_scene})")
    p.add_argument("--size", type=parse_size, default=parse_size(default_size), metavar="WxH",
                   help=size_help(default_size, command))
    p.add_argument("--light", action="append", metavar="SPEC",
                   help="a light, repeatable: dir:dx,dy,dz[:r,g,b[:intensity]] (direction of "
                        "travel) or point:x,y,z[:r,g,b[:intensity]] (world space); "
                        "default: the scene's own")
    p.add_argument("--eye", type=parse_vec, metavar="X,Y,Z",
                   help="camera position (world space); the camera looks at the origin")
    p.add_argument("--fov", type=float, default=30.0, metavar="DEG",
                   help="vertical field of view in degrees (default 30)")
    p.add_argument("--ortho", type=float, metavar="HEIGHT",
                   help="orthographic camera instead: height of the view in world units")
    p.add_argument("--tessellation", type=int, metavar="N",
                   help="; ".join(f"{name}: {what}, {lo}..{hi}"
                                  for name, (what, lo, hi) in TESSELLATION.items())
                        + " (only these scenes have one)")
    p.add_argument("--ka", type=float, metavar="K", help="ambient coefficient k_a of every mesh")
    p.add_argument("--kd", type=float, metavar="K", help="diffuse coefficient k_d of every mesh")
    p.add_argument("--ks", type=float, metavar="K",
                   help="specular coefficient k_s of every mesh")
    p.add_argument("--n", type=float, dest="shininess", metavar="N",
                   help="shininess exponent n of every mesh")
    p.add_argument("--specular", choices=("blinn", "phong"), default="blinn",
                   help="specular model: blinn (n·h, default) or phong (v·r)")


def add_out_option(p: argparse.ArgumentParser, default: str, what: str = "PNG") -> None:
    p.add_argument("--out", default=default, metavar="FILE",
                   help=f"output {what} path (default {default}); its folder must exist")


def check_out(path) -> Path:
    """The output file's folder exists and is writable, or a ValueError saying so."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise ValueError(f"--out {path} is a folder; give a file name")
    if not folder.is_dir():
        raise ValueError(f"cannot write {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise ValueError(f"cannot write {path}: folder {folder} is not writable")
    return path


def available_memory() -> int | None:
    """Bytes this process could still allocate (Linux MemAvailable), or None if unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def estimate(size, command: str = "render", panels: float = 1, scale: int = 1,
             triangles: int = 0) -> tuple[float, float]:
    """(bytes, seconds) that ``command`` needs at ``size`` (COST_PER_PIXEL), for a scene of
    ``triangles`` (COST_PER_TRIANGLE) and, for a picture (strip, compare, grid), its panels
    enlarged ``scale`` times (COST_PER_PICTURE_PIXEL). ``panels``: a grid's panel count / 12."""
    per_px, per_s = COST_PER_PIXEL[command]
    pixels = size[0] * size[1]
    picture = PANELS[command] * panels * pixels * scale * scale
    need = (BASE_MEMORY + per_px * pixels + COST_PER_TRIANGLE[command] * triangles
            + COST_PER_PICTURE_PIXEL * picture)
    frames = 5 if command == "strip" else 12 * panels if command == "grid" else 1
    return need, per_s * pixels * panels + SECONDS_PER_TRIANGLE * triangles * frames


def check_budget(size, command: str = "render", panels: float = 1, scale: int = 1,
                 triangles: int = 0) -> tuple[float, float]:
    """``estimate(...)``, or a ValueError in one line if this machine has not the memory
    (instead of being killed half-way, or a NumPy allocation traceback): it names what the
    memory goes to and what to make smaller."""
    need, seconds = estimate(size, command, panels, scale, triangles)
    free = available_memory()
    if free is None or need <= free:
        return need, seconds
    what = f"a {size[0]}x{size[1]} {command}"
    smaller = ["--size"]
    if scale > 1:
        w = size[0] * scale
        what += f" enlarged {scale} times (panels of {w}x{size[1] * scale} pixels)"
        smaller.insert(0, "--scale")
    if triangles and COST_PER_TRIANGLE[command] * triangles > need / 4:
        what += f" of {triangles:,} triangles"
        smaller.append("--tessellation (or a smaller mesh)")
    raise ValueError(f"{what} needs about {need / 1e9:.1f} GB of memory and this machine has "
                     f"{free / 1e9:.1f} GB available: choose a smaller {' or '.join(smaller)}")


def scene_triangles(scene) -> int:
    return int(sum(len(m.faces) for m in scene.meshes))


@contextmanager
def progress(size, command: str = "render", panels: float = 1, stream=None, scale: int = 1,
             triangles: int = 0):
    """Checks the memory budget (``check_budget``); for a render expected to take longer than
    PROGRESS_AFTER seconds, says so on stderr before it starts and prints the elapsed time every
    PROGRESS_EVERY seconds (the engine reports its stages only once the frame is done)."""
    stream = stream or sys.stderr
    need, seconds = check_budget(size, command, panels, scale, triangles)
    if seconds < PROGRESS_AFTER:
        yield
        return
    print(f"explorer: {command} {size[0]}x{size[1]}: about {seconds:.0f} s and "
          f"{need / 1e9:.1f} GB on 2 cores ...", file=stream, flush=True)
    t0, done = time.monotonic(), threading.Event()

    def tick():
        while not done.wait(PROGRESS_EVERY):
            print(f"explorer: ... {time.monotonic() - t0:.0f} s", file=stream, flush=True)

    ticker = threading.Thread(target=tick, daemon=True)
    ticker.start()
    try:
        yield
    finally:
        done.set()
        ticker.join()
        print(f"explorer: {command} took {time.monotonic() - t0:.1f} s", file=stream,
              flush=True)


def check_tessellation(scene: str, tessellation: int | None) -> None:
    if tessellation is None:
        return
    if scene not in TESSELLATION:
        raise ValueError(f"--tessellation: scene {scene!r} has none (only "
                         f"{', '.join(TESSELLATION)} have one)")
    what, lo, hi = TESSELLATION[scene]
    if not lo <= tessellation <= hi:
        raise ValueError(f"--tessellation {tessellation}: the {scene}'s {what.split(' (')[0]} "
                         f"must be {lo}..{hi}")


def scene_from_args(args):
    """(Scene, Camera) from the shared options."""
    from dataclasses import replace

    from pipeline import Camera

    from explorer.scenes import build_scene, parse_light

    if Path(args.scene).is_dir():
        raise ValueError(f"scene {args.scene!r} is a folder: give a catalog name or a mesh file "
                         f"(.ply, .obj, .stl, .off, ...)")
    check_tessellation(args.scene, args.tessellation)
    lights = [parse_light(s) for s in args.light] if args.light else None
    scene, cam = build_scene(args.scene, lights=lights, tessellation=args.tessellation,
                             eye=args.eye)
    if getattr(args, "ortho", None) is not None:
        cam = Camera.orthographic(cam.eye, cam.target, cam.up, height=args.ortho, near=cam.near,
                                  far=cam.far)
    else:
        cam = Camera.look_at(cam.eye, cam.target, cam.up, fov=args.fov, near=cam.near,
                             far=cam.far)
    changes = {k: v for k, v in (("ka", args.ka), ("kd", args.kd), ("ks", args.ks),
                                 ("n", args.shininess)) if v is not None}
    if changes:
        for m in scene.meshes:
            m.material = replace(m.material, **changes)
    return scene, cam
