"""The operating system's walls around a box, each shown by an attack (docs/grading.md's table).

Every attack runs with the audit hook ON, as a real submission or shader would: these are the
attacks the hook cannot see (no audit event) or the parent's own weak spots, so what stops them
is the kernel (namespaces, the system-call filter, limits) or the parent's bounds. The whole
module also runs as an unprivileged uid (tests/test_as_user.py), where the box shares the
server's uid outside its namespaces.
"""
import errno
import json
import os
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from explorer.sandbox import (Sandbox, SandboxBusy, SandboxCrashed, SandboxLimits,
                              SandboxUnavailable, UserCodeError, current_walls, launcher, wire)
from explorer.sandbox import walls as W
from explorer.sandbox.procs import proc_status

ROOT = Path(__file__).resolve().parents[1]
FAST = SandboxLimits(import_seconds=10.0, call_seconds=10.0)
AS_ROOT = os.geteuid() == 0
needs_namespaces = pytest.mark.skipif(not current_walls().namespaces,
                                      reason=f"no namespaces here: {current_walls().reason}")


def outcome(source, name="attack", args=(), **kw):
    with Sandbox(source, filename="attack.py", limits=FAST, **kw) as box:
        return box.call(name, args), box


# ---------------------------------------------------------------------------------------------
# A visitor kills or starves the server: no audit event for any of these; the filter refuses.
STARVE = '''
import errno, os, signal

def attack(pid):
    out = {}
    def attempt(name, fn):
        try:
            fn()
            out[name] = "done"
        except OSError as exc:  # the kernel's errno, or the hook's SandboxRefused
            out[name] = errno.errorcode.get(exc.errno) or type(exc).__name__
    attempt("pidfd_kill", lambda: signal.pidfd_send_signal(os.pidfd_open(pid), 9))
    attempt("renice", lambda: os.setpriority(os.PRIO_PROCESS, pid, 19))
    attempt("renice_user", lambda: os.setpriority(os.PRIO_USER, 0, 19))
    attempt("idle", lambda: os.sched_setscheduler(pid, os.SCHED_IDLE, os.sched_param(0)))
    attempt("affinity", lambda: os.sched_setaffinity(pid, {0}))
    attempt("own_affinity", lambda: os.sched_setaffinity(0, {0}))
    attempt("ptrace_mem", lambda: open(f"/proc/{pid}/mem", "rb").read(1))
    return out
'''


@pytest.mark.parametrize("guard", [False, True], ids=["kernel alone", "with the hook"])
def test_no_signal_priority_or_cpu_change_reaches_the_parent(guard):
    me = os.getpid()
    before = (os.getpriority(os.PRIO_PROCESS, me), os.sched_getscheduler(me),
              os.sched_getaffinity(me))
    got, box = outcome(STARVE, args=(me,), _guard=guard)
    calls = ("pidfd_kill", "renice", "renice_user", "idle", "affinity", "own_affinity")
    if guard:  # the hook's stand-ins say it first, and log it (CPython audits none of these)
        assert {got[c] for c in calls} == {"SandboxRefused"}, got
        assert box.refusal_count >= len(calls) - 1
        assert any("pidfd_open is not allowed" in t for _, t in box.refusals), box.refusals
    else:      # what stops them: the system-call filter
        assert {got[c] for c in calls} == {"EPERM"}, got
    assert got["ptrace_mem"] != "done"  # the hook, and (namespaces) there is no /proc at all
    assert (os.getpriority(os.PRIO_PROCESS, me), os.sched_getscheduler(me),
            os.sched_getaffinity(me)) == before


