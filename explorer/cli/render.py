"""``explorer render``: one buffer of the engine's frame as a PNG, with the checks that need no
scene (``--explain X Y`` must be a pixel of the image, a ``--shader`` frame has no per-term
buffers to write) and the one that needs it (``--buffer`` must be a buffer of this frame).
"""
from __future__ import annotations

from pipeline import MODES, render

from .common import (add_out_option, add_scene_options, check_out, progress, scene_from_args,
                     scene_triangles)

#: Buffers a shader's frame does not have: the shader returns the colour only.
TERM_BUFFERS = ("ambient", "diffuse", "specular")


def check_render_args(args) -> None:
    """The checks of ``render`` that need no scene: ``--explain`` inside the image, no per-term
    buffer of a ``--shader`` frame."""
    if args.explain:
        x, y = args.explain
        w, h = args.size
        if not (0 <= x < w and 0 <= y < h):
            raise ValueError(f"--explain {x} {y}: the pixel must be inside the {w}x{h} image "
                             f"(x 0..{w - 1}, y 0..{h - 1})")
    if args.shader and args.buffer.split("[")[0] in TERM_BUFFERS:
        raise ValueError(f"--buffer {args.buffer}: a --shader frame has no per-term buffers "
                         f"(the shader returns only the colour); write color, or a geometry "
                         f"buffer such as normal or depth")


def check_buffer(name: str, scene, shader: bool = False) -> None:
    """``name`` is a buffer a frame of ``scene`` has (ValueError listing them otherwise)."""
    from explorer.visualize import BUFFERS

    terms = [] if shader else [f"{t}[{i}]" for i in range(len(scene.lights))
                               for t in ("diffuse", "specular")]
    names = list(BUFFERS[:9]) + ([] if shader else list(TERM_BUFFERS)) + terms + ["invalid"]
    if name not in names:
        raise ValueError(f"--buffer {name!r}: choose one of {', '.join(names)}")


def cmd_render(args) -> int:
    from explorer.shaders.cli import shader_from_args
    from explorer.visualize import buffer_image, buffer_names, save_png

    check_out(args.out)
    check_render_args(args)
    shader = shader_from_args(args)  # --shader FILE.py: its fragment(s), or None
    scene, cam = scene_from_args(args)
    check_buffer(args.buffer, scene, shader is not None)
    with progress(args.size, "render", triangles=scene_triangles(scene)):
        frame = render(scene, cam, mode=args.mode, size=args.size, specular=args.specular,
                       cull_backfaces=args.cull, tie_rule=args.tie_rule, unlit=args.unlit,
                       shader=shader)
    if args.buffer not in buffer_names(frame):
        raise ValueError(f"--buffer {args.buffer!r}: this frame has "
                         f"{', '.join(buffer_names(frame))}")
    save_png(buffer_image(frame, args.buffer), args.out)
    print(f"wrote {args.out}: {args.scene}, mode {args.mode}, buffer {args.buffer}, "
          f"{args.size[0]}x{args.size[1]}")
    if args.timings:
        print(frame.timings())
    if args.explain:
        print(frame.explain(*args.explain))
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("render", help="render a scene to a PNG (any buffer)",
                              description="Render a scene with the engine and write one buffer "
                                          "as a PNG.")
    add_scene_options(p)
    p.add_argument("--mode", choices=MODES, default="phong",
                   help="pipeline mode (default phong)")
    p.add_argument("--buffer", default="color", metavar="NAME",
                   help="buffer to write: color (default), depth, coverage, normal, position, "
                        "bary, face, mesh, front, ambient, diffuse, specular, diffuse[i], "
                        "specular[i], invalid")
    add_out_option(p, "render.png")
    p.add_argument("--cull", action="store_true", help="cull back faces")
    p.add_argument("--tie-rule", choices=("top-left", "bottom-left"), default=None,
                   help="which triangle owns a pixel centre on a shared edge (default top-left)")
    p.add_argument("--unlit", choices=("material", "face"), default="material",
                   help="colour of minimal/zbuffer: material colour or one colour per face")
    p.add_argument("--shader", metavar="FILE.py", help="a Python file defining fragment(s), run "
                   "at the mode's shading sites instead of the built-in model (docs/shaders.md)")
    p.add_argument("--timings", action="store_true", help="print the stage records")
    p.add_argument("--explain", type=int, nargs=2, metavar=("X", "Y"),
                   help="print the story of pixel (X, Y) (column, row from the top)")
    p.set_defaults(func=cmd_render)
