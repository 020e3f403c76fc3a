"""``explorer``: the command line.

Subcommands live next to what they drive; each module in PLUGINS exposes
``register(subparsers)`` and sets ``func`` on its parser. Here: ``main`` (the console script) and
the parser; ``common`` has what every subcommand shares (the options of the rendering commands
and the checks that turn bad input into a one-line error before any work starts); ``render``
is ``explorer render``; ``serve`` and ``warm`` serve the lesson app.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from . import render

#: Modules that add subcommands (compare/strip/grid, agreement, serve, homework/grade, bench,
#: sandbox; shaders.cli adds ``--shader`` to compare), in the order ``explorer --help`` lists
#: them.
PLUGINS = ("explorer.pictures.cli", "explorer.reference.cli", "explorer.cli.serve",
           "explorer.grader.cli", "explorer.bench.cli", "explorer.shaders.cli",
           "explorer.sandbox.check")

DESCRIPTION = ("The pipeline explorer's command line: render any buffer of the NumPy engine, "
               "compare it with the PyVista reference, draw the lecture's pictures, serve the "
               "lesson app, grade homework, run the benchmarks. 'explorer COMMAND --help' "
               "lists a command's options.")


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``explorer render: error: ... (see --help)``."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="explorer", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                help="one of:")
    render.register(sub)
    for name in PLUGINS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if not (exc.name == name or name.startswith(f"{exc.name}.")):
                # the plug-in exists but something it imports is missing: say so
                raise
            continue
        module.register(sub)
    _describe(parser)
    return parser


def _describe(parser: argparse.ArgumentParser) -> None:
    """A subcommand registered without a description gets its help line as one, so that
    ``explorer COMMAND --help`` always says what COMMAND does."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                if not sub.description and helps.get(name):
                    line = helps[name]
                    sub.description = line[0].upper() + line[1:] + "."
                _describe(sub)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    prog = f"explorer {args.command}"
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:  # bad input: a clear message, not a traceback
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"{prog}: error: out of memory: choose a smaller --size or --tessellation",
              file=sys.stderr)
        return 2
    except OSError as exc:  # a file that cannot be read or written
        where = f": {exc.filename}" if exc.filename else ""
        print(f"{prog}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130

