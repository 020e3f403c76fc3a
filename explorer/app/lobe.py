"""The specular lobe plot: cos^n α for the current n, as in Fig. 16.9 of the lecture.

``lobe_png(n, model) -> bytes`` (PNG): left, cos^n α against α in degrees for the current n with a
few reference exponents faint behind it; right, the polar lobe (the length of each ray is cos^n of
its angle from the mirror direction r — or from n for Blinn-Phong's n·h). The curve values come
from the engine's ``shade.power`` so the plot shows exactly what the renderer computes.
"""
from __future__ import annotations

import io

import numpy as np

from pipeline import shade

REFERENCE_N = (1, 8, 32, 128)


def lobe_values(alpha_deg: np.ndarray, n: float) -> np.ndarray:
    """(A,) float64 max(0, cos α)^n for angles ``alpha_deg`` (A,) in degrees (engine's power)."""
    c = np.maximum(np.cos(np.radians(np.asarray(alpha_deg, dtype=np.float64))), 0.0)
    return np.asarray(shade.power(c, float(n)), dtype=np.float64)


#: Smallest font size of the plot in points; at ``DPI`` that is MIN_FONT_PT * DPI / 72 pixels
#: (10 pt at 100 dpi = 13.9 px: readable on a projector; the page shows the PNG at natural size).
DPI = 100
MIN_FONT_PT = 10


def lobe_figure(n: float, model: str = "blinn", width_px: int = 760, height_px: int = 320):
    """The matplotlib Figure of the lobe plot (``lobe_png`` saves it)."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    small, label = MIN_FONT_PT, MIN_FONT_PT + 1
    fig = Figure(figsize=(width_px / DPI, height_px / DPI), dpi=DPI)
    ax = fig.add_subplot(1, 2, 1)
    alpha = np.linspace(-90, 90, 361)
    for k in REFERENCE_N:
        ax.plot(alpha, lobe_values(alpha, k), color="0.8", lw=1)
    ax.plot(alpha, lobe_values(alpha, n), color="tab:red", lw=2, label=f"n = {n:g}")
    half = float(np.degrees(np.arccos(0.5 ** (1 / n)))) if n > 0 else 90.0
    ax.axvline(half, color="tab:red", lw=0.6, ls=":")
    ax.set_xlim(-90, 90)
    ax.set_ylim(0, 1.05)
    what = "angle between n and h (deg)" if model == "blinn" else "angle between v and r (deg)"
    ax.set_xlabel(what, fontsize=label)
    ax.set_ylabel("cos^n", fontsize=label)
    ax.tick_params(labelsize=small)
    ax.legend(fontsize=label, loc="upper right", frameon=False)
    ax.set_title(f"half width at half max: {half:.1f}°\n(grey: n = 1, 8, 32, 128)",
                 fontsize=label)
    pax = fig.add_subplot(1, 2, 2, projection="polar")
    th = np.radians(alpha)
    for k in REFERENCE_N:
        pax.plot(th, lobe_values(alpha, k), color="0.8", lw=1)
    pax.plot(th, lobe_values(alpha, n), color="tab:red", lw=2)
    pax.set_thetamin(-90)
    pax.set_thetamax(90)
    pax.set_theta_zero_location("N")
    pax.set_rticks([0.5, 1.0])
    pax.tick_params(labelsize=small)
    pax.set_title("polar lobe around " + ("n" if model == "blinn" else "r"), fontsize=label)
    fig.tight_layout()
    return fig


def lobe_png(n: float, model: str = "blinn", width_px: int = 760, height_px: int = 320) -> bytes:
    """PNG bytes of ``lobe_figure`` (width_px x height_px pixels)."""
    fig = lobe_figure(n, model, width_px, height_px)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()
