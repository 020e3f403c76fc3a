"""A catalogue of typical mistakes, written with the engine's own stages (trusted code).

When a check fails, the grader renders the test scene once per catalogued mistake of the
substituted stages (in its own process: this is not student code) and, if the student's buffer
equals the buffer that mistake produces, says so by name — "this is exactly what an
un-normalised h gives" — next to the measured symptom.

It relies only on the engine's public stage table (``pipeline.stages.DEFAULTS``); the few
vector helpers a mistake needs are written here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from pipeline.stages import DEFAULTS

_TINY = 1e-30  # bases below this give 0 for n > 0 (as the engine's power)


class _Shade:
    """The helpers the catalogue is written with (the lecture's definitions)."""

    light_vector = staticmethod(DEFAULTS["light_vector"])
    specular_blinn = staticmethod(DEFAULTS["specular_blinn"])
    specular_phong = staticmethod(DEFAULTS["specular_phong"])

    @staticmethod
    def power(x, n):
        """max(0, x)^n with 0^0 = 1 and cosines clamped to [0, 1]."""
        x = np.clip(np.asarray(x, dtype=float), 0, 1)
        if n == 0:
            return np.ones_like(x)
        out = np.zeros_like(x)
        big = x > _TINY
        out[big] = np.exp(n * np.log(x[big]))
        return out

    @staticmethod
    def half_vector(l, v):
        h = np.asarray(l) + np.asarray(v)
        length = np.linalg.norm(h, axis=-1, keepdims=True)
        return np.divide(h, length, out=np.zeros_like(h, dtype=float), where=length > 0)

    @staticmethod
    def reflect(n, l):
        return 2 * np.einsum("ij,ij->i", n, l)[:, None] * n - l


class _Raster:
    edge_function = staticmethod(DEFAULTS["edge_function"])

    @staticmethod
    def owns_edge(dx, dy, rule="top-left"):
        if rule == "top-left":
            return (dy < 0) | ((dy == 0) & (dx < 0))
        return (dy < 0) | ((dy == 0) & (dx > 0))


shade, rasterize = _Shade, _Raster


@dataclass(frozen=True)
class Mistake:
    """``overrides``: the stage functions that reproduce the mistake; ``explanation``:
    what went wrong and how to fix it (Markdown)."""

    name: str
    overrides: dict
    explanation: str
    #: {stage: wrapper(student_fn) -> fn, or the name of another of the student's stages to
    #: use in its place} undoing the mistake on the student's OWN function.
    #: Needed when the mistake's render is degenerate (nothing covered, a zero term), where
    #: many different bugs give the same buffers: the diagnosis is claimed only if undoing it
    #: on the student's function gives the expected result.
    undo: dict | None = None

    @property
    def stages(self) -> set:
        return set(self.overrides)


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _blinn_unnormalised(n, l, v, ks, color, I, shininess):
    s = np.where(_dot(n, l) > 0, shade.power(_dot(n, l + v), shininess), 0)
    return (ks * s)[:, None] * (np.asarray(color) * I)


def _blinn_half_sum(n, l, v, ks, color, I, shininess):
    s = np.where(_dot(n, l) > 0, shade.power(_dot(n, (l + v) / 2), shininess), 0)
    return (ks * s)[:, None] * (np.asarray(color) * I)


def _phong_plus_l(n, l, v, ks, color, I, shininess):
    r = 2 * _dot(n, l)[:, None] * n + l
    s = np.where(_dot(n, l) > 0, shade.power(_dot(v, r), shininess), 0)
    return (ks * s)[:, None] * (np.asarray(color) * I)


def _diffuse_unclamped(n, l, kd, color, I):
    return (kd * _dot(n, l))[:, None] * (np.asarray(color) * I)


def _light_away(P, light):
    return -np.asarray(shade.light_vector(P, light))


def _light_unnormalised(P, light):
    if hasattr(light, "direction"):
        return shade.light_vector(P, light)
    return np.asarray(light.position, dtype=P.dtype) - P


def _spec_ungated(model):
    def fn(n, l, v, ks, color, I, shininess):
        base = _dot(n, shade.half_vector(l, v)) if model == "blinn" else _dot(v, shade.reflect(n, l))
        return (ks * shade.power(base, shininess))[:, None] * (np.asarray(color) * I)
    return fn


def _spec_unclamped_power(model):
    def fn(n, l, v, ks, color, I, shininess):
        base = _dot(n, shade.half_vector(l, v)) if model == "blinn" else _dot(v, shade.reflect(n, l))
        s = np.where(_dot(n, l) > 0, np.abs(base) ** shininess, 0)
        return (ks * s)[:, None] * (np.asarray(color) * I)
    return fn


def _owns_all(dx, dy):
    return np.ones(np.broadcast(dx, dy).shape, dtype=bool)


def _owns_none(dx, dy):
    return np.zeros(np.broadcast(dx, dy).shape, dtype=bool)


def _owns_bottom_left(dx, dy):
    return rasterize.owns_edge(dx, dy, "bottom-left")


def _owns_bottom_right(dx, dy):
    return (dy > 0) | ((dy == 0) & (dx > 0))


def _edge_flipped(ax, ay, bx, by, px, py):
    return -rasterize.edge_function(ax, ay, bx, by, px, py)


def _no_perspective(lam, inv_w):
    return np.asarray(lam, dtype=float)


def _perspective_unnormalised(lam, inv_w):
    return lam * inv_w


def _depth_greater(z_new, z_old):
    return z_new > z_old


def _depth_not_strict(z_new, z_old):
    return z_new <= z_old


def _swapped_arguments(fn):
    def test(z_new, z_old):
        return fn(z_old, z_new)
    return test


def _negated(fn):
    def edge(*args):
        return -np.asarray(fn(*args))
    return edge


def _depth_always(z_new, z_old):
    return np.ones(np.shape(z_new), dtype=bool)


CATALOGUE: tuple[Mistake, ...] = (
    Mistake("h not normalised", {"specular_blinn": _blinn_unnormalised},
            "`h = l + v` has length up to 2, so `n·h` exceeds the cosine and the highlight is "
            "too large and too bright. Use `h = normalize(l + v)`."),
    Mistake("h = (l + v) / 2: halved, not normalised", {"specular_blinn": _blinn_half_sum},
            "`(l + v) / 2` points the right way but is shorter than 1 (its length is "
            "cos of half the angle between l and v), so `n·h` is too small and the highlight "
            "too dark and too narrow. Divide by the length instead: `h = normalize(l + v)`."),
    Mistake("r = 2(n·l)n + l: the reflection with the wrong sign of l",
            {"specular_phong": _phong_plus_l},
            "The reflection of l about n is `r = 2(n·l)n - l`; with `+ l` the highlight lands "
            "where the light does reach the surface but in the wrong place (your n·l gate is "
            "fine: r is the problem)."),
    Mistake("Phong computed where Blinn-Phong is asked for",
            {"specular_blinn": shade.specular_phong},
            "`specular_blinn` computes `max(0, v·r)^n` (Phong). Blinn-Phong uses the half vector: "
            "`max(0, n·h)^n` with `h = normalize(l + v)`. Are the two functions swapped?",
            undo={"specular_blinn": "specular_phong"}),
    Mistake("Blinn-Phong computed where Phong is asked for",
            {"specular_phong": shade.specular_blinn},
            "`specular_phong` computes `max(0, n·h)^n` (Blinn-Phong). Phong reflects l: "
            "`r = 2(n·l)n - l`, then `max(0, v·r)^n`. Are the two functions swapped?",
            undo={"specular_phong": "specular_blinn"}),
    Mistake("diffuse without max(0, n·l)", {"diffuse": _diffuse_unclamped},
            "Where the surface faces away from the light `n·l < 0` and your diffuse term goes "
            "negative (it darkens the ambient light). Lambert's law is `k_d I C max(0, n·l)`."),
    Mistake("l points away from the light", {"light_vector": _light_away},
            "l must point from the surface point TOWARDS the light: `l = -direction` for a "
            "directional light (its direction is the way the light travels) and "
            "`l = normalize(position - P)` for a point light."),
    Mistake("l not normalised (point light)", {"light_vector": _light_unnormalised},
            "For a point light `position - P` must be divided by its length."),
    Mistake("Blinn-Phong specular not gated by n·l > 0",
            {"specular_blinn": _spec_ungated("blinn")},
            "A light behind the surface (`n·l <= 0`) must not produce a highlight."),
    Mistake("Phong specular not gated by n·l > 0", {"specular_phong": _spec_ungated("phong")},
            "A light behind the surface (`n·l <= 0`) must not produce a highlight."),
    Mistake("Phong specular without max(0, v·r)", {"specular_phong": _spec_unclamped_power("phong")},
            "Clamp the cosine before the power: `max(0, v·r)^n` (a negative cosine raised to an "
            "even power is positive)."),
    Mistake("no tie rule: a triangle owns every edge", {"owns_edge": _owns_all},
            "A pixel centre exactly on an edge shared by two triangles is covered by BOTH. "
            "The tie rule must give it to exactly one: own only left edges (`dy < 0`) and top "
            "edges (`dy == 0 and dx < 0`)."),
    Mistake("no tie rule: no triangle owns any edge", {"owns_edge": _owns_none},
            "A pixel centre exactly on a shared edge is covered by NEITHER triangle: holes "
            "along shared edges. Own left edges (`dy < 0`) and top edges (`dy == 0 and dx < 0`)."),
    Mistake("bottom-left tie rule instead of top-left", {"owns_edge": _owns_bottom_left},
            "Your rule owns bottom edges (`dy == 0 and dx > 0`); the assignment asks for the "
            "top-left rule: top edges are horizontal with `dx < 0`."),
    Mistake("bottom-right tie rule instead of top-left", {"owns_edge": _owns_bottom_right},
            "Your rule is consistent — every centre on a shared edge goes to exactly one "
            "triangle — but it owns the right and bottom edges (`dy > 0`, or `dy == 0 and dx > "
            "0`); the assignment asks for the top-left rule: left edges (`dy < 0`) and top "
            "edges (`dy == 0 and dx < 0`)."),
    Mistake("edge function with the wrong sign", {"edge_function": _edge_flipped},
            "`E = (b.x - a.x)(p.y - a.y) - (b.y - a.y)(p.x - a.x)` is positive to the LEFT of "
            "a -> b; with the opposite sign no pixel of a counter-clockwise triangle is inside "
            "(negating your edge function gives the right coverage).",
            undo={"edge_function": _negated}),
    Mistake("no perspective correction", {"perspective_barycentrics": _no_perspective},
            "Screen-space barycentrics are not the 3-D ones under perspective. Divide by w: "
            "`q_k = lam_k / w_k` (i.e. `lam * inv_w`), then renormalise `q / sum(q)`."),
    Mistake("perspective barycentrics not renormalised",
            {"perspective_barycentrics": _perspective_unnormalised},
            "`lam * inv_w` must be divided by its row sum so the barycentrics sum to 1."),
    Mistake("depth test reversed (z_new > z_old)", {"depth_test": _depth_greater},
            "Window depth grows AWAY from the eye (0 = near plane) and the buffer starts at 1.0 "
            "(far). A fragment passes when it is NEARER: `z_new < z_old`. With `>` no fragment "
            "ever beats the cleared buffer (your test with its arguments swapped is right).",
            undo={"depth_test": _swapped_arguments}),
    Mistake("depth test not strict (z_new <= z_old)", {"depth_test": _depth_not_strict},
            "Where two fragments have exactly the same depth (coplanar surfaces), `<=` lets the "
            "LATER one overwrite the pixel; the assignment's test is strict, `z_new < z_old`, "
            "so the first one drawn stays."),
    Mistake("depth test always passes", {"depth_test": _depth_always},
            "Every fragment overwrites the pixel, so the last one drawn wins, not the nearest: "
            "`z_new < z_old`."),
)


def candidates(stages) -> list[Mistake]:
    """The catalogued mistakes that only involve ``stages`` (names)."""
    stages = set(stages)
    return [m for m in CATALOGUE if m.stages <= stages]


def first_explained(mistakes, *, reproduce: Callable, like_got: Callable,
                    changes_nothing: Callable, degenerate: Callable, undone: Callable,
                    fixed: Callable):
    """The first of ``mistakes`` that the evidence shows the student made, or None — the one
    rule of every assignment's diagnosis:

    - a mistake with a trusted render (``overrides``; ``reproduce(m)`` gives its buffers, or
      raises where it does not apply) must reproduce the student's buffers (``like_got``) and
      change something the student got wrong (not ``changes_nothing``);
    - where that render is ``degenerate`` (nothing covered, a term zero everywhere: many bugs
      look alike there), or the mistake has none, it is claimed only if undoing it on the
      student's OWN function (``undone(m)``: its buffers, None if that render failed) gives the
      expected result (``fixed``)."""
    for m in mistakes:
        if m.overrides:
            try:
                b = reproduce(m)
            except Exception:  # noqa: BLE001 — a catalogue entry that does not apply here
                continue
            if not like_got(b) or changes_nothing(b):
                continue
            if not degenerate(b):
                return m
        if not m.undo:
            continue
        u = undone(m)
        if u is not None and fixed(u):
            return m
    return None
