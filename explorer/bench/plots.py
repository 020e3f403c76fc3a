"""The PNG plots of ``explorer bench``: the Pareto front of time against error, the convergence
to the true sphere, the scaling and the depth precision."""
from __future__ import annotations

import math
from pathlib import Path

#: The colour of each mode in the plots.
COLORS = {"flat": "tab:blue", "gouraud": "tab:orange", "phong": "tab:green"}


def plot_all(result, out_dir: Path, preset: str) -> list[str]:
    """Write the plots of the parts ``result`` has into ``out_dir``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")

    written = []
    sweep = result.get("sweep", {})
    rows = sweep.get("engine", [])
    refs = sweep.get("pyvista", [])
    meta = result["meta"]
    stamp = f"explorer bench --{preset} · {meta['date']} · {meta['cores']} cores"
    if rows:
        sizes = sorted({r["size"] for r in rows}, key=lambda s: int(s.split("x")[0]))
        written.append(_pareto_plot(rows, refs, sizes, stamp, out_dir / f"{preset}-pareto.png"))
        written.append(_convergence_plot(rows, refs, sizes, stamp,
                                         out_dir / f"{preset}-convergence.png"))
    scal = result.get("scaling", {}).get("rows", [])
    if scal:
        written.append(_scaling_plot(scal, result.get("headline", {}).get("big"), stamp,
                                     out_dir / f"{preset}-scaling.png"))
    dp = result.get("depth", [])
    if dp:
        written.append(_depth_plot(dp, stamp, out_dir / f"{preset}-depth.png"))
    return written


def _pareto_plot(rows, refs, sizes, stamp, path) -> str:
    """Time against error per mode and size, the Pareto front of each mode as a line."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(sizes), figsize=(6 * len(sizes), 4.8), squeeze=False)
    for ax, size in zip(axes[0], sizes):
        for mode, col in COLORS.items():
            pts = [r for r in rows if r["mode"] == mode and r["size"] == size]
            if not pts:
                continue
            for k, marker in zip(sorted({r["ss"] for r in pts}), "os^D"):
                for prec, fill in (("float64", col), ("float32", "none")):
                    sel = [r for r in pts if r["ss"] == k and r["precision"] == prec]
                    ax.scatter([r["ms"] for r in sel], [r["err"] for r in sel],
                               marker=marker, facecolors=fill, edgecolors=col, s=28,
                               label=f"{mode} k={k} {prec}")
            front = _pareto([(r["ms"], r["err"]) for r in pts])
            ax.plot(*zip(*front), color=col, lw=1, alpha=0.7)
        for r in refs:
            if r["size"] == size:
                ax.scatter(r["ms"], r["err"], marker="x", color=COLORS.get(r["mode"], "k"),
                           s=30)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("median frame time (ms)")
        ax.set_ylabel("mean |error| vs true sphere (8-bit levels)")
        ax.set_title(f"time vs error, {size} (x = PyVista reference)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][-1].legend(fontsize=6, ncol=2)
    fig.suptitle(f"Pareto front per mode (lines) · {stamp}", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def _convergence_plot(rows, refs, sizes, stamp, path) -> str:
    """Error against tessellation (k = 1, float64), per size: all covered pixels, interior,
    inside the highlight."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.6))
    for size, ls in zip(sizes, ("-", "--", ":", "-.")):
        for mode, col in COLORS.items():
            sel = sorted([r for r in rows if r["mode"] == mode and r["size"] == size and
                          r["ss"] == 1 and r["precision"] == "float64"],
                         key=lambda r: r["triangles"])
            if not sel:
                continue
            tr = [r["triangles"] for r in sel]
            axes[0].plot(tr, [max(r["err"], 0.01) for r in sel], ls, color=col, marker="o", ms=3,
                         label=f"{mode} {size}")
            axes[1].plot(tr, [max(r["interior_mean"], 0.01) for r in sel], ls, color=col,
                         marker="o", ms=3, label=f"{mode} {size}")
            axes[2].plot(tr, [max(r["highlight_max"] or 0, 0.01) for r in sel], ls, color=col,
                         marker="o", ms=3, label=f"{mode} {size}")
        for r_mode, col in COLORS.items():
            sel = sorted([r for r in refs if r["mode"] == r_mode and r["size"] == size],
                         key=lambda r: r["triangles"])
            if sel:
                axes[1].plot([r["triangles"] for r in sel],
                             [max(r["interior_mean"], 0.01) for r in sel], ls, color=col,
                             marker="x", alpha=0.4, lw=0.8)
    for ax, title in zip(axes, ("mean |error|, all covered pixels",
                                "mean |error|, interior (x = PyVista)",
                                "max |error| inside the highlight")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(bottom=0.005)
        ax.set_xlabel("triangles")
        ax.set_ylabel("8-bit levels")
        ax.set_title(title)
        ax.axhline(1.0, color="grey", lw=0.8, ls=":")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"convergence to the true sphere (k=1, float64) · {stamp}", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def _scaling_plot(scal, big, stamp, path) -> str:
    """Time against triangles and against pixels, engine and PyVista (``big``: the headline's
    big mesh, a star)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    for ax, axis, key in ((axes[0], "triangles", "triangles"), (axes[1], "pixels", "pixels")):
        for r, col in (("engine", "tab:green"), ("pyvista", "tab:purple")):
            sel = [x for x in scal if x["axis"] == axis and x["renderer"] == r]
            if sel:
                ax.plot([x[key] for x in sel], [x["ms"] for x in sel], "o-", color=col,
                        label=r)
        if axis == "triangles" and big:
            ax.scatter([big["triangles"]], [big["ms"]], marker="*", s=80, color="tab:red",
                       label=f"engine {big['size']}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(key)
        ax.set_ylabel("median frame time (ms)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title("time vs triangles (phong, 512x512, float32)")
    axes[1].set_title("time vs pixels (phong, ~32k triangles, float32)")
    fig.suptitle(stamp, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def _depth_plot(dp, stamp, path) -> str:
    """Distinct depth values and the z-fighting share against far / near."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    ratios = [r["near_far_ratio"] for r in dp]
    for key, col in (("float64", "tab:green"), ("float32", "tab:orange"),
                     ("24-bit", "tab:purple")):
        axes[0].plot(ratios, [r["distinct_levels"][key] for r in dp], "o-", color=col,
                     label=key)
    axes[0].axhline(dp[0]["slant_pixels"], color="grey", ls=":", lw=0.8,
                    label="pixels on the plane")
    for key, col in (("engine", "tab:green"), ("float32", "tab:orange"),
                     ("24-bit", "tab:purple")):
        axes[1].plot(ratios, [r["zfight_share"][key] for r in dp], "o-", color=col,
                     label=key)
    axes[0].set_title("distinct depth values on a slanted plane")
    axes[1].set_title(f"z-fighting share, planes {dp[0]['separation']} apart")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("far / near")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_yscale("log")
    fig.suptitle(stamp, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def _pareto(points):
    """The lower-left front of (time, error) points, sorted by time."""
    front, best = [], math.inf
    for t, e in sorted(points):
        if e < best:
            front.append((t, e))
            best = e
    return front


def _save(fig, path: Path) -> str:
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)
