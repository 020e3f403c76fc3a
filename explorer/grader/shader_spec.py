"""The ``shader`` homework's specification, its terms, and the mistakes the grader can name.

    band_i = min(floor(3 max(0, n·l_i)) / 2, 1)          (levels 0, 1/2, 1)
    rim    = (1 - max(0, n·v))^2
    L      = k_a I_a C  +  sum_i k_d I_i C band_i  +  k_s rim C_s

``spec_fragment`` is the grader's own, trusted implementation (it runs in the grader's process
only; the student's starter, ``starters/shader.py``, states the same formula).

**Terms.** The student writes ONE function, so each term is read from that function on inputs
where the other terms vanish by the specification's own physics — never by its coefficients, so
a student who mixes up k_d and k_s loses only the term that is wrong (``term_value``):

    ambient   every light off and every vector equal to n (n·v = n·l = 1: no rim)
    rim       every light off, minus the ambient reading
    band[i]   light i alone on (the others off, all still in s.lights), minus every light off
    sum       the sites as the engine gives them

A light is off when its I is 0 — or, for a function that does not respond to I at all (the
light's I left out), when it is turned away (l = -n). The expected term is the specification
read the same way. The sum is capped at 1 at the sites on both sides (``capped``): the output
stage clamps what is above 1, so a student may clamp too — also per vertex, where clamping
before the interpolation is not the same as after it; the terms are read without a cap, and
the pixels whose specified colour exceeds 1 (``over_fragment``), where a clamped function's
readings differ, are not used for them.

**Mistakes.** ``TERM_MISTAKES[term]`` lists, per term, the mistakes the feedback may name. Each
is a ``mistakes.Mistake`` whose ``undo`` undoes it on the student's OWN function: on its inputs,
``{"fragment": wrapper(f) -> f'}`` (l negated back, n·v set to what a missing clamp would have
made it, ...), or on the term read from it, ``{"term": fix(value, sites) -> value}`` (a band
scaled back from /3 to /2, a missing factor multiplied in, ...). A mistake is claimed only where
that gives the expected term (``mistakes.first_explained``). The undo changes only the inputs of
renders made AFTER all of the student's graded renders, so what it may reveal of the
specification cannot change a score.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .mistakes import Mistake

BANDS = 3
RIM_POWER = 2.0
#: Distance of 3 n·l to a band edge within which a site is not graded (see shader_hw.py).
EDGE = 1e-6


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def band_of(nl):
    """The specification's band of n·l: min(floor(3 max(0, n·l)) / 2, 1)."""
    return np.minimum(np.floor(BANDS * np.maximum(nl, 0)) / (BANDS - 1), 1.0)


def spec_fragment(s):
    """The specification (trusted: runs in the grader's process only)."""
    m = s.material
    C, Cs = np.asarray(m.color, float), np.asarray(m.specular_color, float)
    rgb = np.zeros_like(s.P) + m.ka * np.asarray(s.ambient) * C
    for light in s.lights:
        rgb += m.kd * band_of(_dot(s.n, light.l))[:, None] * C * light.I
    rim = (1 - np.maximum(_dot(s.n, s.v), 0)) ** RIM_POWER
    return rgb + m.ks * rim[:, None] * Cs


spec_fragment.__name__ = "specification"   # as the pixel stories in the feedback name it


def edge_fragment(s):
    """1 at the sites within EDGE of a band edge of any light, else 0 (as RGB)."""
    near = np.zeros(len(s.P), dtype=bool)
    for light in s.lights:
        x = BANDS * np.maximum(_dot(s.n, light.l), 0)
        k = np.round(x)
        near |= (np.abs(x - k) < EDGE) & (k >= 1) & (k <= BANDS - 1)
    return np.repeat(near[:, None].astype(float), 3, axis=1)


def over_fragment(s):
    """1 at the sites whose specified colour exceeds 1 in a channel (the output stage clamps
    it), else 0 (as RGB)."""
    return np.repeat((spec_fragment(s) > 1.0).any(axis=1)[:, None].astype(float), 3, axis=1)


def away_fragment(s):
    """1 at the sites turned away from the eye (n·v < 0), else 0 (as RGB)."""
    return np.repeat((_dot(s.n, s.v) < 0)[:, None].astype(float), 3, axis=1)


# -- terms: read from any shader on inputs that leave one term ----------------------------------
def _off(s, keep=None, away=False):
    """Every light but light ``keep`` off: I = 0 (and, ``away``, l = h = r = -n); all of them
    still in s.lights."""
    def off(L):
        L = replace(L, I=np.zeros_like(np.asarray(L.I)))
        return replace(L, l=-s.n, h=-s.n, r=-s.n) if away else L
    return replace(s, lights=tuple(L if j == keep else off(L) for j, L in enumerate(s.lights)))


