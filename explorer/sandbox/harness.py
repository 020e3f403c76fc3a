"""The sandboxed child's program: the only code that runs next to untrusted user code.

Never imported by the parent: ``child.py`` sends its SOURCE (after wire.py's and paths.py's) to
``python -I -S -B -c``, so the child has no project directory on ``sys.path``, no site-packages
(no ``.pth`` files, no editable installs), and imports only the standard library and NumPy.
Where bubblewrap runs it (``walls.py``) it starts already inside its namespaces, with the
system-call filter loaded; the steps below are the same either way.

Order of events (each step before any user code runs):

1. read the job (JSON) from the request pipe: the folder the child may write in, the uid/gid to
   become, the limits, the paths it may read, the modules to preload;
2. import NumPy and the standard-library modules a shader or homework may use (after step 4 the
   Python installation may not be readable any more);
3. resource limits, hard = soft so they cannot be raised again: RLIMIT_AS (memory), RLIMIT_CPU
   (per call; hard = the child's lifetime), RLIMIT_FSIZE, RLIMIT_NOFILE, RLIMIT_NPROC = 1 (no
   fork, no thread), RLIMIT_CORE = 0;
4. when started as root: drop every group and become the box's own unprivileged uid/gid; then
   no_new_privs, not dumpable, a parent-death signal where bubblewrap does not give one, and the
   system-call filter where bubblewrap did not load it;
5. an audit hook (PEP 578) that refuses: imports of the project and of process-, socket- and
   ctypes-modules; opening, listing or changing files outside the allowed roots (writes only in
   the box's folder); creating processes, signalling, sockets, ctypes, new audit hooks, crafting
   code objects, walking the garbage collector, patching functions' code, loading modules
   through ``_imp``, and reaching any stack frame (``sys._getframe``, ``tb_frame``,
   ``gi_frame``, ...: the frames of this harness hold the request ids);
6. report "ready" (the parent now knows that any failure is the user code's), then serve the
   parent's requests: first the import of the user's module, then calls, until the pipe closes.

Every reply is one wire message; user output (print) goes to fd 1/2, a separate pipe. A request's
id is read from the message head into a local of ``_serve`` and written back into the reply's
head by C functions bound before any user code ran: no object the user's code can reach holds
it, so a frame the user code writes itself cannot pass for a reply. Exit codes before "ready":
72 the box's uid cannot be used here, 70/71 the privileges could not be dropped, 73 any other
failure of the set-up; after it: 75 the refusal log was closed or replaced (tampering).
"""
import os
import sys

_REQ_FD, _RESP_FD = int(sys.argv[1]), int(sys.argv[2])


def _read_exact(n, _read=os.read, _exit=os._exit, _join=b"".join, _min=min, _len=len):
    chunks, got = [], 0
    while got < n:
        chunk = _read(_REQ_FD, _min(n - got, 1 << 20))
        if not chunk:
            _exit(0)  # the parent closed the pipe: we are done
        chunks.append(chunk)
        got += _len(chunk)
    return _join(chunks)


def _read_frame(_head=HEAD, _exact=_read_exact, _readv=os.readv, _exit=os._exit,
                _bytearray=bytearray, _memoryview=memoryview):
    """(id, flags, body) of the next request: the id stays in the caller's frame."""
    n, ident, flags = _head.unpack(_exact(_head.size))
    body = _bytearray(n)
    view = _memoryview(body)
    got = 0
    while got < n:
        k = _readv(_REQ_FD, [view[got:got + (1 << 22)]])
        if k <= 0:
            _exit(0)
        got += k
    return ident, flags, body


def _send(ident, body, flags=0, _head=HEAD, _write=os.write, _memoryview=memoryview, _len=len):
    view = _memoryview(_head.pack(_len(body), ident, flags))
    while view:
        view = view[_write(_RESP_FD, view[:1 << 22]):]
    view = _memoryview(body)
    while view:
        view = view[_write(_RESP_FD, view[:1 << 22]):]


_ident, _, _body = _read_frame()
_job, _ = decode(_body)
_cfg = _job["config"]
_SHM_FD, _SHM_SIZE = _cfg.get("shm_fd"), int(_cfg.get("shm_size") or 0)
del _body, _job

# 2. Everything the child will ever import, while the installation is still readable.
sys.path[:] = list(_cfg["import_paths"])
try:
    import numpy  # noqa: E402,F401 — first of the preloaded modules
except BaseException:  # noqa: BLE001 — nothing of the user's has run: the machine's problem
    import traceback
    traceback.print_exc()
    os._exit(73)
