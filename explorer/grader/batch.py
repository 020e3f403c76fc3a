"""Grade a folder of submissions in parallel, so that no submission can spoil another's grade.

1. Before any student code runs, every submission is copied (bounded in size) into a private
   folder of the grader (mode 0700; the sandboxes run as other uids and cannot enter it), read
   only: a submission cannot edit a classmate's file before it is graded.
2. Each submission is graded by its own grader process (``explorer grade``, in its own session)
   writing into the private folder: a grader process that dies or hangs costs that submission
   a 0 with a message saying so, and the batch goes on.
3. When every grader process has ended, no sandbox process may be left: any process of a
   sandbox uid that no live box holds is killed (and counted in the summary).
4. Only then are the results moved to ``out_dir`` and ``summary.csv`` written, once, atomically,
   with an integrity column.
"""
from __future__ import annotations

import csv
import io
import json
import os
import re
import shutil
import stat
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from .report import UNAVAILABLE_EXIT, unavailable_results
from .sandbox import Limits


class Refused(Exception):
    """A submission that is not graded: a symbolic link, a file that is not a regular file, a
    file with other names (hard links). The message says which, for the summary."""


def _regular(path: Path) -> os.stat_result:
    """lstat of ``path`` if it is a regular file with one name, else Refused."""
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        raise Refused(f"`{path.name}` is a symbolic link: submissions must be regular files "
                      f"(nothing was read)")
    if not stat.S_ISREG(st.st_mode):
        raise Refused(f"`{path.name}` is not a regular file (nothing was read)")
    if st.st_nlink > 1:
        raise Refused(f"`{path.name}` has {st.st_nlink} names (a hard link): copy the file "
                      f"instead (nothing was read)")
    return st


def _walk(folder: Path):
    """Every entry under ``folder`` (sorted), symbolic links included but never followed."""
    for root, dirs, files in os.walk(folder, followlinks=False):
        dirs.sort()
        for name in sorted(dirs + files):
            yield Path(root) / name


def find_submission(path: Path, assignment: str) -> Path | None:
    """The .py file of a submission: ``path`` itself, or inside a folder ``<starter name>``
    (e.g. shading.py), else the only .py file (searched recursively). Symbolic links are
    refused at every level (``Refused``), never followed: a link named like a submission, or
    a link anywhere in a submission's folder."""
    from .assignments import get

    path = Path(path)
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        raise Refused(f"`{path.name}` is a symbolic link: submissions must be regular files "
                      f"or folders (nothing was read)")
    if not stat.S_ISDIR(st.st_mode):
        _regular(path)
        return path if path.suffix == ".py" else None
    entries = list(_walk(path))
    links = [e for e in entries if e.is_symlink()]
    if links:
        raise Refused(f"`{links[0].relative_to(path.parent)}` is a symbolic link: a "
                      f"submission's folder may hold only regular files (nothing was read)")
    starter = get(assignment).starter
    direct = [e for e in entries if e.name == starter and e.is_file()]
    if direct:
        return direct[0]
    files = [e for e in entries if e.suffix == ".py" and e.is_file()]
    return files[0] if len(files) == 1 else None


def list_submissions(folder: Path) -> list[tuple[str, Path]]:
    """(student, path) for every .py file, sub-folder and symbolic link (refused when graded)
    of ``folder``, sorted by name."""
    out = []
    for p in sorted(Path(folder).iterdir()):
        if p.name.startswith(".") or p.name == "__pycache__":
            continue
        if p.is_dir() and not p.is_symlink():
            out.append((p.name, p))
        elif p.suffix == ".py" or p.is_symlink():
            out.append((p.stem if p.suffix == ".py" else p.name, p))
    return out


