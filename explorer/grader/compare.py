"""Buffer-by-buffer comparison, partial credit, symptoms and the worst pixel's story.

Scoring of one check (``compare``): full points when EVERY relevant pixel is within the
buffer's tolerance (assignments.TOLERANCE); otherwise, with ``credit="half"`` (the stage
assignments, whose checks each test one stage), half the points times the share of relevant
pixels that are right — so any real bug costs at least half the check, and a mostly-right buffer
keeps up to the other half; with ``credit="share"`` (the shader assignment, whose checks each
read one term of the student's one function) the points times the share of right pixels.
Relevant pixels: those covered in the expected or the student's image (all pixels for
``coverage``, ``face`` and ``mesh``).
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


def compare(name, points, exp, got, relevant, credit="half") -> tuple[CheckResult, np.ndarray]:
    """Compare buffer ``name`` (arrays of the same shape) over ``relevant`` (H, W) bool;
    ``credit``: "half" or "share" (see the module docstring)."""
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
    score = points if passed else (0.5 if credit == "half" else 1.0) * points * share
    return CheckResult(name, points, round(score, 4), passed, n_wrong, n_rel,
                       float(err[rel].max()) if n_rel else 0.0, worst), wrong


# ---------------------------------------------------------------------------------------------
def _lum(a):
    return np.asarray(a, dtype=np.float64).sum(axis=-1)


def _scale(exp, relevant=None) -> float:
    a = np.abs(np.asarray(exp, dtype=np.float64))
    if relevant is not None and a.ndim >= 2 and relevant.any():
        a = a[relevant]
    return float(a.max()) if a.size else 0.0


def symptom(name, exp, got, wrong, exp_buffers, got_buffers, stages=(), where=None) -> str:
    """One or two sentences on what is visibly wrong with buffer ``name`` (Markdown). Only
    what the evidence shows: a stage is named only if the test plugs the student's version of
    it in (``stages``); thresholds are relative to the expected buffer's own scale."""
    kind = buffer_kind(name)
    n = int(wrong.sum())
    stages = set(stages)
    mine_depth = "depth_test" in stages
    if kind == "coverage":
        return _coverage_symptom(exp, got, wrong)
    if kind in ("face", "mesh"):
        what = "triangle" if kind == "face" else "object"
        gf = got_buffers.get("face")
        cov_ok = np.array_equal(got_buffers.get("coverage"), exp_buffers.get("coverage"))
        if gf is not None and (gf < 0).all() and (exp >= 0).any():
            if mine_depth:
                return ("Nothing is visible" + (" although every fragment was generated "
                        "(coverage is right)" if cov_ok else "") + ": no fragment passes your "
                        "depth test. The depth buffer starts at 1.0 (the far plane); a test "
                        "that keeps the FARTHER fragment never passes.")
            return ("Nothing is visible: no fragment was generated (the engine's own depth "
                    "test is used in this test).")
        gd, ed = got_buffers.get("depth"), exp_buffers.get("depth")
        if mine_depth and gd is not None and ed is not None:
            farther = int(((gd > ed + 1e-9) & wrong).sum())
            equal = int(((np.abs(gd - ed) <= 1e-12) & wrong).sum())
            if farther > n / 2:
                return (f"At {n} pixel(s) a different {what} is visible, and at {farther} of "
                        f"them it is FARTHER from the eye than the expected one: your depth "
                        f"test keeps the wrong fragment.")
            if equal == n:
                return (f"At {n} pixel(s) a different {what} is visible at EXACTLY the same "
                        f"depth as the expected one: where two fragments tie, the one drawn "
                        f"first must stay (a strict test, `<`).")
        if not mine_depth and not cov_ok:
            return (f"At {n} pixel(s) a different {what} is visible than expected: the "
                    f"fragments your {', '.join(sorted(stages & {'edge_function', 'owns_edge'}))}"
                    f" generate differ (see `coverage`); the depth test is the engine's own "
                    f"here.")
        return f"At {n} pixel(s) a different {what} is visible than expected."
    if kind == "depth":
        farther = int(((got > exp) & wrong).sum())
        bg = int(((got >= 1.0) & (exp < 1.0)).sum())
        if bg == n:
            return (f"{n} pixel(s) are background (depth 1.0) that should show a surface: no "
                    f"fragment " + ("passed your depth test there." if mine_depth else
                                    "was generated there."))
        if farther > n / 2 and mine_depth:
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
        relevant = (exp_buffers["face"] >= 0) | (got_buffers["face"] >= 0)
        lit = None
        light = name[len(kind):]                    # "[i]" of "specular[i]"
        if kind == "specular" and f"diffuse{light}" in exp_buffers:
            lit = np.abs(np.asarray(exp_buffers[f"diffuse{light}"])).max(axis=-1) > 0
        return term_symptom(name, exp, got, wrong, relevant, where, lit=lit)
    if kind == "color":
        return (f"The final image differs at {n} pixel(s) by up to "
                f"{int(_error('color', exp, got).max())} levels (of 255).")
    return f"{n} pixel(s) differ."