def _facing(s, away=False):
    """Every light off and every vector along n (n·l = n·v = n·h = 1, or -1 for turned-away
    lights; P = -n, so a v made from -P is n too): what is left is the ambient term."""
    n = -s.n if away else s.n
    lights = tuple(replace(L, l=n, h=n, r=n, I=np.zeros_like(np.asarray(L.I)))
                   for L in s.lights)
    return replace(s, P=-s.n, v=s.n, lights=lights)


def _ignores_I(F, s) -> bool:
    """Does ``F`` give the same colours with every light's I set to 0 (it does not use I)?"""
    if not s.lights:
        return False
    a, b = np.asarray(F(s)), np.asarray(F(_off(s)))
    return a.shape == b.shape and bool(np.array_equal(a, b))


def term_value(term: str, F, s):
    """The term ``term`` ("ambient", "band[i]", "rim", "sum") of the shader ``F`` at the sites
    ``s``, read from it as the module docstring says (the sum capped at 1)."""
    if term == "sum":
        return capped(F(s))
    away = _ignores_I(F, s)
    if term == "ambient":
        return F(_facing(s, away))
    if term == "rim":
        return _minus(F(_off(s, away=away)), F(_facing(s, away)))
    if term.startswith("band["):
        return _minus(F(_off(s, int(term[5:-1]), away)), F(_off(s, away=away)))
    raise ValueError(f"no term {term!r}")


def term_sites(term: str, s):
    """The sites a term is read at (what a fix of the term's value looks at)."""
    if term.startswith("band["):
        return _off(s, int(term[5:-1]))
    return _off(s) if term == "rim" else s


def _minus(a, b):
    try:
        return np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    except (TypeError, ValueError):  # not arrays of numbers: the engine names what it got
        return a if not isinstance(a, np.ndarray) else b


def capped(out):
    """A shader's output with every value above 1 made 1 (what the output stage would show);
    anything that is not an array of numbers is passed on for the engine to refuse."""
    try:
        a = np.asarray(out, dtype=np.float64)
    except (TypeError, ValueError):
        return out
    return np.minimum(a, 1.0)


def term_kind(name: str) -> str:
    return name.split("[")[0]


# -- undoing a mistake on the student's function ------------------------------------------------
def _lights(s, **change):
    """``s`` with every light's vectors changed: change[name](light) -> new array."""
    return replace(s, lights=tuple(replace(L, **{k: fn(L) for k, fn in change.items()})
                                   for L in s.lights))


def _with_nl(target):
    """Inputs whose n·l is target(n·l) (l moved along n; only n·l matters to the bands)."""
    def inputs(s):
        def l(L):
            nl = _dot(s.n, L.l)
            return L.l + (target(nl) - nl)[:, None] * s.n
        return _lights(s, l=l)
    return inputs


def _with_nv(target):
    """Inputs whose n·v is target(n·v) (v moved along n; only n·v matters to the rim)."""
    def inputs(s):
        nv = _dot(s.n, s.v)
        return replace(s, v=s.v + (target(nv) - nv)[:, None] * s.n)
    return inputs


def on_inputs(change):
    """Undo by the inputs: f' = f(change(s))."""
    return {"fragment": lambda f: lambda s: f(change(s))}


def on_term(fix):
    """Undo on the term read from the student's function: value' = fix(value, sites)."""
    return {"term": fix}


def _lit(s):
    """The one light that is not dark (a band's sites, ``term_sites``)."""
    return next((L for L in s.lights if np.any(np.asarray(L.I))), s.lights[0])


def _kdIC(s):
    """k_d I C of the band probe's light, (K, 3) or (3,)."""
    m = s.material
    return m.kd * np.asarray(m.color, float) * np.asarray(_lit(s).I)


def _top_band_capped(out, s):
    """The output with every site whose band is exactly 3/2 (in every channel) given band 1."""
    full = np.broadcast_to(_kdIC(s), out.shape)
    ratio = np.divide(out, full, out=np.full(out.shape, np.nan), where=full > 0)
    top = np.all(np.isnan(ratio) | (np.abs(ratio - 1.5) < 1e-9), axis=1) & np.any(full > 0, 1)
    return np.where(top[:, None], full, out)


