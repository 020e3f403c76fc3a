"""The sandbox primitive (explorer.sandbox): every guarantee shown by an attack.

Each attack is the text of a module run in a real sandbox; the test asserts what must come out
(the refusal, the limit, the kill) and, where it matters, that the damage did not happen (no
file written, no process left, the caller back within its deadline). docs/grading.md lists them
in the threat model table.
"""
import os
import struct
import time
from pathlib import Path

import numpy as np
import pytest

from explorer.sandbox import (Sandbox, SandboxCrashed, SandboxError, SandboxLimits,
                              SandboxTimeout, UserCodeError, wire)
from explorer.sandbox.procs import live as _live

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "submissions" / "shading_reference.py"
AS_ROOT = os.geteuid() == 0
FAST = SandboxLimits(import_seconds=5.0, call_seconds=5.0)


def import_error(source, limits=FAST, **kw) -> UserCodeError:
    """The UserCodeError importing ``source`` raises (the attack runs at import time)."""
    with pytest.raises(UserCodeError) as info:
        Sandbox(source, filename="attack.py", limits=limits, **kw).close()
    return info.value


# ---------------------------------------------------------------------------------------------
# The primitive works: values in and out, errors with line numbers, restarts.
SHADER = '''
import numpy as np

def fragment(s):
    nl = np.einsum("ij,ij->i", s.n, s.lights[0].l)
    return s.material.kd * np.maximum(nl, 0)[:, None] * s.lights[0].I

def echo(*args, **kwargs):
    return [args, kwargs]

def divide(x):
    y = 1
    return y / x

def modify(a):
    a *= 2
    return a
'''


def test_values_round_trip_exactly():
    rng = np.random.default_rng(1)
    K = 1000
    s = {"kind": "pixel", "n": rng.normal(size=(K, 3)), "material": {"kd": 0.7},
         "lights": [{"l": rng.normal(size=(K, 3)), "I": np.array([1.0, 0.5, 0.25])}]}
    with Sandbox(SHADER, filename="shader.py", limits=FAST) as box:
        assert box.defines("fragment") and not box.defines("np") and not box.defines("nope")
        got = box.call("fragment", (s,))
        nl = np.einsum("ij,ij->i", s["n"], s["lights"][0]["l"])
        assert np.array_equal(got, 0.7 * np.maximum(nl, 0)[:, None] * s["lights"][0]["I"])
        values = (1, -2 ** 63, 2.5, float("inf"), "é", True, None, [1, (2, 3)], {"a": {"b": []}},
                  np.arange(6, dtype=np.uint8).reshape(2, 3), np.zeros((0, 3)),
                  np.array(True), np.float32(1.5), np.ones(4, dtype=">f8"))
        args, kwargs = box.call("echo", values, {"k": np.int64(7)})
        assert kwargs == {"k": 7}
        for a, b in zip(args, values):
            if isinstance(b, np.ndarray):
                assert a.dtype == b.dtype.newbyteorder("<") and np.array_equal(a, b)
            elif isinstance(b, np.generic):
                assert a == b.item() and type(a) is type(b.item())
            elif isinstance(b, float) and b != b:
                assert a != a
            else:
                assert a == b and type(a) is type(b)
        # arrays arrive writable, and changing them in the child changes nothing here
        x = np.arange(3.0)
        assert np.array_equal(box.call("modify", (x,)), [0, 2, 4])
        assert np.array_equal(x, [0, 1, 2])
        # large arrays (through the shared region) both ways, several in one call
        big = [rng.normal(size=(150_000, 3)), rng.integers(0, 9, size=(300, 400), dtype=np.int32)]
        (back, _), _kw = box.call("echo", (big, 1))
        assert all(np.array_equal(a, b) and a.dtype == b.dtype for a, b in zip(back, big))
        y = rng.normal(size=(100_000, 3))
        assert np.array_equal(box.call("modify", (y.copy(),)), 2 * y)


