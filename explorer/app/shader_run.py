"""Running lesson 14's shaders: a visitor's source in its own sandbox, or a preset in the server.

``SandboxShader(source)`` is callable as ``fragment(s)``: the engine calls it at the mode's
shading sites, it sends the site arrays to the visitor's sandbox (``explorer.sandbox``) and checks
what comes back. ``TrustedShader(name)`` runs one of the project's presets in the server (only
with ``--no-user-code``). ``render_with_shader`` renders a frame with either on a ``SceneTwin`` of the
session's scene (the editor's worker thread). The editor itself (``ShaderEditor``, the page) is
``shader_lesson.py``.
"""
from __future__ import annotations

import logging
import threading

import numpy as np

from explorer.shaders import load_preset, preset_source
from pipeline.returned import as_numbers
from pipeline.stages_error import StageError
from explorer.shaders.compare import LIT_MODES

log = logging.getLogger("explorer.app.shader")

#: Wall-clock seconds one call of the visitor's ``fragment`` may take in the sandbox.
CALL_SECONDS = 2.0
#: Seconds the sandbox may take to start and load the visitor's file.
LOAD_SECONDS = 10.0
#: Address space of the sandbox's process (NumPy itself takes ~150 MB; a 768x768 frame's sites
#: are ~10 arrays of up to 14 MB).
MEMORY_MB = 1024
#: Largest reply of one call: the (K, 3) float64 colours of a 768x768 frame are 14 MB.
RESULT_BYTES = 24 << 20
FILENAME = "shader.py"


class ShaderRunError(Exception):
    """The visitor's shader failed; ``message`` is for the page, ``lineno`` its line (or None).
    ``operator``: not the visitor's doing (the sandbox cannot run on this server, or every
    sandbox it may run is busy): the page says so instead of blaming the shader."""

    def __init__(self, message: str, lineno: int | None = None, operator: bool = False):
        super().__init__(message)
        self.message, self.lineno, self.operator = message, lineno, operator


#: Appended to the visitor's source in the sandbox (after it, so the visitor's line numbers are
#: unchanged). The sites arrive as what changed since the last call: an array, a (3,) row that
#: stands for the same value at every site (a directional light's l), or None for "the same
#: as last time" (a k_s slider move changes no vector). What it keeps it copies (the arrays it
#: receives lie in the shared region, which the next request writes again), and the arrays are
#: read-only, as the engine's are: a shader that writes into s.n gets an error instead of
#: spoiling the next call.
CHILD_HELPER = """

# -- appended by the lesson app: rebuilds s from what changed since the last call -------------
def __explorer_fragment__(packed, _cache={}):
    import numpy as _np
    from types import SimpleNamespace as _NS
    K = packed.K
    for key, value in vars(packed.arrays).items():
        if value is not None:
            value = value.copy()
            if key in packed.rows:
                value = _np.broadcast_to(value, (K, 3))
            value.flags.writeable = False
            _cache[key] = value
    lights = [_NS(l=_cache[f"l{i}"], h=_cache[f"h{i}"], r=_cache[f"r{i}"], I=_cache[f"I{i}"])
              for i in range(packed.lights)]
    s = _NS(kind=packed.kind, P=_cache["P"], n=_cache["n"], v=_cache["v"], lights=lights,
            material=packed.material, ambient=packed.ambient)
    return fragment(s)
"""
CHILD_ENTRY = "__explorer_fragment__"


def site_arrays(s) -> dict:
    """The arrays of the shading sites ``s`` (``pipeline.ShadingSites``) by name: P, n, v and
    l0, h0, r0, I0, l1, ... (float64)."""
    out = {"P": s.P, "n": s.n, "v": s.v}
    for i, li in enumerate(s.lights):
        out.update({f"l{i}": li.l, f"h{i}": li.h, f"r{i}": li.r, f"I{i}": li.I})
    return {k: np.asarray(a, dtype=np.float64) for k, a in out.items()}