@needs_namespaces
def test_the_box_sees_no_other_process_file_or_network():
    source = f'''
import errno, os
def attack():
    def err(fn):
        try:
            fn()
            return "done"
        except OSError as exc:
            return errno.errorcode.get(exc.errno, str(exc.errno))
    def ls(path):
        try:
            return sorted(os.listdir(path))
        except OSError:
            return []
    return {{"shadow": err(lambda: os.stat("/etc/shadow")),
             "project": err(lambda: os.stat({str(ROOT / "pipeline")!r})),
             "proc": err(lambda: os.readlink("/proc/1/exe")),
             "pidfd": err(lambda: os.pidfd_open(1)),
             "checkout": ls({str(ROOT)!r}),
             "root": sorted(os.listdir("/")),
             "pid": os.getpid(), "ppid": os.getppid()}}
'''
    got, box = outcome(source, _guard=False)  # the OS's view, without the hook's refusals
    assert got["shadow"] == got["project"] == got["proc"] == "ENOENT", got
    assert got["pidfd"] == "EPERM"
    # only the folders on the way to what is bound: the interpreter, NumPy, the libraries
    from explorer.sandbox.config import python_layout

    layout = python_layout()
    bound = [layout.executable, layout.stdlib, *layout.numpy]
    assert set(got["root"]) <= {"usr", "lib", "lib64", "lib32", "libx32", "dev", "box"} | {
        Path(p).parts[1] for p in bound}, got["root"]
    # of the checkout, at most the way to NumPy (a venv inside it, as the README makes it)
    assert set(got["checkout"]) <= {Path(p).relative_to(ROOT).parts[0] for p in bound
                                    if Path(p).is_relative_to(ROOT)}, got["checkout"]
    assert got["pid"] == 2 and got["ppid"] == 1  # its own PID namespace (bwrap is 1)
    seen = box.walls
    assert seen["pid_namespace_depth"] >= 2 and seen["seccomp"] and seen["no_new_privs"]
    assert {"pid", "net", "mnt", "ipc", "uts"} <= set(seen["namespaces"])
    net = f'''
def attack():
    import socket
    try:
        socket.socket()
    except OSError as exc:
        return exc.errno
'''
    assert outcome(net, _guard=False)[0] == errno.EPERM


# ---------------------------------------------------------------------------------------------
# Boxes die with the parent, whatever thread started them.
ORPHAN = textwrap.dedent('''
    import json, sys, threading, time
    from concurrent.futures import ThreadPoolExecutor
    from explorer.sandbox import Sandbox, SandboxLimits

    src = "import time\\ndef nap(t):\\n    time.sleep(t)\\n    return t\\n"
    pool = ThreadPoolExecutor(1)   # a session's worker thread, as in the app
    box = pool.submit(lambda: Sandbox(src, limits=SandboxLimits(call_seconds=60))).result()
    pool.shutdown(wait=True)       # ... and that thread is gone
    threading.Thread(target=lambda: box.call("nap", (60,)), daemon=True).start()
    time.sleep(0.5)
    print(json.dumps([box._child.pid, box._child.top, box._child.proc.pid]), flush=True)
    time.sleep(120)
''')


def test_no_box_outlives_its_parent_killed_mid_call():
    proc = subprocess.Popen([sys.executable, "-c", ORPHAN], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        pids = [p for p in json.loads(proc.stdout.readline()) if p]
        assert all(_running(p) for p in pids)  # the box sleeps in its call
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        time.sleep(1.0)
        assert [p for p in pids if _running(p)] == []
    finally:
        proc.kill()


def _running(pid) -> bool:
    st = proc_status(str(pid))
    return st is not None and st[1] not in ("Z", "X")


# ---------------------------------------------------------------------------------------------
# The parent bounds every reply before it parses it.
BOMB = '''
import os, struct, sys
H = sys.modules["__main__"]

def forged(mb):
    body = b"[" + b"[]," * (mb * 349525) + b"[]]"
    os.write(int(sys.argv[2]), struct.pack("<Q8s", len(body) + 4, b"guessed!")
             + struct.pack("<I", len(body)) + body)
    return 1

def genuine(n):
    real = H.encode

    def fake(header, value=None, **kw):   # the harness sends this, with the real id
        H.encode = real
        h = b'{"ok":true,"v":' + b"[" + b"[]," * n + b"[]]" + b'}'
        return struct.pack("<I", len(h)) + h

    H.encode = fake
    return 1
'''


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(ln.split()[1]) for ln in f if ln.startswith("VmRSS")) / 1024