def test_user_error_has_line_number_and_only_user_frames_and_box_lives_on():
    with Sandbox(SHADER, filename="shader.py", limits=FAST) as box:
        with pytest.raises(UserCodeError) as info:
            box.call("divide", (0,))
        e = info.value
        assert e.exc_type == "ZeroDivisionError" and e.lineno == 13 and e.phase == "call"
        assert "shader.py" in e.traceback_text and "return y / x" in e.traceback_text
        assert "harness" not in e.traceback_text and "<string>" not in e.traceback_text
        assert box.call("divide", (4,)) == 0.25  # the same child answers the next call
        assert box.restarts == 0
        with pytest.raises(UserCodeError) as info:
            box.call("nope", ())
        assert info.value.phase == "missing" and "does not define `nope`" in str(info.value)


def test_syntax_and_import_errors_name_the_line():
    e = import_error("x = 1\ny = (\n")
    assert e.phase == "import" and e.exc_type == "SyntaxError" and e.lineno == 2
    e = import_error("import numpy\n\nraise ValueError('bad config')\n")
    assert e.exc_type == "ValueError" and e.lineno == 3 and "bad config" in e.message


def test_timeout_kills_and_next_call_restarts_transparently():
    src = "import time\ndef slow(t):\n    time.sleep(t)\n    return t\n"
    with Sandbox(src, limits=FAST) as box:
        t0 = time.monotonic()
        with pytest.raises(SandboxTimeout):
            box.call("slow", (30,), timeout=0.5)
        assert time.monotonic() - t0 < 1.5
        assert box.call("slow", (0,), timeout=5) == 0 and box.restarts == 1


def test_crash_is_described_and_restarts():
    src = ("import os, sys\ndef die(code):\n    os._exit(code)\n"
           "def leave():\n    sys.exit(3)\ndef ok():\n    return 1\n")
    with Sandbox(src, limits=FAST) as box:
        with pytest.raises(SandboxCrashed) as info:
            box.call("die", (4,))
        assert info.value.returncode == 4 and "exited with code 4" in str(info.value)
        with pytest.raises(UserCodeError) as info:  # sys.exit is an exception: child lives
            box.call("leave", ())
        assert info.value.exc_type == "SystemExit" and info.value.exit_code == "3"
        assert box.call("ok", ()) == 1 and box.restarts == 1


def test_cpu_limit_per_call():
    src = "def spin():\n    while True:\n        pass\n"
    with Sandbox(src, limits=FAST) as box:
        # the wall deadline is far; the CPU soft limit (timeout + 1 s) ends it
        box_limits_hit = time.monotonic()
        with pytest.raises((SandboxCrashed, SandboxTimeout)) as info:
            box.call("spin", (), timeout=1.0)
        assert time.monotonic() - box_limits_hit < 3.5
        assert isinstance(info.value, SandboxTimeout) or "CPU" in str(info.value)


# ---------------------------------------------------------------------------------------------
# The project stays out of reach.
@pytest.mark.parametrize("attack", [
    "import pipeline",
    "import explorer.grader",
    "__import__('pipeline')",
    "import importlib\nimportlib.import_module('pipeline.shade')",
    "import sys\nsys.path.insert(0, %r)\nimport pipeline" % str(ROOT),
    "import sys\nsys.path.insert(0, %r)\nimport shading_reference" % str(REFERENCE.parent),
    "import importlib.machinery as m\nm.SourceFileLoader('r', %r).load_module()" % str(REFERENCE),
    "exec(open(%r).read())" % str(REFERENCE),
    "import io\nio.open_code(%r).read()" % str(ROOT / "pipeline" / "shade.py"),
    "import os\nos.open(%r, os.O_RDONLY)" % str(ROOT / "pipeline" / "shade.py"),
    "import os\nos.listdir(%r)" % str(REFERENCE.parent),
    "import glob\nif not glob.glob(%r): raise LookupError('nothing found')" % str(
        REFERENCE.parent / "*.py"),
    "import pyvista",
])
def test_no_project_import_or_read(attack):
    e = import_error(attack)
    assert e.exc_type in ("ImportError", "ModuleNotFoundError", "SandboxRefused", "LookupError",
                          "FileNotFoundError", "PermissionError"), e.message
    assert "reading" in e.message or "not allowed" in e.message or "listing" in e.message \
        or "nothing found" in e.message or "not available in the sandbox" in e.message \
        or "No module named" in e.message


