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


def plot_curves(
    runs: dict[str, Sequence[dict]],
    path: str | os.PathLike,
    metrics: Sequence[str] = ("reward", "capture_rate", "value_loss", "surrogate_loss"),
    quick: bool = False,
) -> Path:
    """One row per metric, columns: against env steps and against wall-clock minutes; one line
    per run (label -> rows). quick: the x axes shared down each column and fixed margins in
    place of matplotlib's constrained layout, 0.8 s instead of 1.8 s for five rows on the Zen 2
    EPYC (every training run draws its own, learning.training.loop)."""
    metrics = [m for m in metrics if any(m in r for rows in runs.values() for r in rows)]
    height = 2.6 * len(metrics)
    fig, axes = plt.subplots(
        len(metrics), 2, figsize=(10, height), squeeze=False, constrained_layout=not quick,
        sharex="col" if quick else False,
    )  # fmt: skip
    if quick:  # margins in inches: tick labels and the y label left, the x label below
        fig.subplots_adjust(left=0.9 / 10, right=0.98, bottom=0.55 / height, top=1 - 0.15 / height,
                            hspace=0.45 / 2.6, wspace=0.2)  # fmt: skip
    for label, rows in runs.items():
        steps = [r["env_steps"] for r in rows]
        minutes = [r["wall_s"] / 60 for r in rows]
        for i, m in enumerate(metrics):
            # probes are logged every few iterations: join the points that exist
            pts = [
                (s, w, r[m]) for s, w, r in zip(steps, minutes, rows, strict=True)
                if math.isfinite(r.get(m, math.nan))
            ]  # fmt: skip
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
