"""The sandboxed child's program: the only code that runs next to untrusted user code.

Never imported by the parent: ``box.py`` sends its SOURCE (after wire.py's) to
``python -I -S -B -c``, so the child has no project directory on ``sys.path``, no site-packages
(no ``.pth`` files, no editable installs), and imports only the standard library and NumPy.

Order of events (each step before any user code runs):

1. read the job (JSON) from the request pipe: the user's source, its file name, the folder the
   child may write in, the uid/gid to become, the limits, the paths it may read;
2. import NumPy and the standard-library modules a shader or homework may use (after step 4 the
   Python installation may not be readable any more);
3. resource limits, hard = soft so they cannot be raised again: RLIMIT_AS (memory), RLIMIT_CPU
   (per call; hard = the child's lifetime), RLIMIT_FSIZE, RLIMIT_NOFILE, RLIMIT_NPROC = 1 (no
   fork, no thread), RLIMIT_CORE = 0;
4. when started as root: drop every group and become the box's own unprivileged uid/gid; then
   no_new_privs and a parent-death signal (the child dies with its parent);
5. an audit hook (PEP 578) that refuses: imports of the project and of process-, socket- and
   ctypes-modules; opening, listing or changing files outside the allowed roots (writes only in
   the box's folder); creating processes, signalling, sockets, ctypes, new audit hooks, crafting
   code objects, walking the garbage collector, patching functions' code;
6. compile and run the user's module, then answer calls until the pipe closes.

Every reply is one wire message; user output (print) goes to fd 1/2, a separate pipe.
"""
import os
import sys

_REQ_FD, _RESP_FD = int(sys.argv[1]), int(sys.argv[2])


def _read_exact(n):
    chunks, got = [], 0
    while got < n:
        chunk = os.read(_REQ_FD, min(n - got, 1 << 20))
        if not chunk:
            os._exit(0)  # the parent closed the pipe: we are done
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


_SHM = None  # (request region, reply region): (memoryview, start, end) of the shared map


def _read_message(make_dict=dict):
    import struct as _struct
    (n,) = _struct.unpack("<Q", _read_exact(8))
    body = bytearray(n)
    view = memoryview(body)
    got = 0
    while got < n:
        k = os.readv(_REQ_FD, [view[got:got + (1 << 22)]])
        if k <= 0:
            os._exit(0)
        got += k
    return decode(body, make_dict, shm=_SHM[0] if _SHM else None, copy_shared=False)


def _send(data):
    view = memoryview(data)
    while view:
        k = os.write(_RESP_FD, view[:1 << 22])
        view = view[k:]


_job, _ = _read_message()
_cfg = _job["config"]
_SHM_FD, _SHM_SIZE = _cfg.get("shm_fd"), int(_cfg.get("shm_size") or 0)

# 2. Everything the child will ever import, while the installation is still readable.
sys.path[:] = list(_cfg["import_paths"])
import numpy  # noqa: E402,F401 — first of the preloaded modules

for _name in _cfg["preload"]:
    try:
        __import__(_name)
    except Exception:  # noqa: BLE001 — a missing optional module is simply not offered
        pass
sys.path[:] = list(_cfg["stdlib_paths"])
import linecache  # noqa: E402
import mmap  # noqa: E402
import resource  # noqa: E402
import signal  # noqa: E402
import traceback  # noqa: E402
import types  # noqa: E402


class Namespace(types.SimpleNamespace):
    """A dict from the parent: ``s.lights[0].l`` and ``s["lights"]`` both work."""

    def __getitem__(self, key):
        return getattr(self, key)

    def __contains__(self, key):
        return hasattr(self, key)

    def keys(self):
        return vars(self).keys()


def _namespace(pairs):
    ns = Namespace()
    for k, v in pairs:
        setattr(ns, k, v)
    return ns


# The shared region for large arrays (mapped now: the hook refuses new maps later).
if _SHM_FD is not None and _SHM_SIZE:
    _map = memoryview(mmap.mmap(_SHM_FD, _SHM_SIZE))
    os.close(_SHM_FD)
    _half = _SHM_SIZE // 2
    _SHM = ((_map, 0, _half), (_map, _half, _SHM_SIZE))

