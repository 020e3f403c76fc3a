"""Stage substitution: the small functions of the pipeline that a user — or a student's
homework — may replace, by name, in ``render(..., overrides={name: function})``.

Each name maps to the engine's own implementation, whose docstring is the contract (signature,
shapes, meaning). A replacement must accept the same arguments and return the same shapes; the
engine checks shapes and finiteness and raises ``StageError`` naming the stage if it does not.

Raster stages (when one is replaced, the readable rasterizer/resolve is used instead of the fast
one, so the replacement really decides every pixel):
- ``edge_function(ax, ay, bx, by, px, py) -> E``  (rasterize.edge_function)
- ``owns_edge(dx, dy) -> bool``                   (the tie rule; rasterize.owns_edge)
- ``perspective_barycentrics(lam, inv_w) -> b``   (rasterize.perspective_barycentrics)
- ``depth_test(z_new, z_old) -> bool``            (depth.depth_test_less)
Shading stages (shade.py):
- ``light_vector(P, light) -> l``, ``ambient(ka, color, Ia)``, ``diffuse(n, l, kd, color, I)``,
  ``specular_blinn(n, l, v, ks, color, I, shininess)``, ``specular_phong(...)`` (same arguments).
"""
from __future__ import annotations

from . import depth, rasterize, shade
from .returned import as_numbers, result_limit
from .stages_error import StageError

RASTER_STAGES = ("edge_function", "owns_edge", "perspective_barycentrics", "depth_test")
SHADING_STAGES = ("light_vector", "ambient", "diffuse", "specular_blinn", "specular_phong")

DEFAULTS = {
    "edge_function": rasterize.edge_function,
    "owns_edge": None,  # None: the rule named by render(tie_rule=...)
    "perspective_barycentrics": rasterize.perspective_barycentrics,
    "depth_test": depth.depth_test_less,
    "light_vector": shade.light_vector,
    "ambient": shade.ambient,
    "diffuse": shade.diffuse,
    "specular_blinn": shade.specular_blinn,
    "specular_phong": shade.specular_phong,
}


def resolve(overrides: dict | None) -> dict:
    """The stage table for one render: DEFAULTS with ``overrides`` applied (names checked)."""
    table = dict(DEFAULTS)
    for name, fn in (overrides or {}).items():
        if name not in DEFAULTS:
            raise ValueError(f"unknown stage {name!r}; substitutable stages: {sorted(DEFAULTS)}")
        if not callable(fn):
            raise ValueError(f"override for stage {name!r} is not callable")
        table[name] = _checked(name, fn)
    return table


def _checked(name: str, fn):
    """Wrap a substituted stage so that its exceptions and bad outputs name the stage. What
    it returned is checked to be numbers of a size its arguments allow BEFORE it is converted
    (``returned.as_numbers``: a list of strings must not become a huge array first)."""
    import numpy as np

    def wrapper(*args, **kwargs):
        try:
            out = fn(*args, **kwargs)
        except Exception as exc:  # the student's bug, reported as theirs
            raise StageError(name, f"raised {type(exc).__name__}: {exc}") from exc
        arr = as_numbers(out, name, result_limit(list(args) + list(kwargs.values())))
        if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
            raise StageError(name, f"returned {int((~np.isfinite(arr)).sum())} NaN/inf values")
        return arr

    wrapper.__wrapped__ = fn
    wrapper.stage = name
    return wrapper
