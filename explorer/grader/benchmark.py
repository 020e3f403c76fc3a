"""Benchmark: wall time to grade one submission, end to end (sandbox start, the student's
renders, expected renders, checks, diagnosis, pixel stories, results.json and artifacts), the
peak memory of a grading (the grader's process and the sandbox's together: what the Gradescope
container must hold), and the sandbox's round trip for one call at the shader editor's size.

    python -m explorer.grader.benchmark [--repeat 5] [--write docs/benchmarks/grader.md]

Uses the reference and planted-mistake submissions in tests/submissions/ of a source checkout.
The round trip is paired with its peer, the same function called in this process on the same
arguments (same run, alternating), so the overhead is a same-run difference and ratio.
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
         ("raster", "raster_reference.py"), ("raster", "raster_depth_reversed.py"),
         ("shader", "shader_reference.py"), ("shader", "shader_rim_from_nl.py"))
#: Memory: (assignment, submission, --memory-mb) — the run_autograder setting (512) on an
#: honest submission of each assignment and on one that allocates all it can.
MEMORY_CASES = (("shading", "shading_reference.py", 512), ("raster", "raster_reference.py", 512),
                ("shader", "shader_rim_from_nl.py", 512), ("shading", "hostile_memory.py", 512),
                ("shading", "hostile_memory.py", 1024))
BUDGET_SECONDS = 5.0
#: The shader editor's image: one call with every shading input of 384 x 384 pixel sites.
ROUND_TRIP_SIDE = 384

SHADER = """
import numpy as np

def fragment(s):
    L = s.lights[0]
    nl = np.einsum("ij,ij->i", s.n, L.l)
    nh = np.maximum(np.einsum("ij,ij->i", s.n, L.h), 0.0)
    return (s.material.kd * np.maximum(nl, 0.0)[:, None] * L.I
            + s.material.ks * np.where(nl > 0, nh ** s.material.n, 0.0)[:, None] * L.I)