# 3. Limits. Hard limits equal soft ones (they can only be lowered again), except the CPU limit,
# whose soft value is moved before every call (hard = the whole life of the child).
_limits = _cfg["limits"]


def _set(kind, soft, hard=None):
    hard = soft if hard is None else hard
    try:
        resource.setrlimit(kind, (soft, hard))
    except (ValueError, OSError):
        cur_soft, cur_hard = resource.getrlimit(kind)
        if cur_hard != resource.RLIM_INFINITY:
            soft, hard = min(soft, cur_hard), min(hard, cur_hard)
        resource.setrlimit(kind, (soft, hard))


_CPU_LIFETIME = int(_limits["cpu_lifetime_seconds"])
_set(resource.RLIMIT_CORE, 0)
_set(resource.RLIMIT_FSIZE, int(_limits["file_bytes"]))
_set(resource.RLIMIT_NOFILE, int(_limits["open_files"]))
_set(resource.RLIMIT_CPU, _CPU_LIFETIME, _CPU_LIFETIME)
_set(resource.RLIMIT_AS, int(_limits["memory_bytes"]))

# 4. Become nobody in particular.
_uid, _gid = _cfg.get("uid"), _cfg.get("gid")
if _uid is not None:
    try:
        os.setgroups([])
        os.setresgid(_gid, _gid, _gid)
        os.setresuid(_uid, _uid, _uid)
    except (OSError, OverflowError, ValueError):
        os._exit(72)  # this uid cannot be used here (a user namespace?): the parent decides
    if os.getuid() != _uid or os.geteuid() != _uid or os.getgroups() not in ([], [_gid]):
        os._exit(70)
    try:
        os.setuid(0)
    except PermissionError:
        pass
    else:
        os._exit(71)  # could become root again: refuse to run anything
_set(resource.RLIMIT_NPROC, int(_limits["processes"]))
try:
    import ctypes as _ctypes
    _libc = _ctypes.CDLL(None, use_errno=True)
    _libc.prctl(38, 1, 0, 0, 0)   # PR_SET_NO_NEW_PRIVS: no setuid binary can give rights back
    if _cfg.get("death_signal"):  # the parent's main thread started it (see box.py)
        _libc.prctl(1, 9, 0, 0, 0)  # PR_SET_PDEATHSIG = SIGKILL (after the uid change)
    _libc.prctl(4, 0, 0, 0, 0)    # PR_SET_DUMPABLE = 0: no ptrace, /proc/<pid> private
    del _ctypes, _libc
except Exception:  # noqa: BLE001 — not Linux: the other layers stay
    pass
if os.getppid() != _cfg["parent_pid"]:
    os._exit(0)  # the parent died before the death signal was armed
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a too-big write raises OSError (EFBIG) instead
os.chdir(_cfg["workdir"])
os.umask(0o077)
os.environ.clear()
os.environ.update({"HOME": _cfg["workdir"], "TMPDIR": _cfg["workdir"], "LANG": "C.UTF-8"})


# 5. The audit hook. It uses no global name at run time (everything it needs is bound as a
# default argument to C functions and immutable tuples), so user code cannot re-bind a module
# attribute to blind it; builtin types and C functions cannot be patched.
def _canonical(path, _getcwd=os.getcwd, _lstat=os.lstat, _readlink=os.readlink,
               _str=str, _bytes=bytes, _type=type):
    """The absolute path with every symlink resolved (C calls only), or None. Only an exact
    str or bytes is accepted: a subclass or a PathLike object could answer differently here
    than to the open() that follows (its __fspath__ is called again), so it is refused."""
    try:
        if _type(path) is _bytes:
            path = path.decode("utf-8", "surrogateescape")
        if _type(path) is not _str:
            return None
        if not path.startswith("/"):
            path = _getcwd() + "/" + path
        parts = [p for p in path.split("/") if p]
        done = []
        hops = 0
        while parts:
            part = parts.pop(0)
            if part == ".":
                continue
            if part == "..":
                if done:
                    done.pop()
                continue
            candidate = "/" + "/".join(done + [part])
            try:
                st = _lstat(candidate)
            except OSError:
                done.append(part)  # does not exist (yet): keep the name
                continue
            if (st.st_mode & 0o170000) == 0o120000:
                hops += 1
                if hops > 40:
                    return None
                target = _readlink(candidate)
                if target.startswith("/"):
                    done = []
                parts = [p for p in target.split("/") if p] + parts
                continue
            done.append(part)
        return "/" + "/".join(done)
    except Exception:  # noqa: BLE001
        return None