for _name in _cfg["preload"]:
    try:
        __import__(_name)
    except Exception:  # noqa: BLE001 — a missing optional module is simply not offered
        pass
sys.path[:] = list(_cfg["stdlib_paths"])
import _imp  # noqa: E402
import io  # noqa: E402
import mmap  # noqa: E402
import resource  # noqa: E402
import signal  # noqa: E402
import traceback  # noqa: E402
import types  # noqa: E402
import weakref  # noqa: E402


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
_MAP = _REPLY = None  # the map; (memoryview, start, end) of the replies' half
_SLOTS = regions(_SHM_SIZE)[:2]  # (start, end) of the two request slots
if _SHM_FD is not None and _SHM_SIZE:
    _MAP = mmap.mmap(_SHM_FD, _SHM_SIZE)
    os.close(_SHM_FD)
    _REPLY = (memoryview(_MAP), *regions(_SHM_SIZE)[2])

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


# 4. Become nobody in particular; then the process-level walls.
def _drop_privileges(uid, gid):
    try:
        os.setgroups([])
        os.setresgid(gid, gid, gid)
        os.setresuid(uid, uid, uid)
    except (OSError, OverflowError, ValueError):
        os._exit(72)  # this uid cannot be used here (a user namespace?): the parent decides
    if os.getuid() != uid or os.geteuid() != uid or os.getgroups() not in ([], [gid]):
        os._exit(70)
    try:
        os.setuid(0)
    except PermissionError:
        pass
    else:
        os._exit(71)  # could become root again: refuse to run anything


