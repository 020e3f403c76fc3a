"""Benchmark: wall time to grade one submission, end to end (sandbox start, the student's
renders, expected renders, checks, diagnosis, pixel stories, results.json and artifacts).

    python -m explorer.grader.benchmark [--repeat 5] [--write docs/benchmarks/grader.md]

Uses the reference and planted-mistake submissions in tests/submissions/ of a source checkout.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

CASES = (("shading", "shading_reference.py"), ("shading", "shading_l_away.py"),
         ("raster", "raster_reference.py"), ("raster", "raster_depth_reversed.py"))
BUDGET_SECONDS = 10.0


def _cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def run(repeat: int = 5, root: Path | None = None) -> list[dict]:
    from .grade import grade

    root = root or Path(__file__).resolve().parents[2] / "tests" / "submissions"
    rows = []
    for assignment, name in CASES:
        times = []
        score = None
        for _ in range(repeat):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                report = grade(root / name, assignment)
                report.write(Path(tmp) / "results.json")
                times.append(time.perf_counter() - t0)
                score = (report.results["score"], report.results["max_score"])
        rows.append({"assignment": assignment, "submission": name, "score": score,
                     "median": statistics.median(times), "max": max(times)})
    return rows


def markdown(rows, repeat) -> str:
    worst = max(r["max"] for r in rows)
    lines = [
        "# Grader benchmark: time to grade one submission",
        "",
        f"Date {datetime.date.today().isoformat()}; {os.cpu_count()} cores ({_cpu_model()}); "
        f"Python {platform.python_version()}; {repeat} runs per submission.",
        "",
        "Rerun: `python -m explorer.grader.benchmark --write docs/benchmarks/grader.md`",
        "",
        "End to end, as `explorer grade` does it: start the sandboxed child, import the "
        "submission, render every test scene with the student's functions, render the expected "
        "scenes, compare buffer by buffer, match known mistakes, tell the worst pixels' stories, "
        "write results.json, results.md and the PNG artifacts. Budget: "
        f"{BUDGET_SECONDS:g} s per submission.",
        "",
        "| assignment | submission | score | median s | max s |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['assignment']} | {r['submission']} | {r['score'][0]:g} / "
                     f"{r['score'][1]:g} | {r['median']:.2f} | {r['max']:.2f} |")
    lines += ["", f"Slowest single grading: **{worst:.2f} s** "
                  f"({'within' if worst <= BUDGET_SECONDS else 'OVER'} the {BUDGET_SECONDS:g} s "
                  f"budget)."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--write", help="write the Markdown table to this file")
    args = p.parse_args(argv)
    rows = run(args.repeat)
    text = markdown(rows, args.repeat)
    print(text)
    if args.write:
        Path(args.write).parent.mkdir(parents=True, exist_ok=True)
        Path(args.write).write_text(text)
    return 0 if max(r["max"] for r in rows) <= BUDGET_SECONDS else 1


if __name__ == "__main__":
    raise SystemExit(main())
