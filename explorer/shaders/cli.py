"""``--shader FILE.py`` for ``explorer compare`` (``explorer render --shader`` is in
``explorer/cli/render.py``, which calls ``shader_from_args``).

``register`` adds the option to the ``compare`` subcommand that ``explorer.pictures.cli``
defines: with ``--shader`` the comparison is the user's shader against the built-in model (see
``explorer.shaders.compare``); without it ``compare`` is unchanged (engine vs PyVista).
"""
from __future__ import annotations

SHADER_HELP = ("a Python file defining fragment(s), run at the mode's shading sites instead of "
               "the built-in model (see docs/shaders.md)")


def shader_from_args(args):
    """The loaded ``fragment`` of ``args.shader`` (None without it); ShaderError / ValueError
    with one line for a bad file or an unlit mode."""
    path = getattr(args, "shader", None)
    if not path:
        return None
    from .compare import check_mode
    from .load import load_shader_file

    check_mode(args.mode)
    return load_shader_file(path)


def cmd_compare_shader(args) -> int:
    from pathlib import Path

    from explorer.cli.common import check_out, scene_from_args

    from .compare import compare_shader, draw_shader_comparison

    check_out(args.out)
    shader = shader_from_args(args)
    scene, cam = scene_from_args(args)
    c = compare_shader(scene, cam, shader, args.mode, args.size, args.specular,
                       args.amplify or 4.0)
    img = draw_shader_comparison(c, Path(args.shader).name, args.scale)
    img.save(args.out)
    print(f"wrote {args.out} ({img.width}x{img.height}): {args.scene}, mode {args.mode}, "
          f"shader {args.shader} vs the built-in model")
    print(c.metrics.summary())
    return 0


def register(subparsers) -> None:
    compare = subparsers.choices.get("compare")
    if compare is None:
        return
    compare.add_argument("--shader", metavar="FILE.py", help=SHADER_HELP + "; compares it "
                         "against the built-in model instead of the PyVista reference")
    builtin = compare.get_default("func")

    def cmd(args):
        return cmd_compare_shader(args) if args.shader else builtin(args)

    compare.set_defaults(func=cmd)