def _thirds_to_halves(out, s):
    """Bands of levels 1/3 and 2/3 made 1/2 and 1 (a band already at 1 stays)."""
    full = np.broadcast_to(_kdIC(s), out.shape)
    ratio = np.divide(out, full, out=np.zeros(out.shape), where=full > 0)
    return np.where(np.abs(ratio - 1.0) < 1e-9, out, 1.5 * out)


def _recolour(out, s):
    """An ambient in C_s recoloured to C (channels where C_s is 0 stay)."""
    C, Cs = np.asarray(s.material.color, float), np.asarray(s.material.specular_color, float)
    return out * np.divide(C, Cs, out=np.ones(3), where=Cs > 0)


def _first(s):
    """``s`` with the band probe's light moved to the front of s.lights."""
    lit = _lit(s)
    return replace(s, lights=(lit,) + tuple(L for L in s.lights if L is not lit))


def superpose(f):
    """The student's function one light at a time, added up: sum_i f(light i alone) minus
    (N - 1) times f with every light dark (which keeps the ambient and the rim once)."""
    def fragment(s):
        if len(s.lights) < 2:
            return f(s)
        dark = _off(s)
        total = sum(np.asarray(f(replace(s, lights=(L,))), dtype=float) for L in s.lights)
        return total - (len(s.lights) - 1) * np.asarray(f(dark), dtype=float)
    return fragment


def variant(band=None, ambient=None, first_light=False):
    """The specification with one mistake (trusted: the grader's reproduction of what a student
    would compute): ``band(s, light) -> (K,)`` the band factor instead of band_of(n·l), and
    k_d I C around it unless it returns an RGB (K, 3) term itself; ``ambient(s) -> (3,)``;
    ``first_light``: s.lights[0] only."""
    def fragment(s):
        m = s.material
        C, Cs = np.asarray(m.color, float), np.asarray(m.specular_color, float)
        amb = ambient(s) if ambient else m.ka * np.asarray(s.ambient) * C
        rgb = np.zeros_like(s.P) + amb
        for light in (s.lights[:1] if first_light else s.lights):
            b = band(s, light) if band else band_of(_dot(s.n, light.l))
            rgb += b if np.ndim(b) == 2 else m.kd * b[:, None] * C * light.I
        rim = (1 - np.maximum(_dot(s.n, s.v), 0)) ** RIM_POWER
        return rgb + m.ks * rim[:, None] * Cs
    return fragment


def _nl(s, light):
    return _dot(s.n, light.l)


def band_of_summed_light(s):
    """The specification with ONE band of the summed lighting, band(sum_i I_i max(0, n·l_i))
    per channel, instead of the sum of the lights' bands (trusted)."""
    m = s.material
    C, Cs = np.asarray(m.color, float), np.asarray(m.specular_color, float)
    light = np.zeros_like(s.P)
    for L in s.lights:
        light += np.maximum(_nl(s, L), 0)[:, None] * L.I
    rim = (1 - np.maximum(_dot(s.n, s.v), 0)) ** RIM_POWER
    return (m.ka * np.asarray(s.ambient) * C + m.kd * band_of(light) * C
            + m.ks * rim[:, None] * Cs)


def _white(s):
    """The lights that are on made white (I = 1); the others stay off."""
    return replace(s, lights=tuple(replace(L, I=np.ones_like(np.asarray(L.I)))
                                   if np.any(np.asarray(L.I)) else L for L in s.lights))


#: The student's function evaluated one site at a time (a helper in the child, ``ROWWISE``).
ROWWISE_ENTRY = "__grader_rowwise__"
ROWWISE = Mistake(
    "the colour of a site depends on the other sites",
    {}, "Evaluated one site at a time, your function gives the expected result; on the whole "
    "array it does not. Something takes all the sites together: `np.linalg.norm(a)` without "
    "`axis=1` (the norm of the whole array, not of each row), `a.max()` or `a.sum()` over every "
    "site, ... Work row by row: `np.linalg.norm(a, axis=1, keepdims=True)`, `np.sum(a * b, "
    "axis=1)`.", undo={"fragment": ROWWISE_ENTRY})

_HALF = 1.0 / (2 * BANDS)

