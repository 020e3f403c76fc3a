"""The attack suites again, run by an unprivileged uid: CI runs as root, where every box also gets
a uid of its own; run by a normal user (a student's laptop, an app server), the boxes share the
server's uid outside their namespaces, and only the namespaces and the system-call filter stand
between them and the server. So the same tests must pass there too.

As root, this makes a uid of its own (no passwd entry is needed) and runs pytest as that uid with
``setpriv`` (no capabilities, no groups). The interpreter, the packages and the checkout must be
readable by that uid: where a folder on the way is closed to others (on this kind of machine
/root is 0700 and pyenv's Python lives in it), the run happens in a private mount namespace
(``unshare --mount``) in which that folder is replaced by an empty tmpfs holding only what the
run needs, bound from the real one: nothing else of it becomes visible, and nothing changes
outside that namespace.
"""
from __future__ import annotations

import os
import re
import shlex
import shutil
import site
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The suites run as the normal user: every attack class of docs/grading.md's table.
SUITES = ["tests/test_sandbox.py", "tests/test_sandbox_walls.py", "tests/test_server_walls.py",
          "tests/test_grader_redteam.py::test_batch_no_submission_can_spoil_another",
          "tests/test_grader_redteam.py::test_a_replaced_refusal_log_is_seen_and_flagged",
          "tests/test_grader_redteam.py::test_a_list_of_strings_cannot_blow_up_the_grader",
          "tests/test_grader_redteam.py::test_forged_protocol_and_feedback_get_nothing",
          "tests/test_grader_redteam.py::test_borrowing_the_engine_gets_nothing_and_is_flagged",
          # not an attack: the compiled kernels' cache for a user with no home folder
          "tests/test_compiled.py::test_a_normal_user_without_a_home_gets_the_compiled_backend"]
UID = 1_899_000_000 + os.getpid() % 100_000   # below the sandbox's own range (1_900_000_000)

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="this run IS the normal user's")


def needed_paths() -> list[Path]:
    """What the normal user must reach: the interpreter, the installed packages, the checkout."""
    paths = {Path(os.path.realpath(sys.executable)).parent.parent, Path(sys.prefix),
             Path(sys.base_prefix), ROOT}
    paths.update(Path(p) for p in site.getsitepackages())
    paths.add(Path(sysconfig.get_paths()["purelib"]))
    return sorted(p.resolve() for p in paths if p.exists())


def closed_folders(paths) -> dict[Path, set[str]]:
    """{folder others may not enter: the names below it that the run needs} (a needed folder
    that is itself closed, e.g. a checkout made with mktemp -d, needs all its names)."""
    out: dict[Path, set[str]] = {}
    for path in paths:
        for folder in [*reversed(path.parents), path]:
            if folder.is_dir() and not os.stat(folder).st_mode & 0o001:
                names = ({path.relative_to(folder).parts[0]} if folder != path
                         else set(os.listdir(folder)))
                out.setdefault(folder, set()).update(names)
                break
    return out


def opening_script(closed) -> str:
    """Shell lines that, in a private mount namespace, replace each closed folder by a tmpfs
    holding only the needed names (bound from the real ones)."""
    lines = ["set -eu", "keep=$(mktemp -d)"]
    n = 0
    for folder, names in sorted(closed.items()):
        binds = []
        for name in sorted(names):
            src, spot = folder / name, f'"$keep/{n}"'
            n += 1
            lines.append(f"mkdir {spot}" if src.is_dir() else f"touch {spot}")
            lines.append(f"mount --bind {shlex.quote(str(src))} {spot}")
            binds.append((src, spot))
        lines.append(f"mount -t tmpfs -o mode=0755 none {shlex.quote(str(folder))}")
        for src, spot in binds:
            make = "mkdir" if src.is_dir() else "touch"
            lines.append(f"{make} {shlex.quote(str(src))}")
            lines.append(f"mount --bind {spot} {shlex.quote(str(src))}")
    return "\n".join(lines)


@pytest.fixture
def home():
    """A home folder of the normal user's (pytest's own tmp_path is root's, 0700)."""
    path = Path(tempfile.mkdtemp(prefix="explorer-as-user-"))
    os.chmod(path, 0o755)
    os.chown(path, UID, UID)
    yield path
    shutil.rmtree(path, ignore_errors=True)
    for ledger in Path("/dev/shm").glob(f"explorer-sandbox-boxes-{UID}"):
        ledger.unlink(missing_ok=True)  # that uid's ledger of live boxes (launcher.py)


def test_the_attack_suites_pass_as_a_normal_user(home):
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(home), "USER": "tester",
           "LANG": "C.UTF-8", "PYTHONDONTWRITEBYTECODE": "1", "PYTHONPATH": str(ROOT),
           "MPLCONFIGDIR": str(home)}
    pytest_cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", "2",
                  "--basetemp", str(home / "pytest"), *SUITES]
    as_user = ["setpriv", f"--reuid={UID}", f"--regid={UID}", "--clear-groups",
               "--inh-caps=-all", "--", *pytest_cmd]
    script = opening_script(closed_folders(needed_paths())) + '\nexec "$@"'
    cmd = ["unshare", "--mount", "--propagation", "private", "--", "sh", "-c", script, "sh",
           *as_user]
    run = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    tail = (run.stdout + run.stderr)[-6000:]
    assert run.returncode == 0, tail
    passed = re.search(r"(\d+) passed", run.stdout)
    assert passed and int(passed.group(1)) >= 80 and " failed" not in run.stdout, tail
