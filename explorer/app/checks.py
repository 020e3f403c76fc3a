"""Check questions: their answers are COMPUTED from the engine, never typed into the lesson.

``compute_answer(lesson, check) -> float`` renders the probe setups (see ``lessons.py``) and reads
the numbers the question asks about; ``grade(lesson, check, text)`` compares a student's answer
with it within the check's tolerance.
"""
from __future__ import annotations

import math
import re

import numpy as np

from pipeline import shade

from .lessons import Check, Lesson, LessonError
from .state import LessonState

#: Probes render at this size unless they say otherwise (answers do not depend on it).
PROBE_SIZE = 128


def probe_value(lesson: Lesson, probe: dict) -> float:
    """One number from the engine for ``probe`` (a validated probe dict)."""
    value = probe["value"]
    if value == "lobe":  # the engine's own x^n, at cos(angle)
        n = probe.get("n", lesson.setup.get("material", {}).get("n", 32.0))
        return lobe_value(probe["angle"], n)
    if value == "half_width":
        return half_width(probe["n"])
    setup = dict(probe["setup"])
    if "material" in setup:
        setup["material"] = {**lesson.setup.get("material", {}), **setup["material"]}
    setup.setdefault("size", PROBE_SIZE if "pixel" not in probe else lesson.setup["size"])
    state = LessonState.from_lesson(lesson, **setup)
    frame = _render(state, probe.get("shader"))
    base = re.sub(r"\[\d+\]$", "", value)
    ch = probe.get("channel", 0)
    if value == "max_coverage":
        return float(frame.coverage.max())
    if value == "visible_pixels":
        return float((frame.face >= 0).sum())
    if value == "shading_sites":
        return float(next(r.counts["sites"] for r in frame.stages if r.name == "lighting"))
    if base in ("n.l", "n.h", "v.r", "n.r", "fragments"):
        return _story_value(frame, probe)
    if base in ("ambient", "diffuse", "specular"):
        if value not in frame.terms:
            raise LessonError(f"probe: no term {value!r} (terms: {', '.join(frame.terms)})")
        img = frame.terms[value][..., ch]
    elif value == "color":
        img = frame.color[..., ch]
    elif value == "depth":
        img = frame.depth
    elif value == "face":
        img = frame.face.astype(float)
    elif value == "coverage":
        img = frame.coverage.astype(float)
    else:  # validated already
        raise LessonError(f"probe value {value!r} unknown")
    if "pixel" in probe:
        x, y = probe["pixel"]
        if not (0 <= x < frame.width and 0 <= y < frame.height):
            raise LessonError(f"probe pixel {x, y} outside the {frame.width}x{frame.height} image")
        return float(img[y, x])
    mask = frame.face >= 0
    if "faces" in probe:
        mask = np.isin(frame.face, probe["faces"])
    if not mask.any():
        raise LessonError(f"probe {value}: no pixel shows the selected faces")
    return float(img[mask].mean())


def _render(state, shader=None):
    if shader is None:
        return state.render()
    from explorer.shaders import load_preset
    from pipeline import render

    side = int(state.size)
    return render(state.scene, state.camera, mode=state.mode, size=(side, side),
                  specular=state.specular, shader=load_preset(shader))


def _story_value(frame, probe) -> float:
    value = probe["value"]
    x, y = probe["pixel"]
    story = frame.explain(x, y)
    if value == "fragments":
        return float(len(story.fragments))
    if not story.sites:
        raise LessonError(f"probe {value} at pixel {x, y}: the pixel has no shading site "
                          f"(background or unlit mode)")
    site = story.sites[0]
    light = site["lights"][probe.get("light", 0)]
    if value == "n.r":   # n·(2(n·l)n − l), from the vectors the story shows
        return float(np.dot(site["n"], light["r"]))
    return float(light[value])


def lobe_value(angle: float, n: float) -> float:
    """The engine's own max(0, cos angle)^n (``shade.power``), angle in degrees."""
    c = np.array([math.cos(math.radians(angle))])
    return float(shade.power(np.maximum(c, 0.0), float(n))[0])


def half_width(n: float) -> float:
    """The angle (degrees) where the engine's cos^n falls to one half (bisection on
    ``shade.power``; the lobe plot's dotted line)."""
    lo, hi = 0.0, 90.0
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if lobe_value(mid, n) > 0.5 else (lo, mid)
    return (lo + hi) / 2


def compute_answer(lesson: Lesson, check: Check) -> float:
    """The engine's answer to ``check``."""
    spec = check.answer
    if "probe" in spec:
        return probe_value(lesson, spec["probe"])
    num, den = (probe_value(lesson, p) for p in spec["ratio"])
    if den == 0:
        raise LessonError("check answer: the ratio's denominator is 0")
    return num / den


def parse_number(text: str) -> float:
    """A student's answer: a number, a fraction ``a/b``, or a percentage ``50%``."""
    t = text.strip().replace(",", ".")
    try:
        if t.endswith("%"):
            return float(t[:-1]) / 100
        if "/" in t:
            a, b = t.split("/", 1)
            return float(a) / float(b)
        return float(t)
    except (ValueError, ZeroDivisionError):
        raise ValueError(f"{text!r} is not a number (try 0.5, 1/2 or 50%)") from None


def grade(answer: float, check: Check, text: str) -> tuple[bool, str]:
    """(correct, message) for the student's ``text`` against the computed ``answer``."""
    try:
        x = parse_number(text)
    except ValueError as exc:
        return False, str(exc)
    if not math.isfinite(x):
        return False, "that is not a finite number"
    if abs(x - answer) <= check.tolerance:
        return True, f"Correct: the engine computes {answer:.4g}{check.unit}."
    hint = f" Hint: {check.hint}" if check.hint else ""
    return False, f"Not quite ({x:.4g}{check.unit}).{hint}"
