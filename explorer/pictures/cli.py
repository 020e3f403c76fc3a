"""``explorer compare | strip | grid``: the options of each picture and the PNG it writes."""
from __future__ import annotations

from pipeline import MODES

from explorer.cli.common import (add_out_option, add_scene_options, check_out, progress,
                                 positive_int, scene_from_args, scene_triangles)

from .comparison import compare_picture
from .grid import DEFAULT_KS, DEFAULT_N, grid_picture
from .sheet import save_picture
from .strip import STRIP_MODES, STRIP_SCENE, STRIP_TESSELLATION, strip_picture



def _values(items) -> list[float]:
    out = []
    for item in items:
        out += [float(v) for v in str(item).replace(",", " ").split()]
    return out


def cmd_compare(args) -> int:
    check_out(args.out)
    scene, cam = scene_from_args(args)
    specular = None if args.conventions == "vtk" else args.specular
    with progress(args.size, "compare", scale=args.scale, triangles=scene_triangles(scene)):
        img = compare_picture(scene, cam, args.mode, args.size, args.conventions, specular,
                              args.amplify, args.scale, cull_backfaces=args.cull)
    save_picture(img, args.out)
    c = img.info["comparison"]
    print(f"wrote {args.out} ({img.width}x{img.height}): {args.scene}, mode {args.mode}, "
          f"{args.conventions} conventions")
    print(c.metrics.summary())
    print(c.depth.summary())
    return 0


def cmd_strip(args) -> int:
    check_out(args.out)
    if args.scene is None:
        args.scene = STRIP_SCENE
        if args.tessellation is None:
            args.tessellation = STRIP_TESSELLATION
    scene, cam = scene_from_args(args)
    with progress(args.size, "strip", scale=args.scale, triangles=scene_triangles(scene)):
        img = strip_picture(scene, cam, args.size, args.conventions, args.specular, args.unlit,
                            args.scale)
    save_picture(img, args.out)
    print(f"wrote {args.out} ({img.width}x{img.height}): {args.scene}, "
          f"{' | '.join(STRIP_MODES)}")
    return 0


def cmd_grid(args) -> int:
    check_out(args.out)
    scene, cam = scene_from_args(args)
    ks = _values(args.ks_values) if args.ks_values else DEFAULT_KS
    n = _values(args.n_values) if args.n_values else DEFAULT_N
    with progress(args.size, "grid", panels=len(ks) * len(n) / 12, scale=args.scale,
                  triangles=scene_triangles(scene)):
        img = grid_picture(scene, cam, args.size, ks, n, args.mode, args.conventions,
                           args.specular, args.scale)
    save_picture(img, args.out)
    print(f"wrote {args.out} ({img.width}x{img.height}): {args.scene}, rows k_s "
          f"{', '.join(f'{k:g}' for k in ks)}, columns n {', '.join(f'{e:g}' for e in n)}")
    return 0


def register(subparsers) -> None:
    """Add ``compare``, ``strip`` and ``grid`` to the ``explorer`` CLI."""
    scale_help = "enlarge every panel by this whole factor (default 1: the engine's pixels)"

    p = subparsers.add_parser("compare", help="engine | PyVista reference | difference heatmap, "
                                              "with metrics, as one PNG",
                              description="Render a scene with the engine and with the PyVista "
                                          "(VTK) reference; write engine | reference | "
                                          "amplified difference, with the metrics, as one PNG.")
    add_scene_options(p, default_size="384x384", command="compare")
    p.add_argument("--mode", choices=MODES, default="phong", help="pipeline mode (default phong)")
    p.add_argument("--conventions", choices=("vtk", "textbook"), default="vtk",
                   help="the engine's conventions: vtk (like-for-like; the engine then uses VTK's "
                        "Phong r·v specular whatever --specular says) or textbook (differences "
                        "are real model differences)")
    p.add_argument("--amplify", type=float, metavar="GAIN",
                   help="heatmap gain (default 32 with vtk conventions, 4 with textbook)")
    p.add_argument("--scale", type=positive_int, default=1, metavar="K", help=scale_help)
    p.add_argument("--cull", action="store_true", help="cull back faces on both sides")
    add_out_option(p, "compare.png")
    p.set_defaults(func=cmd_compare)

    p = subparsers.add_parser("strip", help="minimal | z-buffer | flat | Gouraud | Phong as one "
                                            "PNG",
                              description="The lecture's progression minimal | z-buffer | flat "
                                          "| Gouraud | Phong of one scene, from the engine, as "
                                          "one PNG.")
    add_scene_options(p, default_size="320x320", command="strip",
                      default_scene=f"{STRIP_SCENE} with tessellation {STRIP_TESSELLATION}, "
                                    "coarse enough that every step shows")
    p.add_argument("--conventions", choices=("textbook", "vtk"), default="textbook",
                   help="the engine's conventions (default textbook)")
    p.add_argument("--unlit", choices=("face", "material"), default="face",
                   help="colour of the unlit minimal and z-buffer panels (default: one per face)")
    p.add_argument("--scale", type=positive_int, default=1, metavar="K", help=scale_help)
    add_out_option(p, "strip.png")
    p.set_defaults(func=cmd_strip)

    # --ks and --n are lists here: they replace the single values of the shared options.
    p = subparsers.add_parser("grid", help="material matrix: rows k_s, columns n",
                              conflict_handler="resolve",
                              description="A material matrix from the engine: one row per k_s, "
                                          "one column per shininess n, as one PNG.")
    add_scene_options(p, default_size="200x200", command="grid")
    p.add_argument("--ks", nargs="+", dest="ks_values", metavar="KS",
                   help="row values of k_s, e.g. --ks 0.1 0.4 0.8 (default) or --ks 0.1,0.4")
    p.add_argument("--n", nargs="+", dest="n_values", metavar="N",
                   help="column values of n, e.g. --n 4 16 64 256 (default)")
    p.add_argument("--mode", choices=("phong", "gouraud", "flat"), default="phong",
                   help="shading mode (default phong)")
    p.add_argument("--conventions", choices=("textbook", "vtk"), default="textbook",
                   help="the engine's conventions (default textbook)")
    p.add_argument("--scale", type=positive_int, default=1, metavar="K", help=scale_help)
    add_out_option(p, "grid.png")
    p.set_defaults(func=cmd_grid, ks=None, shininess=None)
