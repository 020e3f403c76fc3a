"""The worst pixel's story, expected versus the student's — told from the student's OWN data.

The expected column is the engine's ``Frame.explain``. The student's column is never a
re-evaluation of their functions at one point (a function can behave differently on one row
than on the whole array): it is read from what the student's render really produced —

- the student's Frame buffers at that pixel (coverage, visible face, depth, barycentrics,
  position, normal, every term, the colour);
- at each shading site, the row of the values the student's functions RETURNED during the
  render: ``l`` from their ``light_vector`` (the row whose P is the site's P), n·l from it, the
  diffuse and specular terms from their ``diffuse`` / ``specular_*`` (the row whose n, l (, v)
  are the site's). ``h`` and ``r`` are computed inside the student's specular function, where
  the grader cannot see them: their rows show the expected values only (a column "made from
  your l" would show the lecture's formula, not the student's, and hide a wrong r).
"""
from __future__ import annotations

import numpy as np

from .compare import fmt


def _differs(a, b) -> bool:
    try:
        x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        return x.shape != y.shape or bool(np.abs(x - y).max() > 1e-5)
    except (TypeError, ValueError):
        return a != b


def _cell(label, e, g, compare=True) -> str:
    missing = isinstance(g, str) and g == "—"
    mark = " ✗" if compare and not missing and _differs(e, g) else ""
    return f"| {label} | {fmt(e)} | {g if missing else fmt(g)}{mark} |"


def _find_row(arr, target, tol=1e-9):
    """Index of the row of ``arr`` (K, d) equal to ``target`` (d,), or None; a (d,) array is
    the same for every row (index -1)."""
    try:
        a = np.asarray(arr, dtype=float)
        t = np.asarray(target, dtype=float).ravel()
    except (TypeError, ValueError):
        return None
    if a.ndim == 1 and a.shape == t.shape:
        return -1 if np.abs(a - t).max() <= tol * (1 + np.abs(t).max()) else None
    if a.ndim != 2 or a.shape[1] != t.size or len(a) == 0:
        return None
    d = np.abs(a - t).max(axis=1)
    i = int(np.argmin(d))
    return i if d[i] <= tol * (1 + float(np.abs(t).max())) else None


def _take(out, i):
    a = np.asarray(out, dtype=float)
    if i == -1 or a.ndim == 1:
        return a
    return a[i] if a.ndim >= 2 and -len(a) <= i < len(a) else None


def _lights_in_order(calls):
    """The distinct light records the student's light_vector was called with, in order."""
    seen = []
    for name, args, _ in calls:
        if name == "light_vector" and len(args) > 1 and not any(args[1] == s for s in seen):
            seen.append(args[1])
    return seen


def _student_l(calls, light, P):
    for name, args, out in calls:
        if name == "light_vector" and len(args) > 1 and args[1] == light:
            i = _find_row(args[0], P)
            if i is not None:
                return _take(out, i)
    return None


def _student_term(calls, names, vectors):
    """The row of the result of a call of one of ``names`` whose leading vector arguments equal
    ``vectors`` (n, l (, v))."""
    for name, args, out in calls:
        if name not in names or len(args) < len(vectors):
            continue
        rows = [_find_row(args[k], vec) for k, vec in enumerate(vectors)]
        if all(r is not None for r in rows):
            r = next((r for r in rows if r != -1), -1)
            return _take(out, r)
    return None


def story_table(exp: dict, oc, x: int, y: int, assignment: str) -> str:
    """Markdown table of pixel (x, y): the engine's story versus the student's own data."""
    run = getattr(oc, "run", None)
    frame = run.frame if run is not None else None
    lines = ["| at this pixel | expected | yours |", "|---|---|---|"]
    if frame is None:
        lines.append("| (your render did not finish) | | |")
        return "\n".join(lines)
    face = int(np.asarray(frame.face)[y, x])
    if assignment == "raster":
        ef = exp.get("fragments") or []
        n_exp = sum(1 for f in ef if "culled" not in f.get("verdict", ""))
        n_got = int(np.asarray(frame.coverage)[y, x])
        lines.append(_cell("fragments covering this pixel", n_exp, n_got))
        for i, e in enumerate(ef):
            lines.append(f"| expected fragment {i + 1} | face {e['face']}, depth "
                         f"{e['depth']:.6f}: {e['verdict']} | |")
        ev = exp.get("visible") or {}
        gv = {}
        if face >= 0:
            gv = {"face": face, "depth": float(np.asarray(frame.depth)[y, x]),
                  "bary": np.asarray(frame.bary)[y, x], "position":
                  np.asarray(frame.position)[y, x], "normal": np.asarray(frame.normal)[y, x]}
        for key in ("face", "depth", "bary", "position", "normal"):
            if key in ev or key in gv:
                lines.append(_cell(f"visible {key}", ev.get(key, "—"), gv.get(key, "—")))
    else:
        calls = run.calls
        lights = _lights_in_order(calls)
        spec_names = ("specular_blinn", "specular_phong")
        for s, site in enumerate(exp.get("sites") or []):
            where = site.get("site", f"site {s}")
            lines.append(f"| **{where}** | | |")
            P, n, v = (np.asarray(site.get(k), dtype=float) for k in ("P", "n", "v"))
            lines.append(_cell("n (given to your functions)", site.get("n"), site.get("n"),
                               compare=False))
            lines.append(_cell("v (given)", site.get("v"), site.get("v"), compare=False))
            for i, el in enumerate(site.get("lights") or []):
                tag = f"light {i} ({el.get('type', '')})"
                light = lights[i] if i < len(lights) else None
                gl = _student_l(calls, light, P) if light is not None else None
                got = {}
                if gl is not None:
                    got["l"] = gl
                    got["n.l"] = float(np.dot(n, gl))
                    d = _student_term(calls, ("diffuse",), (n, gl))
                    sp = _student_term(calls, spec_names, (n, gl, v))
                    if d is not None:
                        got["diffuse"] = d
                    if sp is not None:
                        got["specular"] = sp
                for key in ("l", "n.l", "h", "n.h", "r", "v.r", "diffuse", "specular"):
                    if key in ("h", "n.h", "r", "v.r"):   # inside the student's function
                        lines.append(f"| {tag}: {key} | {fmt(el.get(key))} | (inside your "
                                     f"specular function: not seen) |")
                        continue
                    lines.append(_cell(f"{tag}: {key}", el.get(key), got.get(key, "—")))
    terms = getattr(frame, "terms", {})
    for key, e in (exp.get("terms") or {}).items():
        try:
            g = np.asarray(terms[key])[y, x]
        except (KeyError, IndexError, TypeError):
            g = "—"
        lines.append(_cell(f"{key} (your buffer)", e, g))
    lines.append(_cell("colour (linear, your buffer)", exp.get("color"),
                       np.asarray(frame.color)[y, x]))
    lines.append(_cell("8-bit RGB", exp.get("rgb8"), [int(c) for c in frame.rgb8()[y, x]]))
    return "\n".join(lines)
