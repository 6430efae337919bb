"""Figures from evaluation Datasets (learning.evaluate): capture-time heatmaps.

    from studies.plots import capture_heatmaps
    capture_heatmaps(ds, "results/eval/heatmaps.png")

One panel per (pursuer, evader): each initial condition is a dot at the evader's initial
position in the pursuer's frame (the pursuer at the origin, facing +x, with its camera cone),
coloured by time-to-capture / T; initial conditions never captured are grey crosses.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402

from core.atomic import save_figure


def _pursuer_glyph(ax, fov: float | None, reach: float) -> None:
    if fov is not None and fov < 2 * math.pi:
        for a in (-fov / 2, fov / 2):
            ax.plot(
                [0, reach * math.cos(a)],
                [0, reach * math.sin(a)],
                color="0.55",
                lw=0.8,
                ls="--",
                zorder=1,
            )
    ax.plot([0], [0], marker=(3, 0, -90), ms=9, color="k", zorder=3)


def capture_heatmaps(
    ds: xr.Dataset, path: str | Path | None = None, *, fov: float | None = None, dpi: int = 150
):
    """Grid of panels (rows: pursuers, columns: evaders). Returns the Figure; saves if path."""
    horizon = float(ds.attrs.get("horizon_s", 20.0))
    if fov is None and "sensing_config" in ds.attrs and ds.attrs["sensing_config"] != "none":
        import json

        fov = json.loads(ds.attrs["sensing_config"])["detector"]["fov"]
    ps, es = list(ds.pursuer.values), list(ds.evader.values)
    width, height = 3.3 * len(es) + 0.8, 3.2 * len(ps)
    fig, axes = plt.subplots(
        len(ps), len(es), figsize=(width, height), squeeze=False, sharex=True, sharey=True
    )
    # margins in inches, not constrained layout: that took 4 of the 6 s of a matrix's 45
    # panels (the axes' label on the left, two title lines above each row, the colour bar right)
    fig.subplots_adjust(left=0.75 / width, right=1 - 1.0 / width, bottom=0.55 / height,
                        top=1 - 0.45 / height, wspace=0.08, hspace=0.45 / 2.75)  # fmt: skip
    x, y = ds.ic_px.values, ds.ic_py.values
    reach = float(np.hypot(x, y).max()) * 1.08
    norm = Normalize(0.0, 1.0)
    sc = None
    for i, p in enumerate(ps):
        for j, e in enumerate(es):
            ax = axes[i, j]
            sel = ds.sel(pursuer=p, evader=e)
            t = sel.time_to_capture.values / horizon
            caught = np.isfinite(t)
            _pursuer_glyph(ax, fov, reach)
            sc = ax.scatter(
                x[caught],
                y[caught],
                c=t[caught],
                cmap="viridis",
                norm=norm,
                s=14,
                edgecolors="none",
                zorder=2,
            )
            ax.scatter(
                x[~caught],
                y[~caught],
                marker="x",
                s=14,
                color="0.5",
                lw=0.8,
                zorder=2,
                label="not captured",
            )
            rate = caught.mean()
            mean_t = (
                f"mean {np.nanmean(sel.time_to_capture.values):.1f} s"
                if caught.any()
                else "no captures"
            )
            ax.set_title(f"{p} vs {e}\ncaptured {rate:.0%}, {mean_t}", fontsize=9)
            ax.set_aspect("equal")
            ax.set_xlim(-reach, reach)
            ax.set_ylim(-reach, reach)
            ax.grid(alpha=0.2)
            if i == len(ps) - 1:
                ax.set_xlabel("initial $p_x$ [m] (pursuer frame)")
            if j == 0:
                ax.set_ylabel("initial $p_y$ [m]")
    cax = fig.add_axes((1 - 0.8 / width, 0.2, 0.15 / width, 0.6))
    cbar = fig.colorbar(sc, cax=cax)
    cbar.set_label(f"time to capture / T  (T = {horizon:g} s)")
    handles = [plt.Line2D([], [], marker="x", color="0.5", ls="", label="not captured")]
    fig.legend(handles=handles, loc="lower right", fontsize=8, frameon=False)
    if path is not None:
        save_figure(fig, path, dpi=dpi)
    return fig
