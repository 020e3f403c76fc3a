"""``explorer agreement``: the engine (vtk conventions) against the PyVista reference over the
catalog, one row per case (``agreement``), printed and optionally written as Markdown."""
from __future__ import annotations

import shlex
import sys
from pathlib import Path

from pipeline import MODES

from explorer.cli.common import check_out, parse_size, positive_int
from explorer.scenes import SCENES

from . import agreement as ag


def cmd_agreement(args) -> int:
    if args.out:
        check_out(args.out)

    def pick(given, allowed, what, default=None):
        if not given:
            return list(default or allowed)
        vals = [v for item in given for v in item.replace(",", " ").split()]
        bad = [v for v in vals if v not in allowed]
        if bad:
            raise ValueError(f"unknown {what} {', '.join(bad)}: choose from {', '.join(allowed)}")
        return vals

    case_list = ag.cases(pick(args.scenes, SCENES, "scene", ag.CATALOG),
                         pick(args.cameras, ag.CAMERAS, "camera"),
                         pick(args.lights, ag.LIGHT_SETUPS, "light setup"),
                         pick(args.modes, MODES, "mode", ag.REPORT_MODES))
    print(ag.HEADER)
    print(ag.RULE)
    results = ag.run_agreement(case_list, args.size, args.repeats,
                               progress=lambda r: print(ag.row(r), flush=True))
    s = ag.summary(results)
    print(f"\n{s['within_bounds']} of {s['cases']} cases within all bounds")
    for b in s["broken"]:
        print(f"  outside: {b}")
    if args.out:
        command = "explorer " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        Path(args.out).write_text(ag.markdown(results, command, ag.machine_meta()))
        print(f"wrote {args.out}")
    return 0


def register(subparsers) -> None:
    """Add ``agreement`` to the ``explorer`` CLI."""
    p = subparsers.add_parser("agreement", help="engine (vtk conventions) vs reference over the "
                                                "catalog: coverage, colour, depth, timings",
                              description="Engine (vtk conventions) against the PyVista "
                                          "reference over the catalog: coverage, colour and "
                                          "depth errors and timings, one row per case.")
    p.add_argument("--size", type=parse_size, default=parse_size("256x256"), metavar="WxH",
                   help="image size of every case (default 256x256)")
    p.add_argument("--scenes", nargs="+", help="default: sphere cube cube-60 torus overlap ant "
                                               "airplane nut")
    p.add_argument("--cameras", nargs="+", help="default: default oblique ortho near-clip")
    p.add_argument("--lights", nargs="+", help="default: directional point mixed")
    p.add_argument("--modes", nargs="+", help="default: phong flat gouraud")
    p.add_argument("--repeats", type=positive_int, default=3,
                   help="timed runs per case (median; default 3)")
    p.add_argument("--out", metavar="FILE",
                   help="also write the Markdown table to this file (its folder must exist)")
    p.set_defaults(func=cmd_agreement)
