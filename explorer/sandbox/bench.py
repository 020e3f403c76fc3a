"""What the sandbox costs, and how fair it is: a reproducible measurement.

    python -m explorer.sandbox.bench                          # this checkout
    python -m explorer.sandbox.bench --peer /path/to/other    # and another checkout, same run
    python -m explorer.sandbox.bench --peer ../main --write docs/benchmarks/sandbox.md

Each figure is measured in a fresh process of its own, for this checkout and (with ``--peer``)
another one, alternating round by round on the same machine, so that the ratio of the two is a
same-run ratio (the machine is shared: quote medians and ratios, with the load beside them):

- **call**: one ``Sandbox.call("fragment", (s,))`` at 384 x 384 pixel sites with every shading
  input (``explorer.grader.benchmark.round_trip``: P, n, v and one light's l, h, r, I), minus the
  same function called in-process on the same arrays (paired run by run): the sandbox's own cost;
- **start**: constructing a ``Sandbox`` (the box's process, NumPy and the preloaded modules,
  the import of a small module), median of several;
- **fairness**: lesson 14's render with a sandboxed preset (``SandboxShader``, the app's path,
  one k_s step per render) while two other sessions' shaders spin in their boxes just under
  the 2 s deadline, call after call, and while they are quiet, in six windows each, in turn
  (the machine's other load drifts): the ratio is how much one visitor slows another;
- **memory**: resident memory of one box (all its processes: RSS, so shared libraries count in
  full) just started, and after a 384 x 384 and a 768 x 768 lesson-14 render (toon preset).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[2]

CALL = """
import json
from explorer.grader.benchmark import round_trip
r = round_trip({repeat})
print(json.dumps({{"overhead": r["overhead"], "median": r["median"], "direct": r["direct"]}}))
"""

START = """
import json, time
from explorer.sandbox import Sandbox
Sandbox("import numpy\\n").close()  # warm the file cache
times = []
for _ in range({repeat}):
    t = time.perf_counter()
    box = Sandbox("import numpy as np\\ndef f(x):\\n    return x\\n")
    times.append(time.perf_counter() - t)
    box.close()
