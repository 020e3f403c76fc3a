"""Loading a user's shader file for the command line (``explorer render/compare --shader``).

The command line runs the user's own file on the user's own machine, in this process (the lesson
app never does: a visitor's shader runs in the sandbox, see ``explorer.app.shader_lesson``).
Every way a file can fail becomes one ``ShaderError`` (a ValueError, so the CLI prints it as one
line) naming the file and, where there is one, the line:

- the file is missing or unreadable;
- it does not compile (SyntaxError: the line and the parser's message);
- its top-level code raises, or it defines no callable ``fragment``;
- ``fragment`` raises (or calls ``sys.exit``) while rendering: the line of the file where it
  happened and the exception. Shape and finiteness of what it returns are the engine's checks
  (``pipeline.StageError`` naming the shader).
"""
from __future__ import annotations

import traceback
from pathlib import Path

ENTRY = "fragment"


class ShaderError(ValueError):
    """A shader that cannot be loaded or that raised. ``filename`` and ``lineno`` (or None)
    say where; ``str()`` is one line."""

    def __init__(self, message: str, filename: str = "shader.py", lineno: int | None = None):
        super().__init__(message)
        self.filename, self.lineno = filename, lineno


def _where(filename: str, lineno: int | None) -> str:
    return f"{filename}, line {lineno}" if lineno else filename


def _user_line(exc: BaseException, filename: str) -> int | None:
    """The line of ``filename`` nearest to where ``exc`` was raised (None if it never ran)."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename == filename]
    return frames[-1].lineno if frames else None


def describe(exc: BaseException) -> str:
    """'ZeroDivisionError: division by zero', on one line."""
    if isinstance(exc, SystemExit):
        return f"the shader called sys.exit({exc.code!r})"
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def compile_shader(source: str, filename: str = "shader.py"):
    """The ``fragment`` function of shader ``source`` (its text), run in a fresh namespace.
    The returned function raises ``ShaderError`` (with the line) for anything the user's
    ``fragment`` raises."""
    try:
        code = compile(source, filename, "exec")
    except SyntaxError as exc:
        detail = f"{exc.msg}" + (f": {exc.text.strip()}" if exc.text and exc.text.strip() else "")
        raise ShaderError(f"{_where(filename, exc.lineno)}: syntax error: {detail}", filename,
                          exc.lineno) from None
    namespace = {"__name__": "shader", "__file__": filename}
    try:
        exec(code, namespace)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # noqa: BLE001 - the user's file: say what it did, one line
        line = _user_line(exc, filename)
        raise ShaderError(f"{_where(filename, line)}: loading the shader failed: "
                          f"{describe(exc)}", filename, line) from None
    user = namespace.get(ENTRY)
    if user is None:
        raise ShaderError(f"{filename} defines no function {ENTRY}(s) (the shader's entry "
                          f"point, see docs/shaders.md)", filename)
    if not callable(user):
        raise ShaderError(f"{filename}: {ENTRY} must be a function fragment(s), got "
                          f"{type(user).__name__}", filename)

    def fragment(s):
        try:
            return user(s)
        except KeyboardInterrupt:
            raise
        except BaseException as exc:  # noqa: BLE001 - see above
            line = _user_line(exc, filename)
            raise ShaderError(f"{_where(filename, line)}: the shader raised {describe(exc)}",
                              filename, line) from None

    fragment.__name__ = fragment.__qualname__ = ENTRY
    fragment.__doc__ = user.__doc__
    fragment.source, fragment.filename = source, filename
    return fragment


def load_shader_file(path) -> object:
    """``compile_shader`` of the file at ``path`` (ShaderError if it is missing/unreadable)."""
    p = Path(path)
    if not p.is_file():
        raise ShaderError(f"shader file {str(p)!r} not found" if not p.exists() else
                          f"shader {str(p)!r} is not a file", str(p))
    try:
        source = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ShaderError(f"cannot read shader file {str(p)!r}: {describe(exc)}", str(p)) from None
    return compile_shader(source, str(p))