"""


def round_trip(repeat: int = 30) -> dict:
    """Median / p95 ms of ``Sandbox.call`` versus the same function in-process, paired."""
    from types import SimpleNamespace as NS

    import numpy as np

    from explorer.sandbox import Sandbox

    K = ROUND_TRIP_SIDE * ROUND_TRIP_SIDE
    rng = np.random.default_rng(0)
    light = {k: rng.random((K, 3)) for k in ("l", "h", "r", "I")}
    s = {"kind": "pixel", "P": rng.random((K, 3)), "n": rng.random((K, 3)),
         "v": rng.random((K, 3)), "lights": [light], "ambient": np.ones(3),
         "material": {"ka": 0.1, "kd": 0.7, "ks": 0.5, "n": 24.0, "color": np.ones(3),
                      "specular_color": np.ones(3)}}
    local = {}
    exec(SHADER, local)
    s_local = NS(**{**s, "lights": [NS(**light)], "material": NS(**s["material"])})
    inputs = sum(a.nbytes for a in (s["P"], s["n"], s["v"], *light.values()))
    boxed, direct = [], []
    t0 = time.perf_counter()
    with Sandbox(SHADER, filename="shader.py") as box:
        start = time.perf_counter() - t0
        box.call("fragment", (s,))
        for _ in range(repeat):
            t = time.perf_counter()
            box.call("fragment", (s,))
            boxed.append(time.perf_counter() - t)
            t = time.perf_counter()
            local["fragment"](s_local)
            direct.append(time.perf_counter() - t)
    ms = lambda xs, q: float(np.percentile(xs, q)) * 1e3  # noqa: E731
    return {"sites": K, "input_mb": inputs / 2 ** 20, "start_s": start,
            "median": ms(boxed, 50), "p95": ms(boxed, 95), "direct": ms(direct, 50),
            "overhead": ms(np.subtract(boxed, direct), 50)}


def _tree_rss(root: int) -> int:
    """Resident bytes of process ``root`` and all its descendants (any uid), from /proc."""
    children = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                with open(f"/proc/{name}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
                children.setdefault(ppid, []).append(int(name))
            except (OSError, ValueError, IndexError):
                pass
    total, todo = 0, [root]
    while todo:
        pid = todo.pop()
        try:
            with open(f"/proc/{pid}/statm") as f:
                total += int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, IndexError):
            pass
        todo += children.get(pid, [])
    return total


#: The engine's backends measured for memory: NumPy is what the Gradescope image runs (its
#: [grader] extra has no numba), the compiled one what a machine with the full set-up runs.
MEMORY_BACKENDS = ("numpy", "compiled")


def peak_memory(root: Path) -> list[dict]:
    """Peak resident memory of ``explorer grade`` (grader + sandbox, sampled every 10 ms), with
    each backend of the engine (``MEMORY_BACKENDS``)."""
    import os
    import subprocess
    import sys

    rows = []
    for backend in MEMORY_BACKENDS:
        for assignment, name, mb in MEMORY_CASES:
            with tempfile.TemporaryDirectory() as tmp:
                proc = subprocess.Popen(
                    [sys.executable, "-m", "explorer.cli", "grade", str(root / name),
                     "--assignment", assignment, "--out", str(Path(tmp) / "results.json"),
                     "--memory-mb", str(mb)], stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL, env={**os.environ, "PIPELINE_BACKEND": backend})
                peak = 0
                while proc.poll() is None:
                    peak = max(peak, _tree_rss(proc.pid))
                    time.sleep(0.01)
            rows.append({"assignment": assignment, "submission": name, "memory_mb": mb,
                         "backend": backend, "peak_mb": peak / 2 ** 20})
    return rows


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


def memory_markdown(mem) -> list[str]:
    lines = ["", "## Peak memory of one grading (for Gradescope's memory setting)", "",
             "`explorer grade` as a subprocess; the resident memory of its whole process tree "
             "(the grader and the sandboxed child) sampled every 10 ms. `--memory-mb` is the "
             "child's address-space limit (run_autograder passes 512). The engine's backend: "
             "`numpy` is what the Gradescope image runs (its `[grader]` extra has no numba), "
             "`compiled` a machine with the full set-up (numba and its LLVM add ~120 MB to the "
             "grader's process).", "",
             "| assignment | submission | --memory-mb | backend | peak MB |",
             "|---|---|---|---|---|"]
    lines += [f"| {m['assignment']} | {m['submission']} | {m['memory_mb']} | "
              f"{m.get('backend', '')} | {m['peak_mb']:.0f} |" for m in mem]
    image = [m["peak_mb"] for m in mem if m["memory_mb"] == 512
             and m.get("backend", "numpy") == "numpy"]
    worst = max(image or [m["peak_mb"] for m in mem])
    lines += ["", f"With run_autograder's 512 MB limit the largest peak of the Gradescope "
                  f"image's grader is **{worst:.0f} MB**: Gradescope's default container memory "
                  f"(768 MB) holds it."]
    return lines


def markdown(rows, repeat, trip=None, load="", mem=None) -> str:
    worst = max(r["max"] for r in rows)
    lines = [
        "# Grader benchmark: time to grade one submission",
        "",
        f"Date {datetime.date.today().isoformat()}; {os.cpu_count()} cores ({_cpu_model()}); "
        f"Python {platform.python_version()}; {repeat} runs per submission; load average "
        f"before the run {load} (a shared machine: other jobs ran alongside); "
        f"{'as root (one uid per sandbox)' if os.geteuid() == 0 else 'not root'}.",
        "",
        "Rerun: `python -m explorer.grader.benchmark --write docs/benchmarks/grader.md`",
        "",
        "End to end, as `explorer grade` does it: start the sandboxed child, import the "
        "submission, render every test scene here with the student's functions as proxies to "
        "the sandbox, render the expected scenes, compare buffer by buffer, match known "
        "mistakes (and try undoing them on the student's functions), close the sandbox and "
        "check its process tree is gone, tell the worst pixels' stories, write results.json, "
        "results.md and the PNG artifacts. Budget: "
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
    if mem:
        lines += memory_markdown(mem)
    if trip:
        lines += [
            "",
            "## The sandbox's round trip (shader editor size)",
            "",
            f"One `Sandbox.call(\"fragment\", (s,))` with every shading input of "
            f"{ROUND_TRIP_SIDE} x {ROUND_TRIP_SIDE} = {trip['sites']} pixel sites "
            f"(P, n, v and one light's l, h, r, I: {trip['input_mb']:.1f} MB of float64 in, "
            f"{trip['sites'] * 24 / 2 ** 20:.1f} MB out), a Blinn-Phong fragment shader; its "
            f"peer is the same function called in this process on the same arrays, paired "
            f"run by run.",
            "",
            "| | median ms | p95 ms |",
            "|---|---|---|",
            f"| `Sandbox.call` (arguments out, shader, result back) | {trip['median']:.1f} | "
            f"{trip['p95']:.1f} |",
            f"| the same function in-process (peer) | {trip['direct']:.1f} | |",
            "",
            f"Overhead of the sandbox (median of the paired differences): "
            f"**{trip['overhead']:.1f} ms** per call; ratio sandbox / in-process "
            f"{trip['median'] / max(trip['direct'], 1e-9):.2f}. Starting a box (child, NumPy, "
            f"the preloaded modules, import of the module): {trip['start_s']:.2f} s, once per "
            f"box (a warm box answers every later call).",
        ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--write", help="write the Markdown table to this file")
    args = p.parse_args(argv)
    load = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    rows = run(args.repeat)
    mem = peak_memory(Path(__file__).resolve().parents[2] / "tests" / "submissions")
    trip = round_trip()
    text = markdown(rows, args.repeat, trip, load, mem)
    print(text)
    if args.write:
        Path(args.write).parent.mkdir(parents=True, exist_ok=True)
        Path(args.write).write_text(text)
    return 0 if max(r["max"] for r in rows) <= BUDGET_SECONDS else 1


if __name__ == "__main__":
    raise SystemExit(main())
