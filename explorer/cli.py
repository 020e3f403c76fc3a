"""``explorer``: the command line.

Subcommands live next to what they drive; each module in PLUGINS exposes
``register(subparsers)`` and sets ``func`` on its parser. ``render`` lives here.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from pipeline import MODES, render

#: Modules that add subcommands (compare/strip/grid, serve, homework/grade, bench).
PLUGINS = ("explorer.pictures", "explorer.serve", "explorer.grader.cli", "explorer.bench",
           "explorer.shaders.cli")


def parse_size(text: str) -> tuple[int, int]:
    """'WxH' -> (W, H) pixels."""
    try:
        w, h = (int(p) for p in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 640x480, got {text!r}") from None
    return w, h


def parse_vec(text: str) -> tuple[float, float, float]:
    try:
        v = tuple(float(c) for c in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y,z, got {text!r}") from None
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"expected 3 comma-separated numbers, got {text!r}")
    return v


def add_scene_options(p: argparse.ArgumentParser, default_size="512x512") -> None:
    """Options shared by every command that renders a catalog scene."""
    p.add_argument("scene", help="catalog name (quad, cube, cube-60, sphere, icosphere, torus, "
                                 "overlap, ant, airplane, nut) or a mesh file path")
    p.add_argument("--size", type=parse_size, default=parse_size(default_size),
                   help=f"image size WxH in pixels (default {default_size})")
    p.add_argument("--light", action="append", metavar="SPEC",
                   help="a light, repeatable: dir:dx,dy,dz[:r,g,b[:intensity]] (direction of "
                        "travel) or point:x,y,z[:r,g,b[:intensity]] (world space); "
                        "default: the scene's own")
    p.add_argument("--eye", type=parse_vec, help="camera position x,y,z (world space); the "
                                                 "camera looks at the origin")
    p.add_argument("--fov", type=float, default=30.0, help="vertical field of view, degrees")
    p.add_argument("--ortho", type=float, metavar="HEIGHT",
                   help="orthographic camera instead: height of the view in world units")
    p.add_argument("--tessellation", type=int, help="sphere bands / torus segments / "
                                                    "icosphere subdivisions")
    p.add_argument("--ka", type=float), p.add_argument("--kd", type=float)
    p.add_argument("--ks", type=float), p.add_argument("--n", type=float, dest="shininess")
    p.add_argument("--specular", choices=("blinn", "phong"), default="blinn",
                   help="specular model: blinn (n·h) or phong (v·r)")


def scene_from_args(args):
    """(Scene, Camera) from the shared options."""
    from dataclasses import replace

    from pipeline import Camera

    from .scenes import build_scene, parse_light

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


def cmd_render(args) -> int:
    from .shaders.cli import shader_from_args
    from .visualize import buffer_image, save_png

    shader = shader_from_args(args)  # --shader FILE.py: its fragment(s), or None
    scene, cam = scene_from_args(args)
    frame = render(scene, cam, mode=args.mode, size=args.size, specular=args.specular,
                   cull_backfaces=args.cull, tie_rule=args.tie_rule, unlit=args.unlit,
                   shader=shader)
    save_png(buffer_image(frame, args.buffer), args.out)
    print(f"wrote {args.out}: {args.scene}, mode {args.mode}, buffer {args.buffer}, "
          f"{args.size[0]}x{args.size[1]}")
    if args.timings:
        print(frame.timings())
    if args.explain:
        print(frame.explain(*args.explain))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="explorer", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("render", help="render a scene to a PNG (any buffer)")
    add_scene_options(p)
    p.add_argument("--mode", choices=MODES, default="phong")
    p.add_argument("--buffer", default="color",
                   help="color, depth, coverage, normal, position, bary, face, mesh, front, "
                        "ambient, diffuse, specular, diffuse[i], specular[i], invalid")
    p.add_argument("--out", default="render.png", help="output PNG path")
    p.add_argument("--cull", action="store_true", help="cull back faces")
    p.add_argument("--tie-rule", choices=("top-left", "bottom-left"), default=None)
    p.add_argument("--unlit", choices=("material", "face"), default="material",
                   help="colour of minimal/zbuffer: material colour or one colour per face")
    p.add_argument("--shader", metavar="FILE.py", help="a Python file defining fragment(s), run "
                   "at the mode's shading sites instead of the built-in model (docs/shaders.md)")
    p.add_argument("--timings", action="store_true", help="print the stage records")
    p.add_argument("--explain", type=int, nargs=2, metavar=("X", "Y"),
                   help="print the story of pixel (X, Y) (column, row from the top)")
    p.set_defaults(func=cmd_render)
    for name in PLUGINS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if not (exc.name == name or name.startswith(f"{exc.name}.")):
                # the plug-in exists but something it imports is missing: say so
                raise
            continue
        module.register(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # bad input: a clear message, not a traceback
        print(f"explorer: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