def _is_row(a: np.ndarray) -> bool:
    """A (K, 3) array that is one row repeated (a broadcast view: stride 0 along the sites)."""
    return a.ndim == 2 and a.shape[1] == 3 and len(a) > 1 and a.strides[0] == 0


class SiteSender:
    """What to send for each call: the arrays that changed since the last call (the sandbox
    keeps the others, see CHILD_HELPER), constant rows as one row. Only plain data crosses:
    arrays, numbers, strings (no engine object reaches the untrusted process)."""

    def __init__(self):
        self.sent = {}      # name -> the array last sent (to compare the next one with)

    def forget(self):
        """The sandbox's process was replaced: it knows nothing any more."""
        self.sent = {}

    def pack(self, s) -> dict:
        arrays = site_arrays(s)
        K = len(arrays["P"])
        m = s.material
        send, rows = {}, []
        for key, a in arrays.items():
            row = _is_row(a)
            last = self.sent.get(key)
            same = last is not None and last.shape == a.shape and (
                last is a or (_is_row(last) == row and np.array_equal(last[:1] if row else last,
                                                                      a[:1] if row else a)))
            if same:
                send[key] = None
                continue
            send[key] = np.ascontiguousarray(a[0]) if row else a
            if row:
                rows.append(key)
            self.sent[key] = a
        return {"kind": str(s.kind), "K": K, "lights": len(s.lights), "arrays": send,
                "rows": rows,
                "material": {"ka": float(m.ka), "kd": float(m.kd), "ks": float(m.ks),
                             "n": float(m.n),
                             "color": np.asarray(m.color, dtype=np.float64),
                             "specular_color": np.asarray(m.specular_color, dtype=np.float64)},
                "ambient": np.asarray(s.ambient, dtype=np.float64)}