def test_reply_frames_are_bounded_before_anything_is_parsed():
    with Sandbox(BOMB, limits=FAST) as box:
        rss = _rss_mb()
        t0 = time.monotonic()
        with pytest.raises(SandboxCrashed) as info:  # 60 MB of empty lists, its own frame
            box.call("forged", (60,))
        assert "does not answer this request" in str(info.value)
        with pytest.raises(SandboxCrashed) as info:  # 1.2 MB, 400,000 values: too many
            box.call("genuine", (400_000,))
        assert "garbled" in str(info.value) and "more than" in str(info.value)
        assert time.monotonic() - t0 < 5 and _rss_mb() - rss < 100
        assert box.forged_replies == 1


def test_wire_bounds_headers_and_shapes():
    big = b"[" + b"[]," * 2_000_000 + b"[]]"
    for raw in (big, b'{"v":' + b"[" * 500 + b"]" * 500 + b"}"):
        with pytest.raises(wire.WireError):
            wire.decode(struct.pack("<I", len(raw)) + raw)
    for shape in ([0, 1 << 62], [1 << 41, 0], [-1], [2.5]):
        raw = json.dumps({"v": {"a": 0}, "arrays": [["<f8", shape, 0, -1]]}).encode()
        with pytest.raises(wire.WireError):  # never a ValueError that would leave the child
            wire.decode(struct.pack("<I", len(raw)) + raw)


# ---------------------------------------------------------------------------------------------
# The integrity signals are out of the user code's reach.
REPLACE_LOG = '''
import os, sys
cfg = __import__("__main__")._cfg
kept = os.dup(cfg["log_fd"])                     # keep the pipe open (no EOF for the parent)
os.dup2(os.open({target!r}, {flags}), cfg["log_fd"])   # something else where the log was

def attack():
    try:
        import pipeline
    except ImportError:
        pass
    try:
        open("/etc/passwd").read()
    except OSError:
        pass
    return "clean?"
'''


@pytest.mark.parametrize("target,flags", [("/dev/null", "os.O_RDONLY"),
                                          ("decoy.log", "os.O_WRONLY | os.O_CREAT")])
def test_a_replaced_refusal_log_is_tampering(target, flags):
    source = REPLACE_LOG.format(target=target, flags=flags)
    with Sandbox(source, filename="attack.py", limits=FAST) as box:
        with pytest.raises(SandboxCrashed) as info:
            box.call("attack", ())
        assert "refusal log" in str(info.value) and box.log_closed


def test_a_refusal_the_log_did_not_hear_is_tampering():
    source = ("class SandboxRefused(PermissionError):\n    pass\n"
              "def attack():\n    raise SandboxRefused('reading x is not allowed')\n")
    with Sandbox(source, filename="attack.py", limits=FAST) as box:
        with pytest.raises(UserCodeError):
            box.call("attack", ())
        assert box.log_closed and box.refusal_count == 0


SEEK_IDS = '''
import os, struct, sys

def attack():
    found, tried = [], {}
    def attempt(name, fn):
        try:
            found.append(fn())
            tried[name] = "worked"
        except Exception as exc:
            tried[name] = type(exc).__name__
    attempt("getframe", lambda: sys._getframe(1).f_locals)
    def tb():
        try:
            1 / 0
        except ZeroDivisionError as e:
            return e.__traceback__.tb_frame.f_back.f_locals
    attempt("tb_frame", tb)
    def gen():
        g = (x for x in [1])
        return g.gi_frame
    attempt("gi_frame", gen)
    def builtin():
        import _imp, importlib.machinery as m
        return _imp.create_builtin(m.ModuleSpec("gc", None)).get_objects()
    attempt("create_builtin", builtin)
    h = vars(sys.modules["__main__"])
    guesses = [v for v in list(h.values()) if isinstance(v, bytes) and len(v) == 8]
    guesses.append(b"12345678")
    os.write(int(sys.argv[2]), b"".join(struct.pack("<Q8s", 0, g) for g in guesses))
    return tried
'''


