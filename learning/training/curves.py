"""Training curves: one row per iteration, to CSV and to a PNG against env steps and
wall-clock; and the tqdm progress bar (stderr) that shows the current capture rate."""

from __future__ import annotations

import csv
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from core.atomic import replacing, save_figure  # noqa: E402


def write_csv(rows: Sequence[dict], path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with replacing(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)
    return path


def read_csv(path: str | os.PathLike) -> list[dict]:
    with open(path, newline="") as f:
        return [
            {k: float(v) if v != "" else math.nan for k, v in r.items()} for r in csv.DictReader(f)
        ]


def _points(rows: Sequence[dict], metric: str) -> list[tuple]:
    """(env steps, wall-clock minutes, value) where the row has the metric: probes are logged
    every few iterations, so the points that exist are joined."""
    return [
        (r["env_steps"], r["wall_s"] / 60, r[metric])
        for r in rows
        if math.isfinite(r.get(metric, math.nan))
    ]


def plot_run(rows: Sequence[dict], path: str | os.PathLike, metrics: Sequence[str],
             label: str) -> Path:  # fmt: skip
    """The figure every training run draws of itself (learning.training.loop): one row per
    metric against env steps, with the wall-clock minutes on the top axis (one run's two
    clocks map one to one; where the wall-clock does not rise strictly from row to row there
    is no such map, and no top axis), on fixed margins. Half the axes of plot_curves' two
    columns: 0.34 s instead of 0.52 s for five rows (medians, AMD EPYC Zen 3/4), a fifth of a
    smoke stage."""
    metrics = [m for m in metrics if any(m in r for r in rows)]
    height = 2.0 * len(metrics) + 1.0
    fig, axes = plt.subplots(len(metrics), 1, figsize=(6.4, height), squeeze=False, sharex=True)
    axes = axes[:, 0]
    # margins in inches: tick labels and the y label left, the x label below, and above the
    # wall-clock axis and the run's label
    fig.subplots_adjust(left=1.15 / 6.4, right=0.97, bottom=0.5 / height, top=1 - 0.7 / height,
                        hspace=0.4 / 1.6)  # fmt: skip
    for ax, m in zip(axes, metrics, strict=True):
        pts = _points(rows, m)
        if pts:
            s, _, ys = zip(*pts, strict=True)
            ax.plot(s, ys, lw=1.2)
        ax.set_ylabel(m)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("env steps")
    steps = np.array([r["env_steps"] for r in rows], float)
    minutes = np.array([r["wall_s"] / 60 for r in rows])
    if len(rows) > 1 and (np.diff(steps) > 0).all() and (np.diff(minutes) > 0).all():
        # beyond the first and last rows at the run's mean rate, so no tick piles on an end
        far = 1e3 * (steps[-1] - steps[0])
        rate = (minutes[-1] - minutes[0]) / (steps[-1] - steps[0])
        xs = np.r_[steps[0] - far, steps, steps[-1] + far]
        ws = np.r_[minutes[0] - far * rate, minutes, minutes[-1] + far * rate]
        to_minutes = lambda x: np.interp(x, xs, ws)  # noqa: E731
        to_steps = lambda w: np.interp(w, ws, xs)  # noqa: E731
        top = axes[0].secondary_xaxis("top", functions=(to_minutes, to_steps))
        top.set_xlabel("wall-clock [min]", fontsize=9)
    fig.suptitle(label, fontsize=10, y=1 - 0.08 / height, va="top")
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_curves(
    runs: dict[str, Sequence[dict]],
    path: str | os.PathLike,
    metrics: Sequence[str] = ("reward", "capture_rate", "value_loss", "surrogate_loss"),
) -> Path:
    """One row per metric, columns: against env steps and against wall-clock minutes; one line
    per run (label -> rows): runs compared (one run alone: plot_run)."""
    metrics = [m for m in metrics if any(m in r for rows in runs.values() for r in rows)]
    height = 2.6 * len(metrics)
    fig, axes = plt.subplots(len(metrics), 2, figsize=(10, height), squeeze=False,
                             constrained_layout=True)  # fmt: skip
    for label, rows in runs.items():
        for i, m in enumerate(metrics):
            pts = _points(rows, m)
            if pts:
                s, w, ys = zip(*pts, strict=True)
                axes[i, 0].plot(s, ys, label=label, lw=1.2)
                axes[i, 1].plot(w, ys, label=label, lw=1.2)
            axes[i, 0].set_ylabel(m)
    axes[-1, 0].set_xlabel("env steps")
    axes[-1, 1].set_xlabel("wall-clock [min]")
    labelled = [ax for ax in axes[:, 1] if ax.get_legend_handles_labels()[0]]
    if labelled:
        labelled[0].legend(fontsize=8)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def progress(total: int, initial: int, desc: str, enabled: bool = True):
    from tqdm import tqdm

    return tqdm(
        total=total, initial=initial, desc=desc, file=sys.stderr, disable=not enabled, leave=False
    )
