"""CLI plug-in: ``explorer homework init``, ``explorer grade``, ``explorer grade-batch``."""
from __future__ import annotations

import json
import sys
from pathlib import Path

GRADESCOPE_ROOT = "/autograder"


def _limits(args):
    from .sandbox import Limits

    return Limits(test_seconds=args.test_seconds, memory_mb=args.memory_mb,
                  total_seconds=args.total_seconds)


def cmd_init(args) -> int:
    from importlib import resources

    from .assignments import get

    a = get(args.assignment)
    target = Path(args.dir)
    target.mkdir(parents=True, exist_ok=True)
    path = target / a.starter
    if path.exists() and not args.force:
        print(f"explorer: {path} exists; not overwritten (use --force)", file=sys.stderr)
        return 1
    text = resources.files("explorer.grader.starters").joinpath(a.starter).read_text()
    path.write_text(text)
    visible = [t for t in a.tests if t.visibility == "visible"]
    print(f"wrote {path}: {a.title}")
    print(f"Implement: {', '.join(a.stages)} (each stub raises NotImplementedError; the "
          f"docstrings give the signatures, shapes and conventions).")
    print("Self-check against the visible tests (hidden ones are graded after the due date):")
    print(f"    explorer grade {path} --assignment {a.name} --visible-only "
          f"--out {target / 'results.json'}")
    print(f"then read {target / 'results.md'} ({len(visible)} visible tests, "
          f"{sum(t.max_score for t in visible):g} points); a test whose picture differs from "
          f"the expected one also leaves images in {target / 'artifacts'}/.")
    return 0


def _write_json(path: Path, results: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=2))


def cmd_grade(args) -> int:
    from .batch import find_submission
    from .grade import failed_results, grade

    if args.gradescope:
        root = Path(args.gradescope_root)
        source = root / "submission"
        out = root / "results" / "results.json"
    else:
        if not args.submission or not args.out:
            print("explorer: error: SUBMISSION and --out are required without --gradescope",
                  file=sys.stderr)
            return 2
        source, out = Path(args.submission), Path(args.out)
    try:
        sub = find_submission(source, args.assignment) if source.exists() else None
        if sub is None:
            _write_json(out, failed_results(
                args.assignment, f"No submission found at `{source}`: upload `"
                f"{args.assignment}.py` (or exactly one .py file)."))
            print(f"explorer grade: error: no submission found at {source} (wrote {out})",
                  file=sys.stderr)
            return 0 if args.gradescope else 1  # Gradescope reads results.json, not the code
        report = grade(sub, args.assignment, limits=_limits(args),
                       visible_only=args.visible_only,
                       only=args.only.split(",") if args.only else None)
        report.write(out)
    except Exception as exc:  # whatever happens, Gradescope gets a valid results.json
        _write_json(out, failed_results(args.assignment,
                                        f"The autograder failed: {type(exc).__name__}: {exc}"))
        print(f"grader error: {exc}; wrote {out}", file=sys.stderr)
        return 0 if args.gradescope else 1
    r = report.results
    print(f"{sub}: {r['score']:g} / {r['max_score']:g} in {r['execution_time']:.1f} s -> {out} "
          f"(feedback: {out.with_suffix('.md')})")
    for t in r["tests"]:
        print(f"  {t['name']:<80.80} {t['score']:>6g} / {t['max_score']:<4g} {t['status']}")
    return 0


def cmd_batch(args) -> int:
    from .batch import grade_folder

    rows = grade_folder(args.dir, args.assignment, args.out, jobs=args.jobs,
                        limits=_limits(args), visible_only=args.visible_only)
    print(f"graded {len(rows)} submissions -> {Path(args.out) / 'summary.csv'}")
    for row in rows:
        print(f"  {row['student']:<30} {row['score']:>7g} / {row['max_score']:<5g} "
              f"{row['problems']}")
    return 0


def _common(p):
    from .assignments import ASSIGNMENTS

    p.add_argument("--assignment", required=True, choices=sorted(ASSIGNMENTS),
                   help="the assignment graded")
    p.add_argument("--visible-only", action="store_true",
                   help="run only the visible tests (a student's self-check)")
    p.add_argument("--test-seconds", type=float, default=10.0,
                   help="wall-clock limit of one test's render (default 10)")
    p.add_argument("--total-seconds", type=float, default=120.0,
                   help="wall-clock limit of the whole submission (default 120)")
    p.add_argument("--memory-mb", type=int, default=1536,
                   help="address-space limit of the student's process (default 1536)")


def register(subparsers) -> None:
    hw = subparsers.add_parser("homework", help="homework assignments (starter files)")
    hsub = hw.add_subparsers(dest="homework_command", required=True, help="one of:")
    p = hsub.add_parser("init", help="write an assignment's starter file into DIR")
    p.add_argument("dir", help="folder for the starter file (created if missing)")
    from .assignments import ASSIGNMENTS
    p.add_argument("--assignment", required=True, choices=sorted(ASSIGNMENTS),
                   help="the assignment whose starter file to write")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.set_defaults(func=cmd_init)

    p = subparsers.add_parser("grade", help="grade one submission (Gradescope results.json)")
    p.add_argument("submission", nargs="?", help="the student's .py file (or a folder)")
    p.add_argument("--out", help="results.json to write (artifacts/ and results.md next to it)")
    p.add_argument("--gradescope", action="store_true",
                   help="read /autograder/submission, write /autograder/results/results.json")
    p.add_argument("--gradescope-root", default=GRADESCOPE_ROOT, help=argparse_hidden())
    p.add_argument("--only", help="comma-separated test numbers (e.g. 1.2,1.4)")
    _common(p)
    p.set_defaults(func=cmd_grade)

    p = subparsers.add_parser("grade-batch", help="grade a folder of submissions in parallel")
    p.add_argument("dir", help="folder with one .py file or one sub-folder per student")
    p.add_argument("--out", required=True, help="output folder (summary.csv, <student>/...)")
    p.add_argument("--jobs", type=int, default=None, help="parallel gradings (default: cores)")
    _common(p)
    p.set_defaults(func=cmd_batch)


def argparse_hidden():
    import argparse
    return argparse.SUPPRESS