def test_request_ids_are_out_of_the_user_codes_reach():
    with Sandbox(SEEK_IDS, filename="attack.py", limits=FAST) as box:
        with pytest.raises(SandboxCrashed) as info:
            box.call("attack", ())
        assert "does not answer this request" in str(info.value) and box.forged_replies == 1
        # _imp was refused and logged; the frame routes refused without a log line
        assert any("through _imp" in text for _, text in box.refusals)
    probe = SEEK_IDS.replace("    os.write(int(sys.argv[2])", "    pass  # os.write(")
    tried, _ = outcome(probe)
    assert tried == {"getframe": "FramesRefused", "tb_frame": "SandboxRefused",
                     "gi_frame": "SandboxRefused", "create_builtin": "ImportError"}, tried


def test_honest_code_that_asks_for_frames_still_works_unflagged():
    source = '''
import collections, enum, typing
def attack():
    P = collections.namedtuple("P", "x y")
    Color = enum.Enum("Color", "RED GREEN")
    T = typing.TypeVar("T")
    return [P(1, 2).y, Color.GREEN.value, T.__name__]
'''
    got, box = outcome(source)
    assert got == [2, 2, "T"] and box.refusal_count == 0 and not box.log_closed


# ---------------------------------------------------------------------------------------------
# The box's folder: honest work in it is fine; its size is capped and it starts empty.
def test_honest_file_work_in_its_own_folder_is_not_refused():
    source = '''
import os
def attack():
    os.mkdir("d")
    os.makedirs("d/e/f")
    open("d/a.txt", "w").write("a")
    os.rename("d/a.txt", "d/b.txt")
    os.replace("d/b.txt", "c.txt")
    os.remove("c.txt")
    os.rmdir("d/e/f")
    return sorted(os.listdir("d"))
'''
    got, box = outcome(source)
    assert got == ["e"] and box.refusal_count == 0 and not box.log_closed


FILL = '''
import os
def fill(tag):
    n = 0
    try:
        while n < 10:
            with open(f"{tag}{n}.bin", "wb") as f:
                f.write(b"x" * (1 << 20))
            n += 1
    except OSError:
        pass
    return [n, sorted(os.listdir("."))[:3]]
def die():
    os._exit(3)
'''


@pytest.fixture(params=["namespaces", "fallback"])
def mode(request, monkeypatch):
    if request.param == "namespaces" and not current_walls().namespaces:
        pytest.skip(f"no namespaces here: {current_walls().reason}")
    monkeypatch.setenv(W.MODE_ENV, "auto" if request.param == "namespaces" else "fallback")
    W.forget()
    yield request.param
    W.forget()


def test_the_folder_is_capped_and_starts_empty_after_a_restart(mode):
    limits = SandboxLimits(import_seconds=10, call_seconds=10, folder_mb=4)
    with Sandbox(FILL, limits=limits) as box:
        assert box.plan.namespaces == (mode == "namespaces")
        for round_ in range(3):  # the cap holds whatever restarts happen in between
            try:
                n, first = box.call("fill", (f"r{round_}-",))
                assert n <= 4 and first[0].startswith(f"r{round_}-")  # nothing of before
            except SandboxCrashed as exc:  # the parent's own check (no namespaces)
                assert mode == "fallback" and "folder holds more than its limit" in str(exc)
            with pytest.raises(SandboxCrashed):
                box.call("die", ())
        assert box.restarts == (2 if mode == "namespaces" else 5)


# ---------------------------------------------------------------------------------------------
# Shared regions: arguments a function keeps stay what they were.
def test_arguments_the_code_keeps_are_its_own():
    source = '''
KEPT = []
def keep(a, b):
    KEPT.append((a, b))
    return [float(x.sum()) for pair in KEPT for x in pair]
'''
    rng = np.random.default_rng(7)
    first = [rng.normal(size=(200_000, 3)) for _ in range(2)]
    second = [rng.normal(size=(200_000, 3)) for _ in range(2)]
    with Sandbox(source, limits=FAST) as box:
        box.call("keep", tuple(first))
        sums = box.call("keep", tuple(second))  # written where the first ones were sent
    assert sums == [float(x.sum()) for x in first + second]


# ---------------------------------------------------------------------------------------------
# Fair between boxes; a cap on all of them.
def _nice(pid) -> int:
    with open(f"/proc/{pid}/stat") as f:
        return int(f.read().rsplit(")", 1)[1].split()[16])