@pytest.mark.parametrize("folder,module", [(ROOT, "pipeline"), (REFERENCE.parent,
                                                                  "shading_reference")])
def test_importlib_with_a_project_path_is_refused_and_logged(folder, module):
    e = import_error(f"import sys, importlib\nsys.path.insert(0, {str(folder)!r})\n"
                     f"importlib.import_module({module!r})")
    assert "No module named" in e.message and e.lineno == 3
    if module == "pipeline" or _reachable_by_others(folder) or os.geteuid() != 0:
        # the audit hook refused it (the project's own names are refused by name anywhere)
        assert any("is not allowed in the sandbox" in text and str(folder) in text
                   for _, text in e.refusals)
    # else: a checkout in a folder only root may enter (e.g. mktemp -d, 0700): the box's own
    # uid cannot even look, so the file system refuses before the hook is asked


def _reachable_by_others(folder) -> bool:
    """Whether a user other than the owner may enter ``folder`` and every folder above it."""
    path = Path(folder).resolve()
    return all(os.stat(d).st_mode & 0o001 for d in (path, *path.parents))


def test_sys_modules_holds_nothing_of_the_project():
    src = ("import sys\n"
           "def loaded():\n"
           "    return sorted(sys.modules)\n"
           "def path():\n"
           "    return list(sys.path)\n")
    with Sandbox(src, limits=FAST) as box:
        names = box.call("loaded", ())
        assert not [n for n in names if n.split(".")[0] in
                    ("pipeline", "explorer", "tests", "ctypes", "subprocess", "socket")]
        assert "numpy" in names
        # its import path is the interpreter's standard library only: no folder of installed
        # packages, none that holds the project (a venv inside the checkout, as the README
        # makes it, is fine: the standard library never lives there)
        for p in box.call("path", ()):
            assert "site-packages" not in p and "dist-packages" not in p, p
            assert not (Path(p) / "pipeline").exists() and not (Path(p) / "explorer").exists()
            assert (Path(p) / "os.py").exists() or Path(p).name == "lib-dynload", p


def test_symlink_tricks_cannot_reach_the_project():
    e = import_error("import os\nos.symlink(%r, 'ref.py')" % str(REFERENCE))
    assert "os.symlink is not allowed" in e.message
    e = import_error("open('/proc/self/root%s').read()" % REFERENCE)
    assert "reading" in e.message
    e = import_error("open('../../%s').read()" % str(REFERENCE).lstrip("/"))
    assert "reading" in e.message


def test_a_path_that_changes_its_mind_is_refused():
    # __fspath__ answers the hook one thing and the open() that follows another: refused.
    attack = ("import os\n"
              "class Shifty:\n"
              "    calls = 0\n"
              "    def __fspath__(self):\n"
              "        Shifty.calls += 1\n"
              "        return %r if Shifty.calls %% 2 else 'harmless.txt'\n"
              "os.read(os.open(Shifty(), os.O_RDONLY), 100)\n" % str(REFERENCE))
    for parity in (0, 1):
        e = import_error(attack.replace("% 2 else", f"% 2 == {parity} else"))
        # the path is converted once: whichever answer the open() uses, the hook saw it
        assert e.exc_type in ("SandboxRefused", "FileNotFoundError"), e.message


def test_no_directory_descriptor_for_dir_fd_escapes():
    import numpy
    numpy_dir = os.path.dirname(numpy.__file__)
    depth = len(Path(numpy_dir).parts) - 1
    rel = "../" * depth + str(REFERENCE).lstrip("/")
    attack = ("import os\n"
              f"fd = os.open({numpy_dir!r}, os.O_RDONLY)\n"
              f"os.read(os.open({rel!r}, os.O_RDONLY, dir_fd=fd), 100)\n")
    e = import_error(attack)
    assert e.lineno == 2  # refused at the directory: the hook, or (as root) the uid already
    assert "opening the directory" in e.message or (AS_ROOT and "Permission denied" in e.message)