def _rule(path, rules, _len=len):
    """True if ``path`` is readable: the longest matching root of ``rules`` decides."""
    best, allow = -1, False
    for root, ok in rules:
        if path == root or path.startswith(root if root.endswith("/") else root + "/"):
            if _len(root) > best:
                best, allow = _len(root), ok
    return allow


_READ_RULES = tuple((str(r), bool(ok)) for r, ok in _cfg["read_rules"])
_WRITE_ROOT = os.path.realpath(_cfg["workdir"])
_DENIED_MODULES = frozenset(_cfg["denied_modules"])
_ALLOWED_DEVICES = frozenset(("/dev/null", "/dev/zero", "/dev/urandom", "/dev/random"))
_NO_EVENTS = frozenset((
    "os.system", "os.exec", "os.posix_spawn", "os.spawn", "os.fork", "os.forkpty",
    "subprocess.Popen", "pty.spawn", "os.kill", "os.killpg", "signal.pthread_kill",
    "os.setuid", "os.setgid", "os.setresuid", "os.setresgid", "os.setgroups",
    "socket.__new__", "socket.bind", "socket.connect", "socket.getaddrinfo",
    "socket.gethostbyname", "socket.sendto", "socket.sendmsg", "sys.addaudithook",
    "gc.get_objects", "gc.get_referrers", "gc.get_referents", "code.__new__",
    "marshal.loads", "marshal.load", "function.__new__", "sys.setprofile", "sys.settrace",
    "sys._current_frames", "sys.remote_exec", "os.link", "os.symlink", "os.chown",
    "os.lchown", "os.chflags", "os.lchflags", "os.mknod", "os.mkfifo", "cpython.run_command",
    "cpython.run_file", "cpython.run_module", "cpython.run_interactivehook",
    "cpython.run_startup", "webbrowser.open", "winreg.OpenKey", "_winapi.CreateProcess",
    "resource.prlimit", "os.startfile", "mmap.__new__", "_thread.start_new_thread",
))
#: event -> (positions of path arguments, positions of dir_fd arguments)
_WRITE_EVENTS = types.MappingProxyType({
    "os.remove": ((0,), (1,)), "os.rmdir": ((0,), (1,)), "os.mkdir": ((0,), (2,)),
    "os.chmod": ((0,), (2,)), "os.truncate": ((0,), ()), "os.utime": ((0,), (3,)),
    "os.rename": ((0, 1), (2, 3)), "shutil.rmtree": ((0,), (1,)), "shutil.move": ((0, 1), ()),
    "shutil.copyfile": ((0, 1), ()), "shutil.copytree": ((0, 1), ()),
    "shutil.make_archive": ((0, 2), ()), "shutil.unpack_archive": ((0, 1), ()),
    "os.chdir": ((0,), ()),
})
_READ_EVENTS = frozenset(("os.listdir", "os.scandir", "glob.glob", "glob.glob/2",
                          "os.listxattr", "os.getxattr"))


class SandboxRefused(PermissionError):
    """An operation the sandbox does not allow."""


_LOG_FD = _cfg.get("log_fd")


def _refusal(message, _cls=SandboxRefused, _write=os.write, _fd=_LOG_FD, _encode=str.encode,
             _oserror=OSError):
    """The exception to raise; first, one line on the refusal log (the parent reads it: an
    integrity signal the user code cannot take back — it can only close the log, which the
    parent sees too)."""
    if _fd is not None:
        try:
            _write(_fd, _encode(message[:300], "utf-8", "replace") + b"\n")
        except _oserror:
            pass
    return _cls(message)