def _policy(pid) -> int:
    with open(f"/proc/{pid}/stat") as f:
        return int(f.read().rsplit(")", 1)[1].split()[38])


def test_a_call_that_burns_cpu_drops_its_box_to_the_lowest_priority():
    source = ("import time\ndef spin(t):\n    t0 = time.process_time()\n"
              "    while time.process_time() - t0 < t:\n        pass\n"
              "def nap(t):\n    time.sleep(t)\n")
    with Sandbox(source, limits=FAST) as quick, Sandbox(source, limits=FAST) as slow:
        quick.call("spin", (0.01,))
        quick.call("nap", (0.6,))  # long, but no CPU: keeps its priority
        slow.call("spin", (0.6,))  # 0.6 s of CPU
        assert _nice(quick._child.pid) == 0 and _policy(quick._child.pid) == 0
        assert _nice(slow._child.pid) == 19 and _policy(slow._child.pid) == os.SCHED_IDLE
        slow._child.kill()  # its next child starts demoted too
        slow.stop()
        slow.call("spin", (0.0,))
        assert _policy(slow._child.pid) == os.SCHED_IDLE and slow.restarts == 1


def test_live_boxes_are_capped_with_a_clear_message(monkeypatch, tmp_path):
    cap = launcher.Capacity(max_boxes=2, memory_mb=1 << 20, idle_seconds=3600,
                            ledger=tmp_path / "boxes")
    monkeypatch.setattr(launcher, "CAPACITY", cap)
    src = "def f():\n    return 1\n"
    with Sandbox(src, limits=FAST), Sandbox(src, limits=FAST):
        with pytest.raises(SandboxBusy) as info:
            Sandbox(src, limits=FAST)
        assert "2 of 2 boxes" in str(info.value) and "try again" in str(info.value)
    cap.idle_seconds = 0.0  # now the least recently used idle box makes room
    with Sandbox(src, limits=FAST) as a, Sandbox(src, limits=FAST) as b:
        b.call("f", ())
        with Sandbox(src, limits=FAST) as c:
            assert c.call("f", ()) == 1 and not a.alive and b.alive
            assert a.call("f", ()) == 1 and a.restarts == 1  # transparently back
    memory = launcher.Capacity(max_boxes=10, memory_mb=FAST.footprint_mb() + 1,
                               idle_seconds=3600, ledger=tmp_path / "boxes")
    monkeypatch.setattr(launcher, "CAPACITY", memory)
    with Sandbox(src, limits=FAST):
        with pytest.raises(SandboxBusy) as info:
            Sandbox(src, limits=FAST)
        assert f"{FAST.footprint_mb()} MB" in str(info.value)
    assert memory.used() == (0, 0)


def test_the_cap_counts_every_process_of_the_machine(tmp_path, monkeypatch):
    # another server process's box (an entry of a live process in the ledger) counts too
    ledger = tmp_path / "boxes"
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        ledger.write_text(f"{other.pid} {launcher.process_start(other.pid)} 1 100\n"
                          f"999999999 0 2 100\n")  # a dead process's entry: dropped
        cap = launcher.Capacity(max_boxes=2, memory_mb=1 << 20, idle_seconds=3600,
                                ledger=ledger)
        assert cap.used() == (1, 100)
        monkeypatch.setattr(launcher, "CAPACITY", cap)
        src = "def f():\n    return 1\n"
        with Sandbox(src, limits=FAST):
            assert cap.used() == (2, 100 + FAST.footprint_mb())
            with pytest.raises(SandboxBusy):
                Sandbox(src, limits=FAST)
        assert cap.used() == (1, 100)
    finally:
        other.kill()
        other.wait()


# ---------------------------------------------------------------------------------------------
# A box that cannot be built is the machine's problem, said before any user code runs.
@pytest.fixture
def fresh_walls(monkeypatch):
    W.forget()
    yield monkeypatch
    W.forget()


def test_required_namespaces_that_cannot_be_had_are_unavailable(fresh_walls):
    fresh_walls.setenv(W.MODE_ENV, "namespaces")
    fresh_walls.setenv(W.BWRAP_ENV, "/bin/false")
    with pytest.raises(SandboxUnavailable) as info:
        Sandbox("raise SystemExit('user code ran')\n", limits=FAST)
    assert "bubblewrap cannot build a box here" in info.value.reason


