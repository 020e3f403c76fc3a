"""``explorer bench``: the subcommand (its options; the run itself is ``explorer.bench.run``)."""
from __future__ import annotations

import sys

from .report import markdown
from .run import PARTS, run_bench


def cmd_bench(args) -> int:
    preset = args.preset
    parts = tuple(p.strip() for p in args.parts.split(",")) if args.parts else PARTS
    command = "explorer " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["bench"] else \
        f"explorer bench --{preset}"
    res = run_bench(preset, parts, args.out, specular=args.specular,
                    reference=not args.no_reference, plots=not args.no_plots,
                    progress=not args.no_progress, command=command)
    print(markdown(res).split("## Sweep")[0])
    print("wrote " + ", ".join(res["meta"]["files"]))
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="benchmark: time and error sweep, headline figures, "
                                            "scaling, price of skips, depth precision")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quick", dest="preset", action="store_const", const="quick",
                   help="CI-sized preset (default)")
    g.add_argument("--full", dest="preset", action="store_const", const="full",
                   help="the whole sweep (long)")
    g.add_argument("--smoke", dest="preset", action="store_const", const="smoke",
                   help="tiny preset that checks the machinery in seconds")
    p.set_defaults(preset="quick", func=cmd_bench)
    p.add_argument("--parts", help=f"comma-separated subset of {','.join(PARTS)}")
    p.add_argument("--out", default="docs/benchmarks", help="output directory")
    p.add_argument("--specular", choices=("phong", "blinn"), default="phong",
                   help="specular model of engine and truth (phong = VTK's)")
    p.add_argument("--no-reference", action="store_true", help="skip PyVista")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