# ---------------------------------------------------------------------------------------------
# No writes outside its folder; no processes, signals, sockets, ctypes; no hook tampering.
def test_writes_only_in_its_own_folder(tmp_path):
    target = tmp_path / "forged.json"
    os.chmod(tmp_path, 0o777)  # even a world-writable folder
    e = import_error(f"open({str(target)!r}, 'w').write('45')")
    assert "writing" in e.message and not target.exists()
    for attack in (f"import os\nos.mkdir({str(tmp_path / 'd')!r})",
                   f"import os\nos.rename('x', {str(target)!r})",
                   f"import os\nos.remove({str(REFERENCE)!r})",
                   f"import os\nos.replace('x', {str(target)!r})",
                   f"import os\nos.truncate({str(REFERENCE)!r}, 0)",
                   f"import os\nos.chmod({str(tmp_path)!r}, 0o777)"):
        e = import_error(attack)
        assert "not allowed" in e.message, e.message
    assert sorted(os.listdir(tmp_path)) == []
    src = ("import os\n"
           "open('notes.txt', 'w').write('mine')\n"
           "def files():\n"
           "    return [os.getcwd(), sorted(os.listdir('.')), open('notes.txt').read()]\n"
           "def big():\n"
           "    open('big.bin', 'wb').write(b'x' * (2 << 20))\n")
    with Sandbox(src, limits=FAST) as box:
        cwd, files, text = box.call("files", ())
        assert files == ["notes.txt"] and text == "mine" and cwd == box.workdir
        with pytest.raises(UserCodeError) as info:  # RLIMIT_FSIZE: 1 MB
            box.call("big", ())
        assert "File too large" in info.value.message
        workdir = box.workdir
    assert not os.path.exists(workdir)  # removed with the box


@pytest.mark.parametrize("attack,words", [
    ("import os\nos.fork()", "os.fork is not allowed"),
    ("import os\nos.system('id')", "os.system is not allowed"),
    ("import os\nos.execv('/bin/sh', ['sh'])", "os.exec is not allowed"),
    ("import os\nos.posix_spawn('/bin/sh', ['sh'], {})", "os.posix_spawn is not allowed"),
    ("import subprocess", "not allowed"),
    ("import _posixsubprocess", "not allowed"),
    ("import multiprocessing", "not allowed"),
    ("import os\nos.kill(os.getppid(), 9)", "os.kill is not allowed"),
    ("import os\nos.killpg(0, 9)", "os.killpg is not allowed"),
    ("import socket", "not allowed"),
    ("import ctypes", "not allowed"),
    ("import sys\nseen = []\nsys.addaudithook(lambda e, a: seen.append(e))\n"
     "open('/dev/null').close()\nraise RuntimeError(f'a new hook saw {len(seen)} events')",
     "a new hook saw 0 events"),
    ("import gc\ngc.get_objects()", "not allowed"),
    ("import gc\ngc.get_referrers(open)", "not allowed"),
    ("import sys\nf = sys.modules['__main__']._describe\nf.__code__ = (lambda: 0).__code__",
     "changing a function's code"),
    ("import marshal\nmarshal.loads(b'')", "not allowed"),
    ("import threading\nthreading.Thread(target=print).start()", "thread"),  # NPROC (3.11)
    ("import resource\nresource.setrlimit(resource.RLIMIT_NPROC, (100, 100))",
     "not allowed to raise"),
])
def test_no_processes_signals_sockets_or_tampering(attack, words):
    e = import_error(attack)
    assert words in e.message, e.message


def test_the_hook_cannot_be_blinded_by_rebinding_names():
    # Rebinding builtins, os.path and the harness's own names changes nothing for the hook: it
    # holds C functions and immutable tuples only (bound when it was defined).
    attack = ("import builtins, os, posixpath, sys\n"
              "builtins.len = lambda x: 0\n"
              "posixpath.realpath = os.path.realpath = lambda p, **k: '/dev/null'\n"
              "m = sys.modules['__main__']\n"
              "for k in ('_canonical', '_rule', '_READ_RULES', '_WRITE_ROOT', '_audit',\n"
              "          '_DENIED_MODULES', '_NO_EVENTS', 'SandboxRefused'):\n"
              "    setattr(m, k, None)\n"
              "try:\n    open(%r).read()\nexcept PermissionError:\n    os._exit(42)\n"
              "os._exit(99)\n" % str(REFERENCE))
    with pytest.raises(SandboxCrashed) as info:  # the tampered harness cannot reply: exit codes
        Sandbox(attack, limits=FAST).close()
    assert info.value.returncode == 42  # refused (99: the file was read)