def _process_walls(cfg):
    """no_new_privs, not dumpable, the parent-death signal and (without bubblewrap) the
    system-call filter; returns what stands, for the "ready" report."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(38, 1, 0, 0, 0) != 0:   # PR_SET_NO_NEW_PRIVS: no setuid binary gives rights
        raise OSError(ctypes.get_errno(), "PR_SET_NO_NEW_PRIVS failed")
    if cfg.get("death_signal"):
        libc.prctl(1, 9, 0, 0, 0)  # PR_SET_PDEATHSIG = SIGKILL (after the uid change)
        if os.getppid() != cfg["parent_pid"]:
            os._exit(0)  # the parent died before the death signal was armed
    libc.prctl(4, 0, 0, 0, 0)      # PR_SET_DUMPABLE = 0: no ptrace, /proc/<pid> private
    program = bytes.fromhex(cfg.get("seccomp_bpf") or "")
    if program:
        class Fprog(ctypes.Structure):
            _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.c_void_p)]

        buf = ctypes.create_string_buffer(program, len(program))
        prog = Fprog(len(program) // 8, ctypes.addressof(buf))
        if libc.prctl(22, 2, ctypes.byref(prog), 0, 0) != 0:  # PR_SET_SECCOMP, FILTER
            raise OSError(ctypes.get_errno(), "loading the system-call filter failed")
    return {"no_new_privs": libc.prctl(39, 0, 0, 0, 0) == 1,  # PR_GET_NO_NEW_PRIVS
            "seccomp": libc.prctl(21, 0, 0, 0, 0) == 2}       # PR_GET_SECCOMP: 2 = filter


if _cfg.get("uid") is not None:
    _drop_privileges(_cfg["uid"], _cfg["gid"])
_set(resource.RLIMIT_NPROC, int(_limits["processes"]))
try:
    _WALLS = _process_walls(_cfg)
except Exception:  # noqa: BLE001 — nothing of the user's has run: the machine's problem
    traceback.print_exc()
    os._exit(73)
_WALLS.update(uid=os.getuid(), pid=os.getpid())
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a too-big write raises OSError (EFBIG) instead
os.chdir(_cfg["workdir"])
os.umask(0o077)
os.environ.clear()
os.environ.update({"HOME": _cfg["workdir"], "TMPDIR": _cfg["workdir"], "LANG": "C.UTF-8"})


# 5. The audit hook. It uses no global name at run time (everything it needs is bound as a
# default argument to C functions and immutable tuples), so user code cannot re-bind a module
# attribute to blind it; builtin types and C functions cannot be patched. Paths are resolved and
# judged by paths.py's functions (sent before this file).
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
#: Attributes that hand out a stack frame (audited by CPython as object.__getattr__).
_FRAME_ATTRIBUTES = frozenset(("tb_frame", "gi_frame", "cr_frame", "ag_frame"))


class SandboxRefused(PermissionError):
    """An operation the sandbox does not allow."""


class FramesRefused(ValueError):
    """Stack frames cannot be inspected in the sandbox (a ValueError, as ``sys._getframe``
    raises for a stack too shallow: the standard library falls back gracefully)."""


_LOG_FD = _cfg.get("log_fd")
_LOG_ID = (lambda st: (st.st_dev, st.st_ino))(os.fstat(_LOG_FD)) if _LOG_FD is not None else None


def _refusal(message, _cls=SandboxRefused, _write=os.write, _fd=_LOG_FD, _id=_LOG_ID,
             _fstat=os.fstat, _exit=os._exit, _encode=str.encode, _oserror=OSError):
    """The exception to raise; first, one line on the refusal log (the parent reads it: an
    integrity signal the user code cannot take back). A log that is no longer the parent's
    pipe (closed, or another file put in its place) ends the process: tampering (75)."""
    if _fd is not None:
        try:
            st = _fstat(_fd)
            if (st.st_dev, st.st_ino) != _id:
                _exit(75)
            _write(_fd, _encode(message[:300], "utf-8", "replace") + b"\n")
        except _oserror:
            _exit(75)
    return _cls(message)


def _check_open(args, _canonical=_canonical, _rule=_rule, _inside=_inside, _rules=_READ_RULES,
                _root=_WRITE_ROOT, _devices=_ALLOWED_DEVICES, _refuse=_refusal, _type=type,
                _int=int, _str=str, _bytes=bytes, _stat=os.stat, _oserror=OSError,
                _counter=[0], _O_WRITE=(os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC
                                        | os.O_APPEND)):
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
    if not _inside(where, _root):
        try:
            is_dir = (_stat(where).st_mode & 0o170000) == 0o040000
        except _oserror:
            is_dir = False
        if is_dir:  # a directory descriptor would let dir_fd= paths escape the check
            raise _refuse(f"opening the directory {where[:200]!r} is not allowed in the "
                          f"sandbox")
    if writing:
        if _inside(where, _root):
            _counter[0] += 1
            if _counter[0] > 256:
                raise _refuse("the sandbox allows at most 256 file writes")
            return
        raise _refuse(f"writing {where[:200]!r} is not allowed in the sandbox (only in "
                      f"its own folder, the current directory)")
    if where in _devices or _inside(where, _root) or _rule(where, _rules):
        return
    raise _refuse(f"reading {where[:200]!r} is not allowed in the sandbox")


def _check_paths(event, args, _canonical=_canonical, _rule=_rule, _inside=_inside,
                 _rules=_READ_RULES, _root=_WRITE_ROOT, _writes=_WRITE_EVENTS, _refuse=_refusal,
                 _type=type, _int=int, _len=len):
    """Changes (remove, mkdir, rename, ...) only in the box's folder; listings only there or
    under the readable roots."""
    if event in _writes:
        paths, dirfds = _writes[event]
        for i in dirfds:  # CPython passes dir_fd=-1 for "no dir_fd"
            if i < _len(args) and args[i] is not None and args[i] != -1:
                raise _refuse(f"{event} with dir_fd is not allowed in the sandbox")
        for i in paths:
            if i >= _len(args) or args[i] is None:
                continue
            if _type(args[i]) is _int and event == "os.truncate":
                continue  # an open descriptor (opened for writing through this hook)
            where = _canonical(args[i])
            if where is None or not _inside(where, _root):
                raise _refuse(f"{event} outside the sandbox's own folder is not allowed")
        return
    p = args[0] if args else None
    if p is None or _type(p) is _int:
        return
    where = _canonical(p)
    if where is None or not (_inside(where, _root) or _rule(where, _rules)):
        raise _refuse(f"listing {(where or _type(p).__name__)[:200]!r} is not allowed in "
                      f"the sandbox")


def _audit(event, args, _open=_check_open, _paths=_check_paths, _denied=_DENIED_MODULES,
           _no=_NO_EVENTS, _writes=_WRITE_EVENTS, _reads=_READ_EVENTS, _refuse=_refusal,
           _frames=_FRAME_ATTRIBUTES, _quiet=SandboxRefused, _stack=FramesRefused,
           _notfound=ModuleNotFoundError, _offered=", ".join(sorted(
               m for m in _cfg["preload"] if "." not in m and m != "numpy")),
           _type=type, _str=str, _function=types.FunctionType):
    if event == "open":
        return _open(args)
    if event == "import":
        # Everything the child offers was imported before the hook: a NEW import is either
        # forbidden (logged) or simply not offered (not logged: an honest `import scipy`).
        top = _str(args[0]).split(".")[0]
        if top in _denied:
            raise _refuse(f"importing {args[0]!r} is not allowed in the sandbox (only "
                          f"NumPy and the standard library are)", ImportError)
        raise _notfound(f"module {_str(args[0])[:100]!r} is not available in the sandbox "
                        f"(it offers NumPy and the standard modules {_offered})")
    if event == "object.__getattr__":
        if args[1] in _frames:  # not logged: traceback.print_exc() in honest code gets here
            raise _quiet(f"reading {args[1]} is not allowed in the sandbox (stack frames "
                         f"cannot be inspected; the sandbox reports tracebacks itself)")
        return
    if event == "sys._getframe":  # not logged: namedtuple, enum, typing ask for it
        raise _stack("stack frames cannot be inspected in the sandbox")
    if event in _no or event.startswith("ctypes.") or event.startswith("_posixsubprocess"):
        raise _refuse(f"{event} is not allowed in the sandbox")
    if event == "object.__setattr__":
        if _type(args[0]) is _function and args[1] in ("__code__", "__defaults__",
                                                        "__kwdefaults__", "__globals__"):
            raise _refuse("changing a function's code is not allowed in the sandbox")
        return
    if event in _writes or event in _reads:
        _paths(event, args)


def _no_loader(*args, _refuse=_refusal):
    raise _refuse("loading a module through _imp is not allowed in the sandbox", ImportError)


#: Calls that raise no audit event: the system-call filter refuses them (EPERM); these
#: stand-ins say so first and log it (the original functions are no longer reachable).
_UNAUDITED = {"os": ("setpriority", "sched_setscheduler", "sched_setparam", "sched_setaffinity",
                     "pidfd_open"), "signal": ("pidfd_send_signal",)}


def _refuser(qualname, _refuse=_refusal):
    def refused(*args, **kwargs):
        raise _refuse(f"{qualname} is not allowed in the sandbox")
    refused.__name__ = qualname.rsplit(".", 1)[-1]
    return refused


def _replace_unaudited():
    import posix

    for modname, names in _UNAUDITED.items():
        mod = sys.modules[modname]
        for name in names:
            if hasattr(mod, name):
                stand_in = _refuser(f"{modname}.{name}")
                setattr(mod, name, stand_in)
                if modname == "os" and hasattr(posix, name):
                    setattr(posix, name, stand_in)


# 6. The user's module and the calls.
_source_lines = []
_filename = "user.py"


def _user_frames(text, _lines=_source_lines):
    """[(lineno, "  File ... line N, in f\\n    source\\n")] of the user's file in the LAST
    exception of a traceback printed by CPython's C code (which reads no frame attribute)."""
    for sep in ("\nDuring handling of the above exception, another exception occurred:\n",
                "\nThe above exception was the direct cause of the following exception:\n"):
        text = text.rsplit(sep, 1)[-1]
    head = f'  File "{_filename}", line '
    out = []
    for line in text.splitlines():
        if line.startswith(head):
            try:
                n = int(line[len(head):].split(",", 1)[0])
            except ValueError:
                continue
            src = _lines[0][n - 1].strip() if 0 < n <= len(_lines[0]) else ""
            out.append((n, line + "\n" + (f"    {src}\n" if src else "")))
    return out