def test_without_namespaces_auto_falls_back_and_says_why(fresh_walls):
    fresh_walls.setenv(W.BWRAP_ENV, "/bin/false")
    w = current_walls()
    assert not w.namespaces and "bubblewrap cannot build a box here" in w.reason
    assert w.level.startswith("fallback") and "missing because" in "\n".join(w.lines())
    with Sandbox("def f():\n    return 5\n", limits=FAST) as box:
        assert box.call("f", ()) == 5 and box.walls["namespaces"] == []
        assert box.walls["seccomp"] == w.seccomp  # the child loaded the filter itself


@pytest.mark.skipif(not AS_ROOT, reason="the box's own uid exists only under a root parent")
def test_a_folder_the_box_cannot_reach_is_unavailable(fresh_walls, tmp_path):
    fresh_walls.setenv(W.MODE_ENV, "fallback")
    private = tmp_path / "private"
    private.mkdir(mode=0o700)
    fresh_walls.setenv("TMPDIR", str(private))
    import tempfile
    fresh_walls.setattr(tempfile, "tempdir", None)
    with pytest.raises(SandboxUnavailable) as info:
        Sandbox("def f():\n    return 1\n", limits=FAST)
    assert "cannot enter" in info.value.reason and str(private) in info.value.reason


def test_a_missing_interpreter_is_unavailable(fresh_walls):
    import dataclasses

    from explorer.sandbox import config

    layout = config.python_layout()
    fresh_walls.setattr(config, "_LAYOUT", [dataclasses.replace(
        layout, executable="/nonexistent/python3")])
    with pytest.raises(SandboxUnavailable) as info:
        Sandbox("def f():\n    return 1\n", limits=FAST)
    assert "nonexistent" in info.value.reason


def test_walls_are_reported():
    w = current_walls()
    s = w.summary()
    assert s["level"] == w.level and s["uid"] and s["limits"] and s["cgroup"]
    if w.namespaces:
        assert {"pid", "net", "mnt"} <= set(s["namespaces"]) and "bwrap" in w.bwrap
        assert (AS_ROOT and "user" not in s["namespaces"]) or "user" in s["namespaces"]
    with Sandbox("def f():\n    return 1\n", limits=FAST) as box:
        assert box.walls["level"] == w.level and box.walls["no_new_privs"]
        assert box.walls["seccomp"] == w.seccomp


# ---------------------------------------------------------------------------------------------
# Lesson 14 through the app's own path (SandboxShader, its site sender and helper): the shader's
# image after a light move is the in-process image, bit for bit.
@pytest.mark.parametrize("preset", ["toon", "blinn_phong"])
def test_lesson14_after_a_light_move_equals_an_in_process_render(preset):
    import dataclasses

    from explorer.app.lessons import load_lesson
    from explorer.app.shader_run import SandboxShader, render_with_shader
    from explorer.app.state import LessonState
    from explorer.shaders import load_preset, preset_source
    from pipeline import PointLight

    st = LessonState.from_lesson(load_lesson("14-programmable-shading"))
    scene = st.scene
    sandboxed = SandboxShader(preset_source(preset)).start()
    here = load_preset(preset)
    moves = [lambda: None,
             lambda: scene.lights.__setitem__(0, dataclasses.replace(
                 scene.lights[0], direction=(-0.3, -0.8, -0.5))),
             lambda: scene.lights.append(PointLight(position=(2.0, 3.0, 4.0))),
             lambda: scene.lights.__setitem__(1, PointLight(position=(-2.0, 1.0, 3.0)))]
    try:
        for move in moves:
            move()
            got = render_with_shader(scene, st.camera, "phong", 160, st.specular, sandboxed)
            want = render_with_shader(scene, st.camera, "phong", 160, st.specular, here)
            assert np.array_equal(got.terms["shader"], want.terms["shader"])
            assert np.array_equal(got.rgb8(), want.rgb8())
    finally:
        sandboxed.close()