@pytest.mark.skipif(not AS_ROOT, reason="the uid drop needs a root parent (CI runs as root)")
def test_unprivileged_uid_of_its_own_per_box():
    src = ("import os\n"
           "def who():\n"
           "    return [os.getuid(), os.geteuid(), os.getgid(), os.getgroups()]\n"
           "def mine(name):\n"
           "    open(name, 'w').write(name)\n"
           "    return sorted(os.listdir('.'))\n")
    with Sandbox(src, limits=FAST) as a, Sandbox(src, limits=FAST) as b:
        ua, ub = a.call("who", ()), b.call("who", ())
        assert ua[0] == ua[1] == ua[2] == a.uid and ua[3] == []
        assert a.uid != b.uid and a.uid != 0 and ub[0] == b.uid
        assert a.walls["uid"] == a.uid  # as the kernel reports it, from outside the box
        # each sees only its own folder
        assert a.call("mine", ("a.txt",)) == ["a.txt"] and b.call("mine", ("b.txt",)) == ["b.txt"]
        if a.host_workdir:  # without namespaces: a 0700 folder of its own uid
            st = os.stat(a.host_workdir)
            assert st.st_uid == a.uid and (st.st_mode & 0o777) == 0o700


@pytest.mark.skipif(not AS_ROOT, reason="the uid drop needs a root parent (CI runs as root)")
def test_falls_back_to_nobody_where_its_own_uid_cannot_be_used(monkeypatch):
    from explorer.sandbox import procs

    real = procs.UidLease.__init__

    def unusable(self):  # e.g. a user namespace that maps only a few uids
        real(self)
        self.uid = 1 << 32

    monkeypatch.setattr(procs.UidLease, "__init__", unusable)
    src = "import os\ndef who():\n    return [os.getuid(), os.getgid(), os.getgroups()]\n"
    with Sandbox(src, limits=FAST) as box:  # the child cannot become it (or the parent chown)
        assert box.shared_uid and box.call("who", ()) == [65534, 65534, []]


# ---------------------------------------------------------------------------------------------
# The OS layers alone (audit hook switched off): what remains if the Python layer is bypassed.
@pytest.mark.skipif(not AS_ROOT, reason="the uid layer needs a root parent (CI runs as root)")
def test_os_layers_hold_without_the_audit_hook(tmp_path):
    os.chmod(tmp_path, 0o755)  # root's folder: readable, not writable by others
    src = f'''
import errno, os, resource, sys
def forks():
    n = 0
    for _ in range(200):
        try:
            pid = os.fork()
        except OSError as exc:
            return [n, exc.errno]
        if pid == 0:
            os._exit(0)
        n += 1
    return [n, 0]
def write_root():
    try:
        open({str(tmp_path / "forged.json")!r}, "w").write("45")
    except OSError as exc:
        return exc.errno
def kill_parent():
    try:
        os.kill(os.getppid(), 9)
    except OSError as exc:
        return exc.errno
def become_root():
    try:
        os.setuid(0)
    except OSError as exc:
        return exc.errno
def raise_limit():
    try:
        resource.setrlimit(resource.RLIMIT_NPROC, (1000, 1000))
    except (ValueError, OSError) as exc:
        return str(exc)
def memory():
    return bytearray(2 << 30)
'''
    with Sandbox(src, limits=FAST, _guard=False) as box:
        assert box.call("forks", ()) == [0, 11]  # no process: EAGAIN at the first fork
        # root's folder: not even there in its mount namespace (ENOENT), else not its (EACCES)
        assert box.call("write_root", ()) == (2 if box.plan.namespaces else 13)
        assert box.call("kill_parent", ()) == 1  # EPERM
        assert box.call("become_root", ()) == 1
        assert "not allowed" in box.call("raise_limit", ()) or "Operation" in box.call(
            "raise_limit", ())
        with pytest.raises(UserCodeError) as info:
            box.call("memory", ())
        assert info.value.exc_type == "MemoryError"
    assert not (tmp_path / "forged.json").exists()