def _coverage_symptom(exp, got, wrong) -> str:
    """Coverage: centres covered twice, covered that should not be, or left out — told apart,
    so a consistent tie rule that owns the wrong edges is not called double coverage."""
    if got.sum() == 0:
        return ("No pixel is covered at all: no pixel centre passes your edge tests "
                "(every E > 0, or E == 0 on an owned edge).")
    twice = int(((got > exp) & (got >= 2) & wrong).sum())
    extra = int(((got > exp) & (got < 2) & wrong).sum())
    holes = int(((got < exp) & wrong).sum())
    parts = []
    if twice:
        parts.append(f"{twice} pixel centre(s) are covered by TWO triangles — centres on an "
                     f"edge shared by two triangles covered by both (the tie rule is missing or "
                     f"owns too much)")
    if holes:
        parts.append(f"{holes} pixel centre(s) are covered by no triangle where one should "
                     f"cover them — holes (centres on an edge owned by neither, or an edge "
                     f"test that is too strict)")
    if extra:
        parts.append(f"{extra} pixel centre(s) are covered (once) where no triangle should "
                     f"cover them — centres on an edge the top-left rule does not own")
    if holes and extra and not twice:
        parts.append("none is covered twice: your tie rule is consistent (a shared edge goes "
                     "to exactly one triangle) but owns other edges than the top-left rule "
                     "(the left edges, dy < 0, and the top edges, dy == 0 and dx < 0)")
    return "; ".join(parts) + "."


def term_symptom(name, exp, got, wrong, relevant, where=None, lit=None,
                 opposite="the light seems to come from the opposite side — does l point "
                          "from the surface TOWARDS the light?") -> str:
    """One or two sentences on a wrong term buffer (any (H, W, 3) float term). ``lit``: the
    pixels the light reaches (n·l > 0), to tell a misplaced highlight from a missing gate;
    ``opposite``: what to say when the term is lit where it should be dark and vice versa."""
    # "Zero" and "negative" are judged against the expected buffer's own scale: a term the
    # engine computes as -7e-7 (rounding) is not a missing max(0, .).
    eps = max(tolerance(name), 1e-4 * _scale(exp, relevant))
    le, lg = _lum(exp), _lum(got)
    n = int(wrong.sum())
    parts = []
    if where and where.startswith("unlit["):
        lit = int((wrong & (np.abs(lg) > eps)).sum())
        return (f"A highlight at {lit} pixel(s) the light does not reach (n·l <= 0 there; "
                f"your term is up to {float(np.abs(got[wrong]).max()):.4f}): where the light is "
                f"behind the surface the specular term must be 0.")
    neg = (got.min(axis=-1) < -eps) & (exp.min(axis=-1) >= -eps) & relevant
    if neg.any():
        parts.append(f"negative values at {int(neg.sum())} pixel(s) (min "
                     f"{float(got[neg].min()):.3f}) where the expected term is not — a light "
                     f"cannot take light away: is a max(0, ·) missing?")
    dark_exp, dark_got = np.abs(le) <= eps, np.abs(lg) <= eps
    lit_wrongly = int((dark_exp & ~dark_got & wrong).sum())
    dark_wrongly = int((~dark_exp & dark_got & wrong).sum())
    if lit_wrongly > 0.2 * n and dark_wrongly > 0.2 * n:
        parts.append(f"lit where it should be dark ({lit_wrongly} px) and dark where it should "
                     f"be lit ({dark_wrongly} px): {opposite}")
    elif lit_wrongly > 0.5 * n and not neg.any():
        where_lit = ""
        if lit is not None:
            on_lit = int((dark_exp & ~dark_got & wrong & lit).sum())
            if on_lit > 0.5 * lit_wrongly:
                where_lit = (f", {on_lit} of them where the light DOES reach the surface "
                             f"(n·l > 0) but the expected highlight is 0: the highlight is in "
                             f"the wrong place — check how r (or h) is built")
        parts.append(f"non-zero at {lit_wrongly} pixel(s) where it should be 0{where_lit}")
    elif dark_wrongly == n and n:
        parts.append(f"zero at all {n} wrong pixel(s), where the expected term is not")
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
            thr = max(1e-3 * _scale(exp, relevant), tolerance(name))
            a_exp, a_got = int((le > thr).sum()), int((lg > thr).sum())
            if a_exp and abs(a_got - a_exp) > 0.1 * a_exp:
                parts.append(f"the highlight covers {a_got} pixel(s) instead of {a_exp}")
    if not parts:
        parts.append(f"differs by up to {float(np.abs(got - exp).max()):.4f} at {n} pixel(s)")
    text = "; ".join(parts)
    return text[0].upper() + text[1:] + ("" if text.endswith(("?", ".")) else ".")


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


