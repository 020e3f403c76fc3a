"""Grade a folder of submissions in parallel: one results.json per student and a summary CSV.

Each submission is graded in its own worker process (which starts the sandboxed child for the
student's code). Nothing is written until EVERY submission is graded, so no student's code can
find another student's expected images on disk while it runs.
"""
from __future__ import annotations

import csv
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from .sandbox import Limits


def find_submission(path: Path, assignment: str) -> Path | None:
    """The .py file of a submission: ``path`` itself, or inside a folder ``<starter name>``
    (e.g. shading.py), else the only .py file (searched recursively)."""
    from .assignments import get

    path = Path(path)
    if path.is_file():
        return path if path.suffix == ".py" else None
    starter = get(assignment).starter
    direct = sorted(path.rglob(starter))
    if direct:
        return direct[0]
    files = sorted(p for p in path.rglob("*.py") if p.is_file())
    return files[0] if len(files) == 1 else None


def list_submissions(folder: Path) -> list[tuple[str, Path]]:
    """(student, path) for every .py file and sub-folder of ``folder``, sorted by name."""
    out = []
    for p in sorted(Path(folder).iterdir()):
        if p.name.startswith(".") or p.name == "__pycache__":
            continue
        if p.is_dir() or p.suffix == ".py":
            out.append((p.stem if p.is_file() else p.name, p))
    return out


def _grade_one(student, path, assignment, limits, visible_only):
    from .grade import failed_results, grade

    t0 = time.monotonic()
    sub = find_submission(Path(path), assignment)
    if sub is None:
        msg = (f"no Python file found in `{Path(path).name}` (expected `"
               f"{assignment}.py` or exactly one .py file)")
        return student, failed_results(assignment, msg), {}, msg, time.monotonic() - t0, msg
    try:
        report = grade(sub, assignment, limits=limits, visible_only=visible_only)
    except Exception as exc:  # never lose a student's row
        msg = f"the grader failed on this submission: {type(exc).__name__}: {exc}"
        return student, failed_results(assignment, msg), {}, msg, time.monotonic() - t0, msg
    problems = "; ".join(f"{o.test.number} {o.status}" for o in report.outcomes
                         if o.status != "ok")
    return (student, report.results, report.artifacts, report.markdown, time.monotonic() - t0,
            problems)


def progress_line(done: int, total: int, elapsed: float, width: int = 30) -> str:
    filled = int(width * done / max(total, 1))
    eta = elapsed / done * (total - done) if done else 0.0
    return (f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} submissions, "
            f"{elapsed:.1f} s elapsed, ~{eta:.0f} s left")


def grade_folder(folder, assignment: str, out_dir, jobs: int | None = None,
                 limits: Limits | None = None, visible_only: bool = False,
                 progress=sys.stderr) -> list[dict]:
    """Grade every submission in ``folder``; writes ``out_dir/<student>/results.json`` (+ .md
    and artifacts/) and ``out_dir/summary.csv``. Returns the summary rows."""
    from .assignments import get
    from .grade import Report

    a = get(assignment)
    subs = list_submissions(Path(folder))
    out_dir = Path(out_dir)
    jobs = max(1, jobs or multiprocessing.cpu_count())
    limits = limits or Limits()
    t0 = time.monotonic()
    done = []
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = [pool.submit(_grade_one, s, str(p), assignment, limits, visible_only)
                   for s, p in subs]
        if progress:
            progress.write(progress_line(0, len(subs), 0.0))
        for fut in as_completed(futures):
            done.append(fut.result())
            if progress:
                progress.write(progress_line(len(done), len(subs), time.monotonic() - t0))
                progress.flush()
    if progress:
        progress.write("\n")
    # Everything is graded: only now write results and pictures.
    rows = []
    tests = [t for t in a.tests if not visible_only or t.visibility == "visible"]
    for student, results, artifacts, markdown, seconds, problems in sorted(done,
                                                                          key=lambda d: d[0]):
        Report(results, artifacts, [], markdown).write(out_dir / student / "results.json")
        by_number = {t.get("number"): t for t in results.get("tests", [])}
        row = {"student": student, "score": results.get("score", 0.0),
               "max_score": results.get("max_score", 0.0),
               "percent": round(100 * results.get("score", 0.0)
                                / (results.get("max_score") or 1), 1),
               "seconds": round(seconds, 2)}
        for t in tests:
            row[f"test {t.number}"] = by_number.get(t.number, {}).get("score", 0.0)
        row["problems"] = problems
        rows.append(row)
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "summary.csv", "w", newline="") as f:
        fields = (["student", "score", "max_score", "percent"] + [f"test {t.number}" for t in tests]
                  + ["problems", "seconds"])
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    return rows
