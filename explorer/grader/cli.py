"""CLI plug-in: ``explorer homework init``, ``explorer homework gradescope-zip``,
``explorer grade``, ``explorer grade-batch``.

Bad input is a one-line error before any work starts (exit 2), as for ``explorer render``:
``--out`` must name a file in an existing, writable folder (``grade``), or a folder in one,
outside the submissions (``grade-batch``: the folder itself is created if missing); ``--only`` must name tests the assignment has;
every limit must be positive. A grading that cannot be done here — the sandbox cannot run on
this machine, or the grader itself fails — writes NO score and exits ``UNAVAILABLE_EXIT``
(75); with ``--gradescope`` it writes a results.json without points that asks the student to
tell the TA (report.unavailable_results).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .report import UNAVAILABLE_EXIT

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
    print(f"then read {target / 'results.md'} ({len(visible)} visible tests, "
          f"{sum(t.max_score for t in visible):g} points); a test whose picture differs from "
          f"the expected one also leaves images in {target / 'artifacts'}/.")
    return 0


def _write_json(path: Path, results: dict) -> None:
    from .report import write_atomic

    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps(results, indent=1).encode())


def _verified(path: Path, results: dict) -> bool:
    """Is ``path`` exactly the results this process wrote (parsed back, compared)?"""
    try:
        return json.loads(path.read_bytes()) == json.loads(json.dumps(results))
    except (OSError, ValueError):
        return False


def _places(args):
    """(where the submission is, results.json to write); stale Gradescope results removed."""
    from explorer.cli.common import check_out

    if args.gradescope:
        root = Path(args.gradescope_root)
        out = root / "results" / "results.json"
        # Whatever is there now did not come from this grading: it never survives.
        for stale in (out, out.with_suffix(".md")):
            try:
                stale.unlink()
            except FileNotFoundError:
                pass
        return root / "submission", out
    if not args.submission or not args.out:
        raise ValueError("SUBMISSION and --out are required without --gradescope")
    return Path(args.submission), check_out(args.out)


def _not_graded(args, out: Path, why: str) -> int:
    """Nothing graded: say why; with --gradescope a results.json without points."""
    from .report import unavailable_results

    print(f"explorer grade: error: NOT GRADED (no score written): {why}", file=sys.stderr)
    if args.gradescope:
        results = unavailable_results(why)
        _write_json(out, results)
        if not _verified(out, results):
            return 1
    return UNAVAILABLE_EXIT


def cmd_grade(args) -> int:
    from explorer.sandbox import SandboxUnavailable

    from .assignments import get, select
    from .batch import find_submission
    from .grade import failed_results, grade

    only = [n.strip() for n in args.only.split(",")] if args.only else None
    select(get(args.assignment), visible_only=args.visible_only, only=only)  # bad --only: now
    source, out = _places(args)
    sub = find_submission(source, args.assignment) if source.exists() else None
    if sub is None:
        results = failed_results(args.assignment, f"No submission found at `{source.name}`: "
                                 f"upload `{get(args.assignment).starter}` (or exactly one .py "
                                 f"file).")
        _write_json(out, results)
        print(f"explorer grade: error: no submission found at {source} (wrote {out})",
              file=sys.stderr)
        if not _verified(out, results):
            return 1
        return 0 if args.gradescope else 1  # Gradescope reads results.json, not the code
    try:
        # grade() returns only when the submission's sandbox and all its processes are gone:
        # from here on nothing of the student's runs, and the files are written last.
        report = grade(sub, args.assignment, limits=_limits(args),
                       visible_only=args.visible_only, only=only)
        report.write(out, pictures=not args.gradescope)
    except SandboxUnavailable as exc:
        return _not_graded(args, out, str(exc))
    except Exception as exc:  # noqa: BLE001 — the grader's own failure is never a score
        return _not_graded(args, out, f"the grader failed: {type(exc).__name__}: {exc}")
    results = report.results
    if not _verified(out, results):  # the final check, last
        return _not_graded(args, out, f"{out} does not hold the results this grading wrote")
    r = results
    print(f"{sub}: {r['score']:g} / {r['max_score']:g} in {r['execution_time']:.1f} s -> {out} "
          f"(feedback: {out.with_suffix('.md')}; integrity: "
          f"{r.get('extra_data', {}).get('integrity', {}).get('verdict', '?')})")
    for t in r["tests"]:
        print(f"  {t['name']:<80.80} {t['score']:>6g} / {t['max_score']:<4g} {t['status']}")
    return 0


def cmd_zip(args) -> int:
    """The Gradescope autograder zip: setup.sh, run_autograder and the project WITHOUT its
    tests (the reference solutions live there and must never reach the grading image), with
    the pinned versions (scripts/constraints.txt)."""
    import zipfile
    from importlib import resources

    root = Path(__file__).resolve().parents[2]
    if not (root / "pyproject.toml").exists():
        print("explorer: gradescope-zip needs a source checkout (pyproject.toml)",
              file=sys.stderr)
        return 1
    out = Path(args.out)
    files = [root / "pyproject.toml", root / "README.md", root / "scripts" / "constraints.txt"]
    for pkg in ("pipeline", "explorer"):
        files += [p for p in sorted((root / pkg).rglob("*"))
                  if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"]
    gs = resources.files("explorer.grader").joinpath("gradescope")
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for name, text in (("setup.sh", gs.joinpath("setup.sh").read_text()),
                           ("run_autograder", gs.joinpath("run_autograder").read_text().replace(
                               'ASSIGNMENT="${ASSIGNMENT:-shading}"',
                               f'ASSIGNMENT="${{ASSIGNMENT:-{args.assignment}}}"'))):
            info = zipfile.ZipInfo(name)
            info.external_attr = 0o755 << 16
            z.writestr(info, text)
        for p in files:
            z.write(p, "pipeline-explorer/" + str(p.relative_to(root)))
    print(f"wrote {out}: {len(files)} project files (no tests/, no reference solutions)")
    return 0


def _batch_places(args):
    """The submissions folder and the output folder, checked before anything runs."""
    import os

    folder, out = Path(args.dir), Path(args.out)
    parent = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise ValueError(f"{folder} is not a folder of submissions")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; give a folder")
    if not parent.is_dir():   # as `explorer render --out`: the folder written into must exist
        raise ValueError(f"cannot write {out}: folder {parent} does not exist")
    if not os.access(out if out.exists() else parent, os.W_OK):
        raise ValueError(f"cannot write {out}: not writable")
    if out.resolve() == folder.resolve() or folder.resolve() in out.resolve().parents:
        raise ValueError(f"--out {out} is inside the submissions folder {folder}: it would be "
                         f"graded as a student")
    return folder, out


def cmd_batch(args) -> int:
    from explorer.sandbox import SandboxUnavailable

    from .batch import grade_folder
    from .student import check_machine

    folder, out = _batch_places(args)
    limits = _limits(args)
    try:
        check_machine(limits)   # one box with an empty module, before any submission
    except SandboxUnavailable as exc:
        print(f"explorer grade-batch: error: NOT GRADED (nothing written): {exc}",
              file=sys.stderr)
        return UNAVAILABLE_EXIT
    rows = grade_folder(folder, args.assignment, out, jobs=args.jobs, limits=limits,
                        visible_only=args.visible_only)
    print(f"graded {len(rows)} submissions -> {out / 'summary.csv'}")
    missing = [r["student"] for r in rows if r["score"] == ""]
    for row in rows:
        score = "not graded" if row["score"] == "" else f"{row['score']:g} / {row['max_score']:g}"
        print(f"  {row['student']:<30} {score:<16} {row['problems']}")
    if missing:
        print(f"explorer grade-batch: {len(missing)} submission(s) NOT GRADED (no score; see "
              f"'problems'): {', '.join(missing[:10])}", file=sys.stderr)
        return UNAVAILABLE_EXIT
    return 0


def _positive(kind):
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be more than 0, got {text}")
        return value
    return parse


def _common(p):
    from .assignments import ASSIGNMENTS

    p.add_argument("--assignment", required=True, choices=sorted(ASSIGNMENTS),
                   help="the assignment graded")
    p.add_argument("--visible-only", action="store_true",
                   help="run only the visible tests (a student's self-check)")
    p.add_argument("--test-seconds", type=_positive(float), default=10.0, metavar="S",
                   help="wall-clock limit of one test's render, seconds > 0 (default 10)")
    p.add_argument("--total-seconds", type=_positive(float), default=120.0, metavar="S",
                   help="wall-clock limit of the whole submission, seconds > 0 (default 120)")
    p.add_argument("--import-seconds", type=_positive(float), default=10.0, metavar="S",
                   help="wall-clock limit of starting the sandbox and importing the file, "
                        "seconds > 0 (default 10)")
    p.add_argument("--memory-mb", type=_positive(int), default=1024, metavar="MB",
                   help="address-space limit of the student's process in MB (default 1024)")


def register(subparsers) -> None:
    from .assignments import ASSIGNMENTS

    hw = subparsers.add_parser("homework", help="homework assignments (starter files)")
    hsub = hw.add_subparsers(dest="homework_command", required=True, help="one of:")
    p = hsub.add_parser("init", help="write an assignment's starter file into DIR")
    p.add_argument("dir", help="folder for the starter file (created if missing)")
    p.add_argument("--assignment", required=True, choices=sorted(ASSIGNMENTS),
                   help="the assignment whose starter file to write")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.set_defaults(func=cmd_init)
    p = hsub.add_parser("gradescope-zip", help="write the Gradescope autograder zip (the "
                                                "project without its tests)")
    p.add_argument("out", help="the .zip file to write")
    p.add_argument("--assignment", required=True, choices=sorted(ASSIGNMENTS),
                   help="the assignment the autograder grades")
    p.set_defaults(func=cmd_zip)

    p = subparsers.add_parser("grade", help="grade one submission (Gradescope results.json)")
    p.add_argument("submission", nargs="?", help="the student's .py file (or a folder)")
    p.add_argument("--out", metavar="FILE",
                   help="results.json to write (results.md and artifacts/ next to it); its "
                        "folder must exist")
    p.add_argument("--gradescope", action="store_true",
                   help="read /autograder/submission, write /autograder/results/results.json")
    p.add_argument("--gradescope-root", default=GRADESCOPE_ROOT, help=argparse.SUPPRESS)
    p.add_argument("--only", metavar="N,N", help="comma-separated test numbers (e.g. 1.2,1.4)")
    _common(p)
    p.set_defaults(func=cmd_grade)

    p = subparsers.add_parser("grade-batch", help="grade a folder of submissions in parallel")
    p.add_argument("dir", help="folder with one .py file or one sub-folder per student")
    p.add_argument("--out", required=True, metavar="FOLDER",
                   help="output folder (summary.csv, <student>/...), outside DIR; the folder "
                        "it is in must exist")
    p.add_argument("--jobs", type=_positive(int), default=None,
                   help="parallel gradings (default: cores)")
    _common(p)
    p.set_defaults(func=cmd_batch)