def _c_traceback(exc, _hook=sys.__excepthook__, _sys=sys, _StringIO=io.StringIO):
    buf, old = _StringIO(), _sys.stderr
    _sys.stderr = buf
    try:
        _hook(type(exc), exc, exc.__traceback__)
    except BaseException:  # noqa: BLE001 — a __str__ that raises
        pass
    finally:
        _sys.stderr = old
    return buf.getvalue()


def _describe(exc, _only=traceback.format_exception_only):
    """{"type", "message", "lineno", "traceback"} of an exception raised by user code."""
    try:
        text = str(exc)
    except BaseException:  # noqa: BLE001 — a __str__ that raises
        text = "<the exception's message could not be printed>"
    kind = type(exc).__name__
    if isinstance(exc, SyntaxError) and exc.filename == _filename:
        lineno = exc.lineno
        tb_text = "".join(_only(type(exc), exc))
    else:
        frames = _user_frames(_c_traceback(exc))
        lineno = frames[-1][0] if frames else None
        tb_text = "".join(f for _, f in frames[-8:])
    return {"type": kind[:200], "message": f"{kind}: {text}"[:4000] if text else kind[:200],
            "lineno": lineno, "traceback": tb_text[-6000:],
            "exit_code": str(exc.code)[:200] if isinstance(exc, SystemExit) else None,
            "base": [c.__name__ for c in type(exc).__mro__][:12]}


def _error(info, what):
    return encode({"ok": False, "what": what, "error": info})


def _flush():
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except BaseException:  # noqa: BLE001 — the user may have replaced or closed them
            pass