def read_submission(path: Path, limit: int) -> bytes:
    """At most ``limit`` + 1 bytes of a regular file, opened without following a link and
    checked again once open (a file swapped for a link meanwhile is refused)."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_nlink > 1:
            raise Refused(f"`{path.name}` is not a regular file with one name (nothing was "
                          f"read)")
        with os.fdopen(fd, "rb", closefd=False) as f:
            return f.read(limit + 1)
    finally:
        os.close(fd)


def safe_name(student: str) -> str:
    """A folder name for ``student`` that stays inside the output folder."""
    name = re.sub(r"[^\w.@+-]", "_", student).lstrip(".") or "student"
    return name[:120]


def progress_line(done: int, total: int, elapsed: float, width: int = 30) -> str:
    filled = int(width * done / max(total, 1))
    eta = elapsed / done * (total - done) if done else 0.0
    return (f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} submissions, "
            f"{elapsed:.1f} s elapsed, ~{eta:.0f} s left")


def _snapshot(subs, assignment, private: Path):
    """[(student, folder name, snapshot path or None, message)] — copies made before any
    student code runs."""
    from .grade import MAX_SOURCE_BYTES

    out, used = [], set()
    for i, (student, path) in enumerate(subs):
        name = safe_name(student)
        while name in used:
            name = f"{name}_{i}"
        used.add(name)
        try:
            sub = find_submission(path, assignment)
            if sub is None:
                out.append((student, name, None, f"no Python file found in `{path.name}` "
                            f"(expected `{assignment}.py` or exactly one .py file)"))
                continue
            data = read_submission(sub, MAX_SOURCE_BYTES)
        except Refused as exc:
            out.append((student, name, None, f"not graded: {exc}"))
            continue
        except OSError as exc:
            out.append((student, name, None, f"the submission could not be read: {exc}"))
            continue
        target = private / "src" / name / (safe_name(sub.stem) + ".py")
        target.parent.mkdir(parents=True)
        target.write_bytes(data)
        os.chmod(target, 0o400)
        out.append((student, name, target, ""))
    return out


def _grade_command(snapshot: Path, out_json: Path, assignment, limits: Limits, visible_only):
    cmd = [sys.executable, "-m", "explorer.cli", "grade", str(snapshot), "--assignment",
           assignment, "--out", str(out_json), "--test-seconds", str(limits.test_seconds),
           "--total-seconds", str(limits.total_seconds), "--memory-mb", str(limits.memory_mb),
           "--import-seconds", str(limits.import_seconds)]
    if visible_only:
        cmd.append("--visible-only")
    return cmd


def _grade_process(snapshot: Path, out_json: Path, assignment, limits: Limits, visible_only):
    """Run ``explorer grade`` on one snapshot; (results dict or None, message)."""
    cmd = _grade_command(snapshot, out_json, assignment, limits, visible_only)
    budget = limits.total_seconds + 60.0
    try:
        proc = subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, timeout=budget, start_new_session=True,
                              env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
    except subprocess.TimeoutExpired:
        return None, (f"the grader's process for this submission did not finish within "
                      f"{budget:g} s and was stopped")
    if proc.returncode != 0:
        tail = proc.stderr.decode("utf-8", "replace").strip().splitlines()[-1:] or [""]
        if proc.returncode == UNAVAILABLE_EXIT:  # not graded (the machine or the grader)
            return unavailable_results(tail[0][:600]), f"NOT GRADED: {tail[0][:300]}"
        return None, (f"the grader's process for this submission ended with code "
                      f"{proc.returncode}: {tail[0][:300]}")
    try:
        return json.loads(out_json.read_text()), ""
    except (OSError, ValueError) as exc:
        return None, f"the grader's process wrote no readable results ({exc})"


def _csv_cell(value):
    """Spreadsheet-safe: a text cell never starts a formula."""
    if isinstance(value, str) and value[:1] in ("=", "+", "-", "@", "\t", "\r"):
        return "'" + value
    return value


def grade_folder(folder, assignment: str, out_dir, jobs: int | None = None,
                 limits: Limits | None = None, visible_only: bool = False,
                 progress=sys.stderr) -> list[dict]:
    """Grade every submission in ``folder``; writes ``out_dir/<student>/results.json`` (+ .md
    and artifacts/) and ``out_dir/summary.csv``. Returns the summary rows."""
    from explorer.sandbox import reap_orphans

    from .assignments import get
    from .grade import failed_results, write_atomic

    a = get(assignment)
    limits = limits or Limits()
    jobs = max(1, jobs or os.cpu_count() or 1)
    out_dir = Path(out_dir)
    subs = list_submissions(Path(folder))
    t0 = time.monotonic()
    private = Path(tempfile.mkdtemp(prefix="explorer-batch-"))
    os.chmod(private, 0o700)
    try:
        snaps = _snapshot(subs, assignment, private)
        done = {}

        def one(entry):
            student, name, snap, message = entry
            t = time.monotonic()
            if snap is None:
                return student, name, failed_results(assignment, message), message, 0.0
            res_json = private / "results" / name / "results.json"
            res_json.parent.mkdir(parents=True)
            results, message = _grade_process(snap, res_json, assignment, limits, visible_only)
            if results is None:
                results = failed_results(assignment, message + ": this submission scores 0 "
                                         "(please tell your TA).")
            return student, name, results, message, time.monotonic() - t

        if progress:
            progress.write(progress_line(0, len(snaps), 0.0))
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(one, e) for e in snaps]
            for fut in as_completed(futures):
                student, name, results, message, seconds = fut.result()
                done[name] = (student, results, message, seconds)
                if progress:
                    progress.write(progress_line(len(done), len(snaps), time.monotonic() - t0))
                    progress.flush()
        if progress:
            progress.write("\n")
        # Every grader process has ended; nothing of any sandbox may outlive them.
        orphans = reap_orphans()
        rows = _publish(a, done, private, out_dir, visible_only, orphans, write_atomic)
    finally:
        shutil.rmtree(private, ignore_errors=True)
    return rows


def _publish(a, done, private, out_dir, visible_only, orphans, write_atomic):
    tests = [t for t in a.tests if not visible_only or t.visibility == "visible"]
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in sorted(done):
        student, results, message, seconds = done[name]
        src = private / "results" / name
        dst = out_dir / name
        if dst.exists():
            shutil.rmtree(dst)
        if src.is_dir() and (src / "results.json").exists() and not message:
            shutil.copytree(src, dst, symlinks=False)
        else:
            dst.mkdir(parents=True)
            write_atomic(dst / "results.json", json.dumps(results, indent=1).encode())
            write_atomic(dst / "results.md", str(results.get("output", "")).encode())
        by_number = {t.get("number"): t for t in results.get("tests", [])}
        integrity = (results.get("extra_data") or {}).get("integrity") or {}
        verdict = integrity.get("verdict", "not graded")
        problems = [message] if message else []
        for t in results.get("tests", []):
            status = (t.get("extra_data") or {}).get("sandbox_status")
            if status and status != "ok":
                problems.append(f"{t.get('number')} {status}")
        graded = "score" in results          # a submission not graded has no score: ""
        row = {"student": student, "score": results["score"] if graded else "",
               "max_score": results.get("max_score", "") if graded else "",
               "percent": round(100 * results["score"] / (results.get("max_score") or 1), 1)
               if graded else "", "seconds": round(seconds, 2)}
        for t in tests:
            row[f"test {t.number}"] = by_number.get(t.number, {}).get("score",
                                                                      0.0 if graded else "")
        row["integrity"] = verdict + (": " + "; ".join(integrity.get("reasons", []))
                                      if verdict == "flagged" else "")
        row["problems"] = "; ".join(problems)
        rows.append(row)
    fields = (["student", "score", "max_score", "percent"] + [f"test {t.number}" for t in tests]
              + ["integrity", "problems", "seconds"])
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields)
    w.writeheader()
    w.writerows({k: _csv_cell(v) for k, v in r.items()} for r in rows)
    if orphans:
        print(f"explorer: {orphans} sandbox process(es) outlived their grader and were killed "
              f"before anything was published", file=sys.stderr)
    write_atomic(out_dir / "summary.csv", buf.getvalue().encode())
    return rows