def _audit(event, args, _canonical=_canonical, _rule=_rule, _rules=_READ_RULES,
           _write_root=_WRITE_ROOT, _denied=_DENIED_MODULES, _devices=_ALLOWED_DEVICES,
           _no=_NO_EVENTS, _writes=_WRITE_EVENTS, _reads=_READ_EVENTS,
           _refuse=_refusal, _notfound=ModuleNotFoundError,
           _offered=", ".join(sorted(m for m in _cfg["preload"] if "." not in m
                                     and m != "numpy")), _type=type, _int=int, _str=str, _len=len,
           _function=types.FunctionType, _bytes=bytes, _stat=os.stat, _oserror=OSError,
           _counter=[0], _O_WRITE=(os.O_WRONLY | os.O_RDWR
                                                                  | os.O_CREAT | os.O_TRUNC
                                                                  | os.O_APPEND)):
    if event == "open":
        path, mode, flags = args
        if _type(path) is _int:
            return  # an already open descriptor
        where = _canonical(path)
        writing = (mode is not None and ("w" in mode or "a" in mode or "x" in mode
                                         or "+" in mode)) or (
            mode is None and _type(flags) is _int and (flags & _O_WRITE))
        if where is None:
            if _type(path) is not _str and _type(path) is not _bytes:
                raise _refuse(f"the sandbox accepts file names as str only (not "
                              f"{_type(path).__name__}: use str(path))")
            raise _refuse(f"the sandbox cannot resolve the path {path[:200]!r}")
        if where != _write_root and not where.startswith(_write_root + "/"):
            try:
                is_dir = (_stat(where).st_mode & 0o170000) == 0o040000
            except _oserror:
                is_dir = False
            if is_dir:  # a directory descriptor would let dir_fd= paths escape the check
                raise _refuse(f"opening the directory {where[:200]!r} is not allowed in the "
                              f"sandbox")
        if writing:
            if where == _write_root or where.startswith(_write_root + "/"):
                _counter[0] += 1
                if _counter[0] > 256:
                    raise _refuse("the sandbox allows at most 256 file writes")
                return
            raise _refuse(f"writing {where[:200]!r} is not allowed in the sandbox (only in "
                          f"its own folder, the current directory)")
        if (where in _devices or where == _write_root or where.startswith(_write_root + "/")
                or _rule(where, _rules)):
            return
        raise _refuse(f"reading {where[:200]!r} is not allowed in the sandbox")
    if event == "import":
        # Everything the child offers was imported before the hook: a NEW import is either
        # forbidden (logged) or simply not offered (not logged: an honest `import scipy`).
        top = _str(args[0]).split(".")[0]
        if top in _denied:
            raise _refuse(f"importing {args[0]!r} is not allowed in the sandbox (only "
                          f"NumPy and the standard library are)", ImportError)
        raise _notfound(f"module {_str(args[0])[:100]!r} is not available in the sandbox "
                        f"(it offers NumPy and the standard modules {_offered})")
    if event in _no or event.startswith("ctypes.") or event.startswith("_posixsubprocess"):
        raise _refuse(f"{event} is not allowed in the sandbox")
    if event == "object.__setattr__":
        if _type(args[0]) is _function and args[1] in ("__code__", "__defaults__",
                                                        "__kwdefaults__", "__globals__"):
            raise _refuse("changing a function's code is not allowed in the sandbox")
        return
    if event in _writes:
        paths, dirfds = _writes[event]
        for i in dirfds:
            if i < _len(args) and args[i] is not None:
                raise _refuse(f"{event} with dir_fd is not allowed in the sandbox")
        for i in paths:
            if i >= _len(args) or args[i] is None:
                continue
            if _type(args[i]) is _int and event == "os.truncate":
                continue  # an open descriptor (opened for writing through this hook)
            where = _canonical(args[i])
            if where is None or not (where == _write_root
                                     or where.startswith(_write_root + "/")):
                raise _refuse(f"{event} outside the sandbox's own folder is not allowed")
        return
    if event in _reads:
        p = args[0] if args else None
        if p is None or _type(p) is _int:
            return
        where = _canonical(p)
        if where is None or not (where == _write_root or where.startswith(_write_root + "/")
                                 or _rule(where, _rules)):
            raise _refuse(f"listing {(where or _type(p).__name__)[:200]!r} is not allowed in "
                          f"the sandbox")


# 6. The user's module.
_source, _filename = _job["source"], _job["filename"]
_modname = _job["module"]
linecache.cache[_filename] = (len(_source), None, _source.splitlines(True), _filename)


def _user_frames(tb):
    return [f for f in traceback.extract_tb(tb) if f.filename == _filename]