def _import(request, _lines=_source_lines):
    """Compile and run the user's module; the reply body (its callable names, or the error)."""
    global _filename
    source, _filename = str(request["source"]), str(request["filename"])
    _lines.append(source.splitlines())
    module = types.ModuleType(str(request["module"]))
    module.__file__ = _filename
    module.__builtins__ = __builtins__
    sys.modules[module.__name__] = module
    try:
        exec(compile(source, _filename, "exec", dont_inherit=True), module.__dict__)
    except BaseException as exc:  # noqa: BLE001 — whatever the import does is the user's
        _flush()
        return None, _error(_describe(exc), "import")
    names = sorted(k for k, v in list(vars(module).items())
                   if type(k) is str and not k.startswith("__") and callable(v))[:2000]
    _flush()
    return module, encode({"ok": True, "what": "import"}, [k[:200] for k in names])


def _call(module, request, value, _max_reply=int(_limits["result_bytes"])):
    """Run one call of the user's function; the reply body."""
    name = request.get("call")
    fn = getattr(module, name, None) if type(name) is str else None
    if not callable(fn):
        return _error({"type": "NameError", "message": f"your code does not define "
                       f"`{name}`", "lineno": None, "traceback": "", "exit_code": None,
                       "base": ["NameError"]}, "missing")
    cpu = float(request.get("cpu_seconds") or 0)
    if cpu > 0:
        use = resource.getrusage(resource.RUSAGE_SELF)
        soft = min(int(use.ru_utime + use.ru_stime + cpu) + 1, _CPU_LIFETIME)
        try:
            resource.setrlimit(resource.RLIMIT_CPU, (soft, _CPU_LIFETIME))
        except (ValueError, OSError):
            pass
    args, kwargs = value if value is not None else ((), {})
    try:
        result = fn(*args, **(vars(kwargs) if isinstance(kwargs, Namespace) else {}))
        body = encode({"ok": True, "what": "call"}, result, max_bytes=_max_reply,
                      namespace_types=(Namespace, types.SimpleNamespace), shm=_REPLY)
    except BaseException as exc:  # noqa: BLE001 — sys.exit() too: costs this call only
        if isinstance(exc, WireError):
            info = {"type": "WireError", "message": f"the value returned by `{name}` "
                    f"cannot be sent back: {exc}", "lineno": None, "traceback": "",
                    "exit_code": None, "base": ["WireError"]}
        else:
            info = _describe(exc)
        body = _error(info, "call")
    _flush()
    return body


def _serve(_frame=_read_frame, _send=_send, _decode=decode, _namespace=_namespace,
           _map=_MAP, _slots=_SLOTS, _import=_import, _call=_call, _ref=weakref.ref):
    """Answer requests until the parent closes the pipe. ``ident`` (each request's id) lives
    only in this frame, which the hook keeps out of the user code's reach.

    A request's arrays in the shared region are views of it (no copy); after the call, one of
    them still alive means the user's code kept it (or a view of it): the reply's flags tell
    the parent to leave that slot alone until it is let go."""
    module, held = None, [[], []]
    while True:
        ident, flags, body = _frame()
        slot = flags - 1 if _map is not None and 1 <= flags <= 2 else None
        made = []
        request, value = _decode(body, _namespace, copy_shared=False, made=made,
                                 shm=(_map, *_slots[slot]) if slot is not None else None)
        if slot is not None:
            held[slot] = [_ref(a) for a in made]
        del body, made
        if module is None:
            module, reply = _import(request)
            _send(ident, reply)
            if module is None:
                os._exit(0)
            continue
        reply = _call(module, request, value)
        del request, value
        pinned = sum(1 << i for i in range(2) if any(r() is not None for r in held[i]))
        _send(ident, reply, pinned)


for _name in [m for m in sys.modules if m.split(".")[0] in _DENIED_MODULES]:
    del sys.modules[_name]  # loaded by NumPy or above; user code cannot import them again
if _cfg.get("guard", True):  # False only in the tests of the OS layers underneath
    for _name in ("create_builtin", "create_dynamic", "exec_builtin", "exec_dynamic"):
        setattr(_imp, _name, _no_loader)  # they load a module without an import event
    _replace_unaudited()
    sys.addaudithook(_audit)
# The hook stays installed; nothing of it stays reachable from the harness's namespace.
del _audit, _check_open, _check_paths, _canonical, _rule, _refusal, _READ_RULES, _refuser
del _DENIED_MODULES, _NO_EVENTS, _WRITE_EVENTS
_send(_ident, encode({"ok": True, "what": "ready", "walls": _WALLS}))
del _ident
_serve()
