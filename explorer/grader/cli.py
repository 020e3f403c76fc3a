"""CLI plug-in: ``explorer homework init``, ``explorer grade``, ``explorer grade-batch``."""
from __future__ import annotations

import json
import sys
from pathlib import Path

GRADESCOPE_ROOT = "/autograder"


def _limits(args):
    from .sandbox import Limits

    return Limits(test_seconds=args.test_seconds, memory_mb=args.memory_mb,
                  total_seconds=args.total_seconds, import_seconds=args.import_seconds)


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
    print(f"then read {target / 'results.md'} and the pictures in {target / 'artifacts'}/ "
          f"({len(visible)} visible tests, {sum(t.max_score for t in visible):g} points).")
    return 0


def _write_json(path: Path, results: dict) -> None:
    from .grade import write_atomic

    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps(results, indent=1).encode())


def _verified(path: Path, results: dict) -> bool:
    """Is ``path`` exactly the results this process wrote (parsed back, compared)?"""
    try:
        return json.loads(path.read_bytes()) == json.loads(json.dumps(results))
    except (OSError, ValueError):
        return False


def cmd_grade(args) -> int:
    from .batch import find_submission
    from .grade import failed_results, grade

    if args.gradescope:
        root = Path(args.gradescope_root)
        source = root / "submission"
        out = root / "results" / "results.json"
        # Whatever is there now did not come from this grading: it never survives.
        for stale in (out, out.with_suffix(".md")):
            try:
                stale.unlink()
            except FileNotFoundError:
                pass
    else:
        if not args.submission or not args.out:
            print("explorer: error: SUBMISSION and --out are required without --gradescope",
                  file=sys.stderr)
            return 2
        source, out = Path(args.submission), Path(args.out)
    report = None
    try:
        sub = find_submission(source, args.assignment) if source.exists() else None
        if sub is None:
            results = failed_results(
                args.assignment, f"No submission found at `{source.name}`: upload `"
                f"{args.assignment}.py` (or exactly one .py file).")
            _write_json(out, results)
            print(f"no submission found at {source}; wrote {out}", file=sys.stderr)
            return 0 if _verified(out, results) else 1
        # grade() returns only when the submission's sandbox and all its processes are gone:
        # from here on nothing of the student's runs, and the files are written last.
        report = grade(sub, args.assignment, limits=_limits(args),
                       visible_only=args.visible_only,
                       only=args.only.split(",") if args.only else None)
        report.write(out)
        results = report.results
    except Exception as exc:  # whatever happens, Gradescope gets a valid results.json
        results = failed_results(args.assignment,
                                 f"The autograder failed: {type(exc).__name__}: {exc}")
        _write_json(out, results)
        print(f"grader error: {exc}; wrote {out}", file=sys.stderr)
        return 1
    if not _verified(out, results):  # the final check, last
        _write_json(out, failed_results(args.assignment, "The autograder could not verify "
                                        "its results file; please tell your TA."))
        print(f"explorer: {out} does not hold the results this grading wrote", file=sys.stderr)
        return 1
    r = results
    print(f"{sub}: {r['score']:g} / {r['max_score']:g} in {r['execution_time']:.1f} s -> {out} "
          f"(feedback: {out.with_suffix('.md')}; integrity: "
          f"{r.get('extra_data', {}).get('integrity', {}).get('verdict', '?')})")
    for t in r["tests"]:
        print(f"  {t['name']:<80.80} {t['score']:>6g} / {t['max_score']:<4g} {t['status']}")
    return 0


def cmd_zip(args) -> int:
    """The Gradescope autograder zip: setup.sh, run_autograder and the project WITHOUT its
    tests (the reference solutions live there and must never reach the grading image)."""
    import zipfile
    from importlib import resources

    root = Path(__file__).resolve().parents[2]
    if not (root / "pyproject.toml").exists():
        print("explorer: gradescope-zip needs a source checkout (pyproject.toml)",
              file=sys.stderr)
        return 1
    out = Path(args.out)
    files = [root / "pyproject.toml", root / "README.md"]
    for pkg in ("pipeline", "explorer"):
        files += [p for p in sorted((root / pkg).rglob("*"))
                  if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"]
    gs = resources.files("explorer.grader").joinpath("gradescope")
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("setup.sh", gs.joinpath("setup.sh").read_text())
        run = gs.joinpath("run_autograder").read_text().replace(
            'ASSIGNMENT="${ASSIGNMENT:-shading}"', f'ASSIGNMENT="${{ASSIGNMENT:-{args.assignment}}}"')
        info = zipfile.ZipInfo("run_autograder")
        info.external_attr = 0o755 << 16
        z.writestr(info, run)
        for p in files:
            z.write(p, "pipeline-explorer/" + str(p.relative_to(root)))
    print(f"wrote {out}: {len(files)} project files (no tests/, no reference solutions)")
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

    p.add_argument("--assignment", required=True, choices=sorted(ASSIGNMENTS))
    p.add_argument("--visible-only", action="store_true",
                   help="run only the visible tests (a student's self-check)")
    p.add_argument("--test-seconds", type=float, default=10.0,
                   help="wall-clock limit of one test's render (default 10)")
    p.add_argument("--total-seconds", type=float, default=120.0,
                   help="wall-clock limit of the whole submission (default 120)")
    p.add_argument("--import-seconds", type=float, default=10.0,
                   help="wall-clock limit of starting the sandbox and importing the file "
                        "(default 10)")
    p.add_argument("--memory-mb", type=int, default=1024,
                   help="address-space limit of the student's process (default 1024)")


def register(subparsers) -> None:
    hw = subparsers.add_parser("homework", help="homework assignments (starter files)")
    hsub = hw.add_subparsers(dest="homework_command", required=True)
    p = hsub.add_parser("init", help="write an assignment's starter file into DIR")
    p.add_argument("dir")
    from .assignments import ASSIGNMENTS
    p.add_argument("--assignment", required=True, choices=sorted(ASSIGNMENTS))
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.set_defaults(func=cmd_init)
    p = hsub.add_parser("gradescope-zip", help="write the Gradescope autograder zip (the "
                                                "project without its tests)")
    p.add_argument("out", help="the .zip file to write")
    p.add_argument("--assignment", required=True, choices=sorted(ASSIGNMENTS))
    p.set_defaults(func=cmd_zip)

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