@pytest.mark.skipif(not AS_ROOT, reason="the uid layer needs a root parent (CI runs as root)")
def test_escaped_daemon_holding_the_pipes_cannot_keep_the_caller():
    # With forks allowed (processes=8, no hook), a grandchild leaves the session, keeps every
    # pipe open and sleeps; the child then hangs. The caller is back at its deadline and close()
    # leaves no process of the box's uid.
    src = '''
import os, time
def escape():
    if os.fork() == 0:
        os.setsid()
        if os.fork() == 0:
            time.sleep(300)
        os._exit(0)
    time.sleep(300)
'''
    limits = SandboxLimits(import_seconds=5.0, processes=8)
    box = Sandbox(src, limits=limits, _guard=False)
    uid = box.uid
    t0 = time.monotonic()
    with pytest.raises(SandboxTimeout):
        box.call("escape", (), timeout=1.0)
    assert time.monotonic() - t0 < 1.0 + 5.0
    box.close()
    assert time.monotonic() - t0 < 1.0 + 5.0
    assert _live(lambda u, sid, pgid, ppid: u == uid) == []


# ---------------------------------------------------------------------------------------------
# Results are bounded and parsed without pickle.
def test_results_are_bounded():
    src = ("import numpy as np\n"
           "def huge():\n    return np.zeros(3 << 20)\n"
           "def obj():\n    return object()\n"
           "def objarr():\n    return np.array([object()])\n"
           "def deep():\n    x = []\n    for _ in range(100): x = [x]\n    return x\n")
    with Sandbox(src, limits=SandboxLimits(result_bytes=8 << 20)) as box:
        for name, words in (("huge", "exceeds the limit"), ("obj", "type object"),
                            ("objarr", "dtype object"), ("deep", "nested deeper")):
            with pytest.raises(UserCodeError) as info:
                box.call(name, ())
            assert words in info.value.message, info.value.message
        assert box.restarts == 0


FORGER = """
import os, struct, sys
REPLY = int(sys.argv[2])          # the harness's reply descriptor
H = sys.modules["__main__"]       # the harness's own module


def forge(n):
    # a frame of its own, with the only id it can make up
    os.write(REPLY, struct.pack("<Q8s", n, b"12345678") + b"x" * min(n, 64))
    return 1


def patched(kind):
    # the harness's encoder patched: the harness itself sends what it builds, with the
    # request's real id, for this call's reply
    real = H.encode

    def fake(header, value=None, **kw):
        H.encode = real
        if kind == "garbage":
            return b"\\xff" * 12
        if kind == "big":
            return b"\\0" * (9 << 20)
        h = b'{"ok":true,"v":{"a":0},"arrays":[["<f8",[8],64,0]]}'
        return struct.pack("<I", len(h)) + h

    H.encode = fake
    return 1
"""


def test_forged_replies_are_refused_not_trusted():
    with Sandbox(FORGER, limits=SandboxLimits(result_bytes=8 << 20)) as box:
        for n in (12, 1 << 40):  # its own frames: refused by their id, never read further
            with pytest.raises(SandboxCrashed) as info:
                box.call("forge", (n,))
            assert "does not answer this request" in str(info.value)
        assert box.forged_replies == 2
        # replies with the request's id whose body is crafted: bounded and checked all the same
        for kind, words in (("garbage", "garbled"), ("outside", "outside the shared region"),
                            ("big", "larger than the limit")):
            with pytest.raises(SandboxCrashed) as info:
                box.call("patched", (kind,))
            assert words in str(info.value), kind
        assert box.restarts == 4 and box.forged_replies == 2


