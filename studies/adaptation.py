"""Adaptation (paper claim C5): each partial-observation student finetuned against the
out-of-distribution Dubins evader, its capture frequency against finetuning wall-clock and
environment steps.

    python -m studies.adaptation [--preset default|smoke|paper] [--jobs N] [--scheduler ADDR]
        [--seeds 0,1,2] [--out results/adaptation] [--cache cache/studies]

pi_rand and pi_marl finetune their encoder on latent supervision (their teacher's E* of the
Dubins evader's privileged future), pi_game (no latent) on the game pursuer's actions
(learning.finetune). The students come from the shared pipeline (studies.plan), so they are the
ones the train-vs-test matrix evaluates. Writes curves.png, curves_<student>_s<seed>.csv,
summary.md (C5) and command.txt to --out.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from core.atomic import save_figure  # noqa: E402
from learning.training import curves  # noqa: E402
from studies import tables  # noqa: E402
from studies.cli import finish, run_study  # noqa: E402
from studies.plan import TRAIN_EVADERS, Plan  # noqa: E402

PROG = "python -m studies.adaptation"
NEW_EVADER = "dubins"
BUDGET_S = 300.0  # the paper's "within 5 minutes"
HORIZON_S = 20.0
COLOURS = {"random": "tab:blue", "marl": "tab:green", "game": "tab:red"}


def history(record: dict) -> list[dict]:
    return curves.read_csv(Path(record["folder"]) / "curves.csv")


def evaluated(rows: list[dict]) -> list[dict]:
    """The rows with an evaluation, each with its capture frequency added."""
    out = []
    for r in rows:
        if math.isfinite(r.get("eval_capture_rate", math.nan)):
            out.append({**r, "captures_per_min": frequency(r)})
    return out


def frequency(row: dict, horizon_s: float = HORIZON_S) -> float:
    """Captures per minute of pursuit: episodes restart on capture, so this is the captured
    fraction over the mean time an episode lasts (an uncaptured one lasts the horizon)."""
    rate = row["eval_capture_rate"]
    if rate == 0:
        return 0.0
    lasts = rate * row["eval_mean_ttc"] + (1.0 - rate) * horizon_s
    return 60.0 * rate / lasts


def at_budget(rows: list[dict], key: str, budget_s: float = BUDGET_S) -> float:
    """`key` at the last evaluation within budget_s of finetuning."""
    within = [r for r in evaluated(rows) if r["wall_s"] <= budget_s]
    return within[-1][key] if within else math.nan


def times(before: float, after: float) -> float:
    """after / before; inf for a start from zero, nan when nothing was ever captured."""
    if before > 0:
        return after / before
    return math.inf if after > 0 else math.nan


def plot(runs: dict[str, dict[int, list[dict]]], path: Path) -> None:
    fig, grid = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    for ax, x, label, y, ylabel in (
        (grid[0, 0], "wall_s", "finetuning wall-clock [s]", "eval_capture_rate", "capture rate"),
        (grid[0, 1], "env_steps", "finetuning env steps", "eval_capture_rate", "capture rate"),
        (grid[1, 0], "wall_s", "finetuning wall-clock [s]", "captures_per_min", "captures / min"),
        (grid[1, 1], "env_steps", "finetuning env steps", "captures_per_min", "captures / min"),
    ):
        for ev, by_seed in runs.items():
            for k, (_seed, rows) in enumerate(sorted(by_seed.items())):
                rows = evaluated(rows)
                ax.plot(
                    [r[x] for r in rows],
                    [r[y] for r in rows],
                    color=COLOURS.get(ev),
                    alpha=0.9 if k == 0 else 0.45,
                    marker="o",
                    ms=3,
                    label=f"pi_{ev} (seeds {', '.join(map(str, sorted(by_seed)))})"
                    if k == 0
                    else None,
                )
        if x == "wall_s":
            ax.axvline(BUDGET_S, color="0.5", ls="--", lw=0.8)
        ax.set_xlabel(label)
        ax.set_ylabel(f"{ylabel} vs {NEW_EVADER}")
        if y == "eval_capture_rate":
            ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    grid[0, 0].legend(fontsize=8)
    fig.suptitle(f"Partial-observation students finetuned against the {NEW_EVADER} evader")
    save_figure(fig, path, dpi=130)
    plt.close(fig)


def ci(xs) -> tuple[float, float, float]:
    """Mean and 95 % bootstrap interval over seeds (the finite values of xs)."""
    xs = np.asarray([x for x in xs if math.isfinite(x)], float)
    if xs.size == 0:
        return (math.nan, math.nan, math.nan)
    if xs.size == 1:
        return (float(xs[0]), math.nan, math.nan)
    draws = np.random.default_rng(0).choice(xs, (2000, xs.size)).mean(1)
    lo, hi = np.percentile(draws, [2.5, 97.5])
    return float(xs.mean()), float(lo), float(hi)


def ratio_ci(pairs) -> tuple[float, float, float]:
    """after / before of the seeds' mean captures per minute, as the verdict reads it, with a
    95 % bootstrap interval over seeds."""
    b, a = (np.asarray([p[i] for p in pairs], float)[:, None] for i in (0, 1))
    return tables.resample(lambda x, y: times(float(x.mean()), float(y.mean())), b, a, n=2000)


def claims(runs: dict[str, dict[int, list[dict]]]) -> list[str]:
    lines, found = measured(runs)
    return [
        *lines,
        "",
        "Capture frequency = captures per minute of pursuit (episodes restart on capture; an "
        "uncaptured one lasts 20 s). Intervals: 95 % bootstrap over seeds. Wall-clock is this "
        "run's on a shared 2-core CPU (stages run two at a time), evaluation probes included.",
        "",
        *tables.CLAIMS_HEAD,
        *(c.row() for c in found),
    ]


def measured(runs: dict[str, dict[int, list[dict]]]) -> tuple[list[str], list[tables.Claim]]:
    """(the per-student table, the C5 claims of the students present)."""
    before, budget, final, gain, rate0, rate5 = {}, {}, {}, {}, {}, {}
    lines = [
        "| student | supervision | captures/min before | after <= 5 min | after the whole run | "
        "gain (after 5 min - before) | x before | capture rate before -> after 5 min |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for ev, by_seed in runs.items():
        b = [evaluated(r)[0]["captures_per_min"] for r in by_seed.values()]
        a5 = [at_budget(r, "captures_per_min") for r in by_seed.values()]
        af = [evaluated(r)[-1]["captures_per_min"] for r in by_seed.values()]
        before[ev], budget[ev], final[ev] = ci(b), ci(a5), ci(af)
        gain[ev] = ci([y - x for x, y in zip(b, a5, strict=True)])
        rate0[ev] = ci([evaluated(r)[0]["eval_capture_rate"] for r in by_seed.values()])
        rate5[ev] = ci([at_budget(r, "eval_capture_rate") for r in by_seed.values()])
        ratio = times(before[ev][0], budget[ev][0])
        sup = "action" if ev == "game" else "latent"
        lines.append(
            f"| pi_{ev} | {sup} | {tables.fmt(before[ev])} | {tables.fmt(budget[ev])} | "
            f"{tables.fmt(final[ev])} | {tables.fmt(gain[ev])} | {ratio:.2f} | "
            f"{rate0[ev][0]:.3f} -> {rate5[ev][0]:.3f} |"
        )
    r, m, g = (k in runs for k in ("random", "marl", "game"))
    per_seed = {
        ev: [(evaluated(rs)[0]["captures_per_min"], at_budget(rs, "captures_per_min"))
             for rs in by_seed.values()]
        for ev, by_seed in runs.items()
    }  # fmt: skip
    found = []
    if r:
        x = times(before["random"][0], budget["random"][0])
        found.append(tables.Claim(
            "C5 pi_rand", "triples its capture frequency within 5 minutes",
            f"captures/min {before['random'][0]:.2f} -> {budget['random'][0]:.2f} (x{x:.2f})",
            "yes" if x >= 3 else ("partly: improves, less than 3x" if x > 1 else "no"),
            "pi_rand: captures/min after 5 min / before",
            ratio_ci(per_seed["random"]),
        ))  # fmt: skip
    if r and m:
        starts = before["marl"][0] > before["random"][0]
        slower = gain["marl"][0] < gain["random"][0]
        found.append(tables.Claim(
            "C5 pi_marl", "starts better than pi_rand, improves slower",
            f"captures/min before {before['marl'][0]:.2f} vs {before['random'][0]:.2f}; gain "
            f"{gain['marl'][0]:+.2f} vs {gain['random'][0]:+.2f}",
            "yes" if starts and slower else ("partly" if starts or slower else "no"),
            "captures/min before, pi_marl - pi_rand",
            ci([m_[0] - r_[0] for m_, r_ in zip(per_seed["marl"], per_seed["random"],
                                               strict=True)]),
        ))  # fmt: skip
    if g:
        fails = gain["game"][0] < 0.1 * max(before["game"][0], 1e-9)  # under 10 % better
        found.append(tables.Claim(
            "C5 pi_game", "fails to adapt",
            f"captures/min gain {tables.fmt(gain['game'])} (before {before['game'][0]:.2f})",
            "yes" if fails else "no", "pi_game: captures/min gain in 5 min", gain["game"],
        ))  # fmt: skip
    return lines, found


def build(plan: Plan) -> dict[str, dict[int, str]]:
    seeds = plan.p["seeds"]
    return {ev: {s: plan.finetune(ev, s, NEW_EVADER) for s in seeds} for ev in TRAIN_EVADERS}


def main(argv=None) -> int:
    got = run_study(PROG, __doc__, "results/adaptation", argv, build)
    if isinstance(got, int):
        return got
    args, argv, plan, names, records = got
    out = args.out
    runs = {ev: {s: history(records[n]) for s, n in by.items()} for ev, by in names.items()}
    for ev, by in runs.items():
        for s, rows in by.items():
            curves.write_csv(rows, out / f"curves_pi_{ev}_s{s}.csv")
    plot(runs, out / "curves.png")
    return finish(
        out,
        PROG,
        argv,
        [
            f"# Adaptation to the {NEW_EVADER} evader",
            "",
            f"Preset `{args.preset}`, seeds {plan.p['seeds']}; capture frequency on "
            f"{plan.p['ics']} fixed ICs vs {NEW_EVADER}, partial observation (FOV 1.54 rad + KF).",
            "",
            *claims(runs),
            "",
        ],
    )


if __name__ == "__main__":
    raise SystemExit(main())