print(json.dumps({{"start": sorted(times)[len(times) // 2]}}))
"""

FAIRNESS = """
import json, threading, time
import numpy as np
from dataclasses import replace
from explorer.app.lessons import load_lesson
from explorer.app.shader_run import SandboxShader, render_with_shader
from explorer.app.state import LessonState
from explorer.shaders import preset_source

SPIN = "import time\\ndef fragment(s):\\n    t = time.time()\\n    while time.time() - t < 1.9:\\n        pass\\n    return s.P * 0\\n"
st = LessonState.from_lesson(load_lesson("14-programmable-shading"))
mine = SandboxShader(preset_source("toon")).start()
step = [0]

def renders(n):
    out = []
    for i in range(n):
        step[0] += 1  # a k_s never rendered before: shading runs again, with the shader
        st.material = replace(st.material, ks=0.2 + 0.0005 * step[0])
        t = time.perf_counter()
        render_with_shader(st.scene, st.camera, "phong", 384, st.specular, mine)
        out.append(time.perf_counter() - t)
    return out

spinning, done = threading.Event(), []
def spinner():
    other = LessonState.from_lesson(load_lesson("14-programmable-shading"))
    shader = SandboxShader(SPIN).start()
    k = 0
    while not done:
        if not spinning.wait(0.1):
            continue
        k += 1  # a new k_s each time, as a visitor dragging a slider: the shader runs again
        other.material = replace(other.material, ks=0.2 + 0.0005 * k)
        try:
            render_with_shader(other.scene, other.camera, "phong", 96, other.specular, shader)
        except Exception:
            pass
    shader.close()
threads = [threading.Thread(target=spinner) for _ in range(2)]
for t in threads:
    t.start()
renders(3)
alone, loaded = [], []
# Windows in turn (the machine's other load drifts): spinning, then quiet, {repeat} each.
for _ in range(6):
    spinning.set()
    time.sleep(0.6)          # both boxes are in their spin
    loaded += renders(max(1, {repeat} // 6))
    spinning.clear()
    time.sleep(2.3)          # their last spin is over
    alone += renders(max(1, {repeat} // 6))
done.append(1)
for t in threads:
    t.join()
mine.close()
med = lambda xs: float(np.median(xs)) * 1e3
print(json.dumps({{"alone": med(alone), "loaded": med(loaded)}}))
"""

MEMORY = """
import json, os
from explorer.app.lessons import load_lesson
from explorer.app.shader_run import SandboxShader, render_with_shader
from explorer.app.state import LessonState
from explorer.shaders import preset_source

def tree(pid):
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        for tid in os.listdir(f"/proc/{{p}}/task"):
            try:
                todo += [int(c) for c in open(f"/proc/{{p}}/task/{{tid}}/children").read().split()]
            except OSError:
                pass
    return out

def rss(pids):
    total = 0
    for p in pids:
        for line in open(f"/proc/{{p}}/status"):
            if line.startswith("VmRSS:"):
                total += int(line.split()[1])
    return total / 1024

st = LessonState.from_lesson(load_lesson("14-programmable-shading"))
out = {{}}
for size in (384, 768):
    shader = SandboxShader(preset_source("toon")).start()
    pids = tree(shader._box._child.proc.pid)
    out["box_idle_mb"] = rss(pids)
    render_with_shader(st.scene, st.camera, "phong", size, st.specular, shader)
    out[f"box_{{size}}_mb"] = rss(pids)
    shader.close()
print(json.dumps(out))
"""


def _run(checkout: Path, code: str, timeout=600) -> dict:
    env = {**os.environ, "PYTHONPATH": str(checkout), "PYTHONDONTWRITEBYTECODE": "1"}
    out = subprocess.run([sys.executable, "-c", code], cwd=checkout, env=env, text=True,
                         capture_output=True, timeout=timeout)
    if out.returncode != 0:
        raise RuntimeError(f"{checkout}: {out.stderr.strip()[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _commit(checkout: Path) -> str:
    out = subprocess.run(["git", "-C", str(checkout), "log", "-1", "--format=%h %s"],
                         capture_output=True, text=True)
    return f"`{out.stdout.strip()[:60]}`" if out.returncode == 0 else checkout.name


def _load() -> str:
    return " / ".join(f"{x:.2f}" for x in os.getloadavg())


def measure(checkouts: dict, rounds: int, repeat: int) -> dict:
    """{name: {figure: [values, one per round]}}, the checkouts alternating round by round."""
    results = {name: {} for name in checkouts}
    loads = []
    for _ in range(rounds):
        loads.append(_load())
        for name, path in checkouts.items():
            r = results[name]
            for key, value in _run(path, CALL.format(repeat=repeat)).items():
                r.setdefault(key, []).append(value)
            r.setdefault("start", []).append(_run(path, START.format(repeat=7))["start"])
            fair = _run(path, FAIRNESS.format(repeat=repeat))
            for key, value in fair.items():
                r.setdefault(key, []).append(value)
            for key, value in _run(path, MEMORY.format()).items():
                r.setdefault(key, []).append(value)
    results["_loads"] = loads
    return results


def report(results: dict, checkouts: dict, command: str) -> str:
    med = statistics.median
    names = list(checkouts)
    lines = ["# Sandbox: cost and fairness",
             "",
             f"Rerun: `{command}`",
             "",
             f"{time.strftime('%Y-%m-%d')}; {os.cpu_count()} cores; Python "
             f"{sys.version.split()[0]}; load average (1 / 5 / 15 min) at each round's start: "
             + "; ".join(results["_loads"]) + ".",
             "",
             "| checkout | call overhead, 384² (ms) | call total (ms) | in-process (ms) | box start "
             "(ms) | benign render alone (ms) | with 2 spinning boxes (ms) | slowdown | box "
             "memory: idle / after a 384² / 768² render (MB) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name in names:
        r = results[name]
        slow = med(r["loaded"]) / med(r["alone"])
        lines.append(f"| {name} ({_commit(checkouts[name])}) | {med(r['overhead']):.1f} | "
                     f"{med(r['median']):.1f} | {med(r['direct']):.1f} | "
                     f"{1e3 * med(r['start']):.0f} | {med(r['alone']):.1f} | "
                     f"{med(r['loaded']):.1f} | {slow:.2f}x | {med(r['box_idle_mb']):.0f} / "
                     f"{med(r['box_384_mb']):.0f} / {med(r['box_768_mb']):.0f} |")
    if len(names) == 2:
        a, b = (results[n] for n in names)
        lines += ["", f"Same-run ratios {names[0]} / {names[1]}: call overhead "
                  f"{med(a['overhead']) / med(b['overhead']):.2f}x, box start "
                  f"{med(a['start']) / med(b['start']):.2f}x."]
    lines += ["", "Medians over the rounds (each round: the median of its own calls or renders)."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m explorer.sandbox.bench",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--peer", type=Path, help="another checkout, measured in the same run")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--repeat", type=int, default=30, help="calls or renders per round")
    p.add_argument("--write", type=Path, help="write the report (Markdown) here")
    args = p.parse_args(argv)
    checkouts = {"this": HERE}
    if args.peer:
        checkouts["peer"] = args.peer.resolve()
    command = "python -m explorer.sandbox.bench " + " ".join(argv if argv is not None
                                                             else sys.argv[1:])
    text = report(measure(checkouts, args.rounds, args.repeat), checkouts, command.strip())
    print(text)
    if args.write:
        args.write.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