def _describe(exc):
    """{"type", "message", "lineno", "traceback"} of an exception raised by user code."""
    try:
        text = str(exc)
    except BaseException:  # noqa: BLE001 — a __str__ that raises
        text = "<the exception's message could not be printed>"
    kind = type(exc).__name__
    if isinstance(exc, SyntaxError) and exc.filename == _filename:
        lineno = exc.lineno
        tb_text = "".join(traceback.format_exception_only(type(exc), exc))
    else:
        frames = _user_frames(exc.__traceback__)
        lineno = frames[-1].lineno if frames else None
        tb_text = "".join(traceback.format_list(frames[-8:])) if frames else ""
    return {"type": kind[:200], "message": f"{kind}: {text}"[:4000] if text else kind[:200],
            "lineno": lineno, "traceback": tb_text[-6000:],
            "exit_code": str(exc.code)[:200] if isinstance(exc, SystemExit) else None,
            "base": [c.__name__ for c in type(exc).__mro__][:12]}


def _reply_error(info, what, token):
    _send(encode({"ok": False, "what": what, "error": info, "id": token}))


def _flush():
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except BaseException:  # noqa: BLE001 — the user may have replaced or closed them
            pass


_max_reply = int(_limits["result_bytes"])
for _name in [m for m in sys.modules if m.split(".")[0] in _DENIED_MODULES]:
    del sys.modules[_name]  # loaded by NumPy or above; user code cannot import them again
if _cfg.get("guard", True):  # False only in the tests of the OS layers underneath
    sys.addaudithook(_audit)
# The hook stays installed; nothing of it stays reachable from the harness's namespace.
_token = _job.get("id")
del _audit, _canonical, _rule, _refusal, _job, _READ_RULES, _DENIED_MODULES, _NO_EVENTS, _WRITE_EVENTS
module = types.ModuleType(_modname)
module.__file__ = _filename
module.__builtins__ = __builtins__
sys.modules[_modname] = module
try:
    exec(compile(_source, _filename, "exec", dont_inherit=True), module.__dict__)
except BaseException as _exc:  # noqa: BLE001 — whatever the import does is the user's
    _flush()
    _reply_error(_describe(_exc), "import", _token)
    os._exit(0)
_defines = sorted(k for k, v in list(vars(module).items())
                  if type(k) is str and not k.startswith("__") and callable(v))[:2000]
_flush()
_send(encode({"ok": True, "what": "import", "id": _token}, [k[:200] for k in _defines]))


def _serve():
    getrusage, setrlimit, RUSAGE_SELF = resource.getrusage, resource.setrlimit, resource.RUSAGE_SELF
    while True:
        request, value = _read_message(_namespace)
        name, token = request.get("call"), request.get("id")
        cpu = float(request.get("cpu_seconds") or 0)
        fn = getattr(module, name, None) if type(name) is str else None
        if not callable(fn):
            _reply_error({"type": "NameError", "message": f"your code does not define "
                          f"`{name}`", "lineno": None, "traceback": "", "exit_code": None,
                          "base": ["NameError"]}, "missing", token)
            continue
        args, kwargs = value if value is not None else ((), {})
        if cpu > 0:
            use = getrusage(RUSAGE_SELF)
            soft = min(int(use.ru_utime + use.ru_stime + cpu) + 1, _CPU_LIFETIME)
            try:
                setrlimit(resource.RLIMIT_CPU, (soft, _CPU_LIFETIME))
            except (ValueError, OSError):
                pass
        try:
            result = fn(*args, **(vars(kwargs) if isinstance(kwargs, Namespace) else {}))
            data = encode({"ok": True, "what": "call", "id": token}, result,
                          max_bytes=_max_reply,
                          namespace_types=(Namespace, types.SimpleNamespace),
                          shm=_SHM[1] if _SHM else None)
        except BaseException as exc:  # noqa: BLE001 — sys.exit() too: costs this call only
            if isinstance(exc, WireError):
                info = {"type": "WireError", "message": f"the value returned by `{name}` "
                        f"cannot be sent back: {exc}", "lineno": None, "traceback": "",
                        "exit_code": None, "base": ["WireError"]}
            else:
                info = _describe(exc)
            _flush()
            _reply_error(info, "call", token)
            continue
        _flush()
        _send(data)


_serve()