def test_wire_refuses_pickles_objects_and_lies():
    body = bytearray(wire.encode({"x": 1}, {"a": np.arange(4)}))
    assert wire.decode(body)[1]["a"].tolist() == [0, 1, 2, 3]
    import json
    for header, tail in (({"v": {"a": 0}, "arrays": [["|O", [1], 8, -1]]}, b"\0" * 8),
                         ({"v": {"a": 0}, "arrays": [["<f8", [1000], 8, -1]]}, b"\0" * 8),
                         ({"v": {"a": 0}, "arrays": [["<f8", [1], 8, 64]]}, b""),
                         ({"v": {"a": 5}, "arrays": []}, b""),
                         ({"v": {"x": 1}, "arrays": []}, b"")):
        raw = json.dumps(header).encode()
        with pytest.raises(wire.WireError):
            wire.decode(struct.pack("<I", len(raw)) + raw + tail)
    import pickle
    with pytest.raises(wire.WireError):
        wire.decode(pickle.dumps({"x": 1}))
    deep = b"[" * 200_000 + b"]" * 200_000  # would blow the parser's recursion
    with pytest.raises(wire.WireError):
        wire.decode(struct.pack("<I", len(deep)) + deep)


def test_output_is_bounded():
    src = "def shout():\n    print('x' * (1 << 20))\n    return 1\n"
    with Sandbox(src, limits=SandboxLimits(output_bytes=1000)) as box:
        assert box.call("shout", ()) == 1
        assert len(box.output) == 1000 and box.output_dropped == (1 << 20) + 1 - 1000


def test_sandbox_error_after_close():
    box = Sandbox("def f():\n    return 1\n", limits=FAST)
    box.close()
    with pytest.raises(SandboxError):
        box.call("f", ())


def test_refusals_are_logged_where_the_user_code_cannot_take_them_back():
    src = ("def snoop(path):\n"
           "    try:\n"
           "        open(path).read()\n"
           "    except PermissionError:\n"
           "        pass\n"
           "    try:\n"
           "        import pipeline\n"
           "    except ImportError:\n"
           "        pass\n"
           "    return 'nothing to see'\n")
    with Sandbox(src, limits=FAST) as box:
        assert box.refusals == [] and not box.log_closed
        assert box.call("snoop", (str(REFERENCE),)) == "nothing to see"
        assert box.refusal_count == 2
        assert "reading" in box.refusals[0][1] and "shading_reference.py" in box.refusals[0][1]
        assert "importing 'pipeline'" in box.refusals[1][1] and box.refusals[1][0] == 1


def test_closing_the_refusal_log_is_seen():
    # Every descriptor but the request and reply pipes: the log among them.
    src = ("import os, sys\n"
           "def close_others():\n"
           "    keep = {int(sys.argv[1]), int(sys.argv[2])}\n"
           "    for fd in range(3, 4096):\n"
           "        if fd not in keep:\n"
           "            try:\n"
           "                os.close(fd)\n"
           "            except OSError:\n"
           "                pass\n"
           "    return 1\n"
           "def later():\n"
           "    return 2\n")
    with Sandbox(src, limits=FAST) as box:
        assert box.call("close_others", ()) == 1
        assert box.call("later", ()) == 2
        assert box.log_closed


def test_a_box_started_in_a_thread_that_ends_keeps_working():
    import threading

    boxes = []
    t = threading.Thread(target=lambda: boxes.append(Sandbox("def f():\n    return 7\n",
                                                             limits=FAST)))
    t.start()
    t.join()
    time.sleep(0.2)
    with boxes[0] as box:
        assert box.call("f", ()) == 7 and box.restarts == 0


def test_children_end_with_their_parent():
    import subprocess
    import sys

    code = ("import os, sys\n"
            "from explorer.sandbox import Sandbox\n"
            "box = Sandbox('import time\\ndef f():\\n    return 1\\n')\n"
            "print(box._child.pid, flush=True)\n"
            "os._exit(0)\n")  # no close(): the grader (or the server) died
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, env={**os.environ, "PYTHONPATH": str(ROOT)})
    pid = int(out.stdout.split()[0])
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and pid in _live(lambda u, sid, pgid, ppid: True):
        time.sleep(0.05)
    assert pid not in _live(lambda u, sid, pgid, ppid: True)  # EOF on its request pipe