TERM_MISTAKES = {
    "band": (
        Mistake("l points away from the light",
                {"fragment": variant(band=lambda s, L: band_of(-_nl(s, L)))},
                "Your bands light the side turned AWAY from the light: s.lights[i].l already "
                "points from the surface towards the light — use it as it is (no minus sign).",
                undo=on_inputs(lambda s: _lights(s, l=lambda L: -L.l))),
        Mistake("no max(0, n·l) before the bands",
                {"fragment": variant(band=lambda s, L: np.minimum(np.floor(3 * _nl(s, L)) / 2,
                                                                  1.0))},
                "Without the clamp the side turned away from the light gets negative bands "
                "(floor of a negative number) and goes darker than the ambient. Clamp n·l at 0 "
                "first: `np.maximum(n·l, 0)`.",
                undo=on_term(lambda out, s: np.maximum(out, 0.0))),
        Mistake("only the first light", {"fragment": variant(first_light=True)},
                "The bands are a sum over ALL lights in s.lights: loop over them and add each "
                "light's band; yours uses s.lights[0] only (moved to the front, every light "
                "gives its band).", undo=on_inputs(_first)),
        Mistake("no min(·, 1): the top band is 3/2",
                {"fragment": variant(band=lambda s, L: np.floor(
                    3 * np.maximum(_nl(s, L), 0)) / 2)},
                "Where n·l = 1 (the surface faces the light square on) floor(3 n·l) / 2 is 3/2: "
                "the specification caps the band at 1, `np.minimum(band, 1)`.",
                undo=on_term(_top_band_capped)),
        Mistake("bands divided by 3 instead of 2",
                {"fragment": variant(band=lambda s, L: np.floor(
                    3 * np.maximum(_nl(s, L), 0)) / 3)},
                "The levels are 0, 1/2 and 1: floor(3 n·l) / 2 (capped at 1). Dividing by 3 "
                "gives 0, 1/3, 2/3 — every lit band too dark.",
                undo=on_term(_thirds_to_halves)),
        Mistake("round instead of floor",
                {"fragment": variant(band=lambda s, L: np.minimum(np.round(
                    3 * np.maximum(_nl(s, L), 0)) / 2, 1.0))},
                "The bands are floor(3 n·l) / 2: rounding moves every band edge half a band "
                "earlier (a band starts at n·l = 1/6 instead of 1/3).",
                undo=on_inputs(_with_nl(lambda nl: nl - _HALF))),
        Mistake("smooth diffuse instead of bands",
                {"fragment": variant(band=lambda s, L: np.maximum(_nl(s, L), 0))},
                "This is Lambert's max(0, n·l), not the quantised bands "
                "min(floor(3 max(0, n·l)) / 2, 1).",
                undo=on_inputs(_with_nl(band_of))),
        Mistake("one band of the summed lighting", {"fragment": band_of_summed_light},
                "Each light has its own band, computed from its own n·l, and the bands are "
                "added, scaled by each light's I: sum_i k_d I_i C band(n·l_i). Yours takes one "
                "band of the lighting summed over the lights (I inside the floor).",
                undo={"fragment": lambda f: lambda s: f(_white(s)),
                      "term": lambda out, s: out * np.asarray(_lit(s).I)}),
        Mistake("the light's I left out",
                {"fragment": variant(band=lambda s, L: s.material.kd * band_of(_nl(s, L))[
                    :, None] * np.asarray(s.material.color, float))},
                "Each light's band is scaled by its colour x intensity, light.I (an RGB array: "
                "multiply it in, `* light.I`).",
                undo=on_term(lambda out, s: out * np.asarray(_lit(s).I))),
        Mistake("k_d left out",
                {"fragment": variant(band=lambda s, L: band_of(_nl(s, L))[:, None] * np.asarray(
                    s.material.color, float) * L.I)},
                "The bands are scaled by the material's diffuse coefficient: "
                "`s.material.kd * band * C * I`.",
                undo=on_term(lambda out, s: out * s.material.kd)),
    ),
    "rim": (
        Mistake("the rim only where a light reaches", {},
                "The rim depends on n·v alone: it lights the silhouette whatever the lights "
                "do. Yours is gated by the light (n·l > 0, or the band).",
                undo=on_inputs(lambda s: _lights(s, l=lambda L: s.n))),
        Mistake("the rim from n·l instead of n·v", {},
                "The rim depends on the eye, not on the lights: (1 - max(0, n·v))^2 with "
                "v = s.v. Yours uses a light's l.",
                undo=on_inputs(lambda s: _lights(s, l=lambda L: s.v))),
        Mistake("the rim from n·h instead of n·v", {},
                "The rim is (1 - max(0, n·v))^2 with v = s.v; yours uses the half vector h.",
                undo=on_inputs(lambda s: _lights(s, h=lambda L: s.v))),
        Mistake("v computed from -P (an eye at the origin)", {},
                "s.v is given: the unit vector from each site towards the EYE. -P points "
                "towards the world's origin, which is not where the camera is.",
                undo=on_inputs(lambda s: replace(s, P=-s.v))),
        Mistake("v computed from P (pointing away from the eye)", {},
                "s.v is given: the unit vector from each site towards the eye. Use it; P alone "
                "does not know where the camera is.",
                undo=on_inputs(lambda s: replace(s, P=s.v))),
        Mistake("the rim without max(0, n·v)", {},
                "Where n·v < 0 (sites turned away from the eye: silhouette vertices and faces) "
                "1 - n·v exceeds 1. Clamp n·v at 0 first.",
                undo=on_inputs(_with_nv(lambda nv: np.maximum(nv, 0.0)))),
        Mistake("the rim not squared", {},
                "The rim is (1 - max(0, n·v))^2; yours is the first power (a wider, brighter "
                "rim).",
                undo=on_inputs(_with_nv(lambda nv: 1 - (1 - np.maximum(nv, 0)) ** 2))),
        Mistake("the rim added once per light", {},
                "The rim does not depend on the lights: add it once, after the loop over "
                "s.lights, not inside it.",
                undo=on_inputs(lambda s: replace(s, lights=s.lights[:1]))),
        Mistake("the rim in the material colour", {},
                "The rim is coloured with the specular colour C_s "
                "(s.material.specular_color), not C.",
                undo=on_inputs(lambda s: replace(s, material=replace(
                    s.material, color=s.material.specular_color)))),
        Mistake("the rim without C_s", {},
                "The rim is k_s rim C_s: multiply by s.material.specular_color.",
                undo=on_term(lambda out, s: out * np.asarray(s.material.specular_color))),
        Mistake("the rim scaled by k_d instead of k_s", {},
                "The rim is k_s rim C_s: its coefficient is s.material.ks (k_d scales the "
                "bands).", undo=on_term(lambda out, s: out * s.material.ks / s.material.kd
                                        if s.material.kd > 0 else out)),
        Mistake("the rim without k_s", {},
                "The rim is scaled by k_s (s.material.ks): k_s rim C_s.",
                undo=on_term(lambda out, s: out * s.material.ks)),
    ),
    "ambient": (
        Mistake("the ambient without I_a",
                {"fragment": variant(ambient=lambda s: s.material.ka * np.asarray(
                    s.material.color, float))},
                "The ambient term is k_a I_a C: multiply by the scene's ambient light s.ambient "
                "(an RGB array; it is not always 1).",
                undo=on_term(lambda out, s: out * np.asarray(s.ambient))),
        Mistake("the ambient without k_a",
                {"fragment": variant(ambient=lambda s: np.asarray(s.ambient) * np.asarray(
                    s.material.color, float))},
                "The ambient term is k_a I_a C: multiply by s.material.ka.",
                undo=on_term(lambda out, s: out * s.material.ka)),
        Mistake("the ambient in the specular colour",
                {"fragment": variant(ambient=lambda s: s.material.ka * np.asarray(s.ambient)
                                     * np.asarray(s.material.specular_color, float))},
                "The ambient term is k_a I_a C with the material colour C "
                "(s.material.color); C_s colours the rim only.",
                undo=on_term(lambda out, s: _recolour(out, s))),
    ),
    "sum": (
        Mistake("the lights are not added band by band", {},
                "With one light at a time your shader is right, with several it is not: the "
                "specification adds the bands of the lights, sum_i k_d I_i C band_i, each "
                "band computed from its own light's n·l. Is the band taken of the lights "
                "summed first, or are the lights combined in another way (a maximum, an "
                "average)?", undo={"fragment": superpose}),
    ),
}

#: Appended to the student's file in the sandbox, after the lesson app's helper that rebuilds
#: ``s`` from the packed arrays (``explorer.app.shader_run.CHILD_HELPER``): the same call, one
#: site at a time (for ``ROWWISE``; the student's line numbers are unchanged).
ROWWISE_HELPER = """

# -- appended by the grader: fragment(s) one site at a time ----------------------------------
def __grader_rowwise__(packed):
    import numpy as _np
    from types import SimpleNamespace as _NS
    rows = []
    for k in range(packed.K):
        arrays = {key: (value if value is None or key in packed.rows or value.ndim == 1
                        else value[k:k + 1]) for key, value in vars(packed.arrays).items()}
        one = _NS(**{**vars(packed), "K": 1, "arrays": _NS(**arrays)})
        rows.append(_np.asarray(__explorer_fragment__(one), dtype=float))
    return _np.concatenate(rows) if rows else _np.zeros((0, 3))
"""
