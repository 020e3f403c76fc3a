"""Paths as the child's audit hook sees them: resolved with C calls only, judged against rules.

Shared, as SOURCE, with the child (``child.program``: wire.py, this file, harness.py): the hook
binds these functions as default arguments before any user code runs. They use no global name
at run time, so rebinding a module attribute cannot change what they answer.
"""
import os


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


def _inside(path, root):
    return path == root or path.startswith(root + "/")