class SandboxShader:
    """A visitor's shader source, running in its own warm sandbox; callable as ``fragment(s)``.

    ``start()`` starts the sandbox and loads the source (ShaderRunError for a syntax error, an
    import of anything but NumPy, top-level code that fails, or no ``fragment``). Each call sends
    the site arrays, waits at most ``CALL_SECONDS`` and returns the result as a float64 array;
    the engine checks its shape and finiteness. After a timeout or a crash the sandbox is gone:
    the next call starts a fresh one. ``error`` is the last ShaderRunError (the page shows it)."""

    def __init__(self, source: str, filename: str = FILENAME, timeout: float = CALL_SECONDS,
                 memory_mb: int | None = None):
        self.source, self.filename, self.timeout = source, filename, timeout
        self.memory_mb = int(memory_mb or MEMORY_MB)
        self.error: ShaderRunError | None = None
        self.__name__ = "fragment"  # how the engine's messages name the shader
        self._box = None
        self._printed = ("", 0)     # what a load that failed printed (the box is gone)
        self._sender = SiteSender()
        self._lock = threading.Lock()

    # -- the sandbox -----------------------------------------------------------------------------
    def start(self) -> "SandboxShader":
        with self._lock:
            self._ensure()
        return self

    def _ensure(self):
        if self._box is not None:
            return self._box
        from explorer.sandbox import Sandbox, SandboxError, SandboxLimits

        limits = SandboxLimits(memory_mb=self.memory_mb, call_seconds=self.timeout,
                               import_seconds=LOAD_SECONDS, result_bytes=RESULT_BYTES)
        try:
            box = Sandbox(self.source + CHILD_HELPER, filename=self.filename, limits=limits)
        except SandboxError as exc:
            if _operator_problem(exc):
                raise self._fail(_operator_message(exc), operator=True) from None
            raise self._load_error(exc) from None
        if not box.defines("fragment"):
            box.close()
            raise self._fail(f"{self.filename} defines no function fragment(s): the shader's "
                             f"entry point")
        self._box = box
        self._restarts = box.restarts
        self._sender.forget()
        return box

    def _load_error(self, exc) -> "ShaderRunError":
        """The page's message for a shader that failed to load (the visitor's doing)."""
        from explorer.sandbox import SandboxCrashed, SandboxTimeout, UserCodeError

        if isinstance(exc, UserCodeError):
            self._printed = (exc.output, exc.output_dropped)   # what it printed before failing
            return self._fail(_user_message(exc, self.filename), _lineno(exc))
        if isinstance(exc, SandboxTimeout):
            return self._fail(f"loading {self.filename} took longer than {LOAD_SECONDS:g} s and "
                              f"was stopped (an endless loop at the top level?)")
        if isinstance(exc, SandboxCrashed):
            return self._fail(f"the shader's process died while loading {self.filename}: "
                              f"{_one_line(exc)}")
        return self._fail(f"the sandbox could not start: {_one_line(exc)}")

    @property
    def output(self) -> str:
        """What the shader printed (bounded by the sandbox): while loading if that failed, ""
        before it started."""
        box = self._box
        return box.output if box is not None else self._printed[0]

    @property
    def output_dropped(self) -> int:
        """Bytes the shader printed beyond what the sandbox keeps (0 before it started)."""
        box = self._box
        return box.output_dropped if box is not None else self._printed[1]

    def close(self):
        with self._lock:
            box, self._box = self._box, None
        if box is not None:
            try:
                box.close()
            except Exception:  # closing must never break the page
                log.exception("closing a sandbox failed")

    def _fail(self, message: str, lineno: int | None = None, operator: bool = False
              ) -> ShaderRunError:
        self.error = ShaderRunError(message, lineno, operator)
        return self.error

    # -- the engine's side -----------------------------------------------------------------------
    def __call__(self, s):
        from explorer.sandbox import SandboxCrashed, SandboxError, SandboxTimeout, UserCodeError

        with self._lock:
            box = self._ensure()
            if box.restarts != self._restarts:    # a fresh child since the last call
                self._restarts = box.restarts
                self._sender.forget()
            packed = self._sender.pack(s)
            try:
                out = box.call(CHILD_ENTRY, (packed,), timeout=self.timeout)
            except UserCodeError as exc:
                raise self._fail(_user_message(exc, self.filename), _lineno(exc)) from None
            except SandboxTimeout:
                # (the sandbox killed its child; its next call starts a fresh one)
                self._sender.forget()
                raise self._fail(f"fragment(s) ran longer than {self.timeout:g} s for "
                                 f"{packed['K']} sites and was stopped (an endless loop? a "
                                 f"Python loop over the sites?)") from None
            except SandboxCrashed as exc:
                self._sender.forget()
                raise self._fail(f"the shader's process died while running fragment(s): "
                                 f"{_one_line(exc)} (a fresh one starts with the next "
                                 f"render)") from None
            except SandboxError as exc:
                self._sender.forget()
                if _operator_problem(exc):
                    raise self._fail(_operator_message(exc), operator=True) from None
                raise self._fail(f"the sandbox failed: {_one_line(exc)}") from None
        try:  # numbers of the right count, checked before anything converts them
            rgb = as_numbers(out, "shader", 3 * packed["K"], "fragment", "real numbers")
        except StageError:
            raise self._fail(f"fragment(s) must return a (K, 3) array of RGB floats, got "
                             f"{type(out).__name__}") from None
        self.error = None
        return rgb


def _operator_problem(exc) -> bool:
    from explorer.sandbox import SandboxBusy, SandboxUnavailable

    return isinstance(exc, (SandboxUnavailable, SandboxBusy))


def _operator_message(exc) -> str:
    """What the page says when the server, not the shader, is the problem (logged too)."""
    from explorer.sandbox import SandboxUnavailable

    if isinstance(exc, SandboxUnavailable):
        log.error("the sandbox cannot run on this server: %s", exc.reason)
        return (f"The sandbox cannot run on this server: {exc.reason}. This is the server's "
                f"problem, not your shader's: tell whoever runs it.")
    log.warning("sandbox capacity: %s", exc)
    return (f"The server is busy: {_one_line(exc)}. Your shader is not at fault; press Run "
            f"again in a minute.")


