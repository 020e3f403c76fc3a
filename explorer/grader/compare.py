"""Buffer-by-buffer comparison, partial credit, symptoms and the worst pixel's story.

Scoring of one check (``score_check``): full points when EVERY relevant pixel is within the
buffer's tolerance (assignments.TOLERANCE); otherwise half the points times the share of relevant
pixels that are right — so any real bug costs at least half the check, and a mostly-right buffer
keeps up to the other half. Relevant pixels: those covered in the expected or the student's image
(all pixels for ``coverage``, ``face`` and ``mesh``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .assignments import buffer_kind, tolerance


@dataclass
class CheckResult:
    """One buffer compared. ``error`` (H, W) float: per-pixel largest channel error;
    ``wrong`` (H, W) bool: beyond tolerance; ``worst`` (x, y) of the largest error or None."""

    buffer: str
    points: float
    score: float
    passed: bool
    n_wrong: int
    n_relevant: int
    max_error: float
    worst: tuple | None
    symptom: str = ""

    @property
    def share_right(self) -> float:
        return 1.0 if self.n_relevant == 0 else 1.0 - self.n_wrong / self.n_relevant


def _error(name, exp, got):
    e = np.asarray(exp)
    g = np.asarray(got)
    if name == "color":
        diff = np.abs(e.astype(np.int32) - g.astype(np.int32))
    elif e.dtype.kind in "iub":
        diff = np.abs(e.astype(np.int64) - g.astype(np.int64))
    else:
        diff = np.abs(e.astype(np.float64) - g.astype(np.float64))
    return diff.max(axis=-1) if diff.ndim == 3 else diff


def compare(name, points, exp, got, relevant) -> tuple[CheckResult, np.ndarray]:
    """Compare buffer ``name`` (arrays of the same shape) over ``relevant`` (H, W) bool."""
    err = _error(name, exp, got).astype(np.float64)
    kind = buffer_kind(name)
    rel = np.ones(err.shape, dtype=bool) if kind in ("coverage", "face", "mesh") else relevant
    wrong = (err > tolerance(name)) & rel
    n_rel, n_wrong = int(rel.sum()), int(wrong.sum())
    worst = None
    if n_wrong:
        y, x = np.unravel_index(int(np.argmax(np.where(wrong, err, -1.0))), err.shape)
        worst = (int(x), int(y))
    passed = n_wrong == 0
    share = 1.0 if n_rel == 0 else 1.0 - n_wrong / n_rel
    score = points if passed else 0.5 * points * share
    return CheckResult(name, points, round(score, 4), passed, n_wrong, n_rel,
                       float(err[rel].max()) if n_rel else 0.0, worst), wrong


# ---------------------------------------------------------------------------------------------
def _lum(a):
    return np.asarray(a, dtype=np.float64).sum(axis=-1)


def symptom(name, exp, got, wrong, exp_buffers, got_buffers) -> str:
    """One or two sentences on what is visibly wrong with buffer ``name`` (Markdown)."""
    kind = buffer_kind(name)
    n = int(wrong.sum())
    if kind == "coverage":
        over = int(((got > exp) & wrong).sum())
        under = int(((got < exp) & wrong).sum())
        if got.sum() == 0:
            return ("No pixel is covered at all: no pixel centre passes your edge tests. Check "
                    "the sign of the edge function (inside is E > 0 for counter-clockwise "
                    "triangles) and the tie-rule test.")
        parts = []
        if over:
            parts.append(f"{over} pixel(s) receive MORE fragments than they should — pixel "
                         f"centres on an edge shared by two triangles are covered by both "
                         f"(double coverage: the tie rule is missing or owns too much)")
        if under:
            parts.append(f"{under} pixel(s) receive FEWER fragments than they should — holes "
                         f"(pixel centres on an edge covered by neither triangle, or an edge "
                         f"test that is too strict)")
        return "; ".join(parts) + "."
    if kind in ("face", "mesh"):
        what = "triangle" if kind == "face" else "object"
        gf = got_buffers.get("face")
        cov_ok = np.array_equal(got_buffers.get("coverage"), exp_buffers.get("coverage"))
        if gf is not None and (gf < 0).all() and (exp >= 0).any():
            return ("Nothing is visible" + (" although every fragment was generated (coverage "
                    "is right)" if cov_ok else "") + ": no fragment passes your depth test. The "
                    "depth buffer starts at 1.0 (the far plane); a test that keeps the FARTHER "
                    "fragment never passes.")
        gd, ed = got_buffers.get("depth"), exp_buffers.get("depth")
        if gd is not None and ed is not None:
            farther = int(((gd > ed + 1e-9) & wrong).sum())
            if farther > n / 2:
                return (f"At {n} pixel(s) a different {what} is visible, and at {farther} of "
                        f"them it is FARTHER from the eye than the expected one: the depth test "
                        f"keeps the wrong fragment.")
        return f"At {n} pixel(s) a different {what} is visible than expected."
    if kind == "depth":
        farther = int(((got > exp) & wrong).sum())
        bg = int(((got >= 1.0) & (exp < 1.0)).sum())
        if bg == n:
            return (f"{n} pixel(s) are background (depth 1.0) that should show a surface: no "
                    f"fragment passed the depth test there.")
        if farther > n / 2:
            return (f"{farther} of {n} wrong pixel(s) hold a FARTHER depth than expected: the "
                    f"farther fragment wins (is the depth test reversed?).")
        return f"{n} pixel(s) hold a different depth."
    if kind == "bary":
        s = got.sum(axis=-1)
        covered = got_buffers["face"] >= 0
        if covered.any() and np.abs(s[covered] - 1).max() > 1e-6:
            return (f"Your barycentrics do not sum to 1 (row sums from {s[covered].min():.3f} to "
                    f"{s[covered].max():.3f}): renormalise.")
        return (f"Barycentrics differ by up to {float(np.abs(got - exp).max()):.4f} at {n} "
                f"pixel(s) (they still sum to 1): the interpolation weights are not the "
                f"perspective-correct ones.")
    if kind in ("position", "normal"):
        return (f"Interpolated {kind}s differ at {n} pixel(s) — a consequence of the "
                f"barycentrics they are interpolated with.")
    if kind in ("ambient", "diffuse", "specular"):
        return _term_symptom(name, exp, got, wrong)
    if kind == "color":
        return (f"The final image differs at {n} pixel(s) by up to "
                f"{int(_error('color', exp, got).max())} levels (of 255).")
    return f"{n} pixel(s) differ."


def _term_symptom(name, exp, got, wrong) -> str:
    le, lg = _lum(exp), _lum(got)
    n = int(wrong.sum())
    parts = []
    neg = got.min(axis=-1) < -1e-9
    if neg.any():
        parts.append(f"negative values at {int(neg.sum())} pixel(s) (min {got.min():.3f}) — a "
                     f"light cannot take light away: is a max(0, ·) missing?")
    dark_exp, dark_got = le <= 1e-9, np.abs(lg) <= 1e-9
    lit_wrongly = int((dark_exp & ~dark_got & wrong).sum())
    dark_wrongly = int((~dark_exp & dark_got & wrong).sum())
    if lit_wrongly > 0.2 * n and dark_wrongly > 0.2 * n:
        parts.append(f"lit where it should be dark ({lit_wrongly} px) and dark where it should "
                     f"be lit ({dark_wrongly} px): the light seems to come from the opposite "
                     f"side — does l point from the surface TOWARDS the light?")
    elif lit_wrongly > 0.5 * n and not neg.any():
        parts.append(f"non-zero at {lit_wrongly} pixel(s) where it should be 0")
    if not parts:
        sel = wrong & ~dark_exp
        if sel.any():
            ratio = float(np.median(lg[sel] / le[sel]))
            if ratio > 1.02:
                parts.append(f"too bright: a median of {ratio:.2f}x the expected value where "
                             f"it differs")
            elif ratio < 0.98:
                parts.append(f"too dark: a median of {ratio:.2f}x the expected value where it "
                             f"differs")
        if buffer_kind(name) == "specular":
            a_exp, a_got = int((le > 1e-3).sum()), int((lg > 1e-3).sum())
            if a_exp and abs(a_got - a_exp) > 0.1 * a_exp:
                parts.append(f"the highlight covers {a_got} pixel(s) instead of {a_exp}")
    if not parts:
        parts.append(f"differs by up to {float(np.abs(got - exp).max()):.4f} at {n} pixel(s)")
    text = "; ".join(parts)
    return text[0].upper() + text[1:] + "."


# ---------------------------------------------------------------------------------------------
def fmt(v) -> str:
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return str(int(v))
    if isinstance(v, list) and v and all(isinstance(c, int) for c in v):
        return "(" + ", ".join(str(c) for c in v) + ")"
    try:
        a = np.asarray(v, dtype=float).ravel()
    except (TypeError, ValueError):
        return str(v)
    if a.size == 1:
        return f"{a[0]:.5f}"
    return "(" + ", ".join(f"{c:.4f}" for c in a) + ")"


def _differs(a, b) -> bool:
    try:
        x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        return x.shape != y.shape or bool(np.abs(x - y).max() > 1e-5)
    except (TypeError, ValueError):
        return a != b


def _row(label, e, g) -> str:
    mark = " ✗" if _differs(e, g) else ""
    return f"| {label} | {fmt(e)} | {fmt(g)}{mark} |"


def _get(d, *keys):
    for k in keys:
        if isinstance(d, dict):
            d = d.get(k)
        elif isinstance(d, list) and isinstance(k, int) and -len(d) <= k < len(d):
            d = d[k]
        else:
            return None
    return d


def story_table(exp: dict, got: dict | None, assignment: str) -> str:
    """Markdown table: the worst pixel's vectors and terms, expected versus got."""
    got = got if isinstance(got, dict) and "error" not in got else {}
    lines = ["| at this pixel | expected | got |", "|---|---|---|"]
    if assignment == "raster":
        ef, gf = exp.get("fragments") or [], got.get("fragments") or []
        lines.append(f"| fragments at this pixel | {len(ef)} | {len(gf) if got else '?'}"
                     f"{' ✗' if got and len(ef) != len(gf) else ''} |")
        for i in range(max(len(ef), len(gf))):
            e, g = _get(ef, i), _get(gf, i)
            es = f"face {e['face']}, depth {e['depth']:.6f}: {e['verdict']}" if e else "—"
            gs = (f"face {g.get('face')}, depth {fmt(g.get('depth'))}: {g.get('verdict')}"
                  if isinstance(g, dict) else "—")
            lines.append(f"| fragment {i + 1} | {es} | {gs} |")
        ev, gv = exp.get("visible") or {}, got.get("visible") or {}
        for key in ("face", "depth", "bary", "position", "normal"):
            if key in ev or key in gv:
                lines.append(_row(f"visible {key}", ev.get(key, "—"), gv.get(key, "—")))
    else:
        for s, esite in enumerate(exp.get("sites") or []):
            gsite = _get(got, "sites", s) or {}
            where = esite.get("site", f"site {s}")
            lines.append(f"| **{where}** | | |")
            for key in ("n", "v"):
                lines.append(_row(key, esite.get(key), gsite.get(key, "—")))
            for i, el in enumerate(esite.get("lights") or []):
                gl = _get(gsite, "lights", i) or {}
                tag = f"light {i} ({el.get('type', '')})"
                for key in ("l", "n.l", "h", "n.h", "r", "v.r", "diffuse", "specular"):
                    lines.append(_row(f"{tag}: {key}", el.get(key), gl.get(key, "—")))
    for key, e in (exp.get("terms") or {}).items():
        lines.append(_row(key, e, _get(got, "terms", key) or "—"))
    lines.append(_row("colour (linear)", exp.get("color"), got.get("color", "—")))
    lines.append(_row("8-bit RGB", exp.get("rgb8"), got.get("rgb8", "—")))
    return "\n".join(lines)
