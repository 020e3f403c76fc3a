"""A class at once, CI-sized: ``explorer serve`` (a real server process) with light sessions
pressing k_s every 400 ms (``explorer.bench.classroom``). Every press must be answered by an image
rendered with its value (or a later one of the same session), the last image must show the last
value, and answers come within a generous bound (the figures themselves are in docs/deploy.md,
measured with ``python -m explorer.bench.classroom``)."""
import asyncio
import sys

import pytest

from explorer.bench import classroom as B
from explorer.bench import session as S
from explorer.bench.procstat import rss_bytes

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="reads /proc")


def test_pressed_values_step_by_one_slider_step_and_stay_in_range():
    values = [S.pressed_value(i, 0.5) for i in range(200)]
    steps = [round(abs(b - a), 4) for a, b in zip([0.5] + values, values)]
    assert set(steps) == {S.STEP}
    assert min(values) == S.LOW and max(values) == S.HIGH


def test_analyse_counts_latency_coalesced_and_lost_presses():
    log = S.SessionLog(presses=[(0.0, 0.51), (0.4, 0.52), (0.8, 0.53), (1.2, 0.54)],
                       images=[(0.05, 0.51, 2.0),            # press 0: 50 ms
                               (0.9, 0.53, 2.0),             # press 1 merged into 2: 500 ms
                               (1.0, 0.52, 2.0)])            # a stale image answers nothing
    a = B.analyse(log)
    assert a["presses"] == 4 and a["coalesced"] == 1
    assert [round(x) for x in a["latency"]] == [50, 500, 100]
    assert a["lost"] == 1                                   # 0.54 never shown: stuck picture
    assert not a["final_ok"]
    log.images.append((1.5, 0.54, 2.0))                     # ... until it comes, 300 ms late
    a = B.analyse(log)
    assert a["lost"] == 0 and a["final_ok"] and round(a["latency"][-1]) == 300


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def _check(logs, presses_each):
    for log in logs:
        a = B.analyse(log)
        assert not a["errors"], a["errors"]
        assert a["presses"] >= presses_each
        assert a["lost"] == 0, a
        # the page ends on the last value pressed
        assert round(log.images[-1][1], 4) == round(log.presses[-1][1], 4)
        assert max(a["latency"]) < 3000, a["latency"]        # generous: CI machines are slow
        assert all(ms is not None and ms >= 0 for ms in a["render_ms"])
    return [B.analyse(log) for log in logs]


def test_two_light_sessions_lose_no_update():
    with S.Server(num_procs=1) as server:
        pids = server.pids
        before = rss_bytes(pids)
        logs = asyncio.run(B.run_light(server.url, sessions=2, seconds=3.2))
        after = rss_bytes(pids)
    _check(logs, presses_each=8)
    assert before > 50e6 and after >= before * 0.9


def test_num_procs_two_serves_sessions_from_two_processes():
    with S.Server(num_procs=2) as server:
        commands = [_cmdline(p) for p in server.pids]
        logs = asyncio.run(B.run_light(server.url, sessions=2, seconds=1.6))
    # Panel's --num-procs: one parent that forks two server processes (under explorer serve,
    # besides any helper the engine starts, e.g. its worker process)
    assert sum("-m panel serve" in c for c in commands) == 3, commands
    _check(logs, presses_each=4)