def _lineno(exc) -> int | None:
    n = getattr(exc, "lineno", None)
    return int(n) if isinstance(n, int) and n > 0 else None


def _one_line(exc) -> str:
    text = " ".join(str(getattr(exc, "message", None) or exc).split())
    return text or type(exc).__name__


def _user_message(exc, filename: str) -> str:
    """One line for a ``UserCodeError``: where, and what (a MemoryError and sys.exit said
    plainly)."""
    line = _lineno(exc)
    where = f"{filename}, line {line}" if line else filename
    what = " ".join(str(getattr(exc, "message", "") or exc).split()) or "error"
    if getattr(exc, "phase", "") == "missing":
        return f"{filename} defines no function fragment(s): the shader's entry point"
    if "MemoryError" in getattr(exc, "bases", ()) or getattr(exc, "exc_type", "") == "MemoryError":
        what = "MemoryError: the shader's process ran out of its memory limit"
    elif getattr(exc, "exc_type", "") == "SystemExit":
        what = (f"the shader called sys.exit({getattr(exc, 'exit_code', '') or ''}); a shader "
                f"returns its colours instead")
    phase = "while loading the file" if getattr(exc, "phase", "") == "import" else ""
    return f"{where}: {what}" + (f" ({phase})" if phase else "")


class TrustedShader:
    """A preset run in the server's process (only with ``--no-user-code``: the project's own
    files, never a visitor's text). Same interface as ``SandboxShader``."""

    output, output_dropped = "", 0     # (the project's presets print nothing)

    def __init__(self, name: str):
        self.name, self.error = name, None
        self.source = preset_source(name)
        self._fragment = load_preset(name)

    def start(self):
        return self

    def __call__(self, s):
        return self._fragment(s)

    def close(self):
        pass


def engine_message(exc: BaseException, shader) -> ShaderRunError:
    """What to show for a failed render: the shader's own error if it recorded one (with its
    line), else the engine's (a wrong shape or a NaN: ``StageError`` naming the shader)."""
    if getattr(shader, "error", None) is not None:
        return shader.error
    if isinstance(exc, ShaderRunError):
        return exc
    return ShaderRunError(" ".join(str(exc).split()) or type(exc).__name__)


class SceneTwin:
    """A Scene of the session's meshes for the shader's renders (worker thread): its own stage
    cache, and a snapshot of the materials, lights and I_a taken on the session's thread, so that
    the session changing its Scene meanwhile cannot reach a render in progress."""

    def __init__(self):
        from pipeline import Scene

        self.scene = Scene()
        self._meshes = {}

    def snapshot(self, scene):
        from pipeline import Mesh

        meshes = []
        for m in scene.meshes:
            key = id(m)
            have = self._meshes.get(key)
            if have is None or have[0] is not m or have[1] != m.version:
                twin = Mesh(m.vertices, m.faces, m.normals, m.material, m.transform, m.name)
                have = self._meshes[key] = (m, m.version, twin)
            twin = have[2]
            if twin.material != m.material:
                twin.material = m.material
            meshes.append(twin)
        keep = {id(m) for m in scene.meshes}
        for k in [k for k in self._meshes if k not in keep]:
            del self._meshes[k]
        s = self.scene
        if s.meshes != meshes:
            s.meshes[:] = meshes
        if s.lights != scene.lights:
            s.lights[:] = list(scene.lights)
        s.ambient, s.background = scene.ambient, scene.background
        return s


def render_with_shader(scene, camera, mode, size, specular, shader, cache: bool = True):
    """The engine's frame with ``shader`` at the mode's sites (ShaderRunError for an unlit
    mode: it has no shading sites). ``cache`` False: nothing of it is kept on ``scene``."""
    from pipeline import render

    if mode not in LIT_MODES:
        raise ShaderRunError(f"a shader runs in the lit modes ({', '.join(LIT_MODES)}); "
                             f"{mode!r} is unlit")
    return render(scene, camera, mode=mode, size=(size, size), specular=specular, shader=shader,
                  cache=cache)
