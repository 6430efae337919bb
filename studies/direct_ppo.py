"""Direct PPO on partial observations (paper claim C7: it "never beat random"): PPO whose actor
and critic see only the Kalman filter's mean and covariance under the limited field of view (no
teacher, no privileged future), against the random evader, next to a random-action pursuer and
the distilled partial-observation student pi_rand.

    python -m studies.direct_ppo [--preset default|smoke|paper] [--jobs N] [--scheduler ADDR]
        [--seeds 0,1,2] [--out results/direct_ppo] [--cache cache/studies]

Shares the pipeline (and its cache) with the other studies. Writes eval.nc (dims seed, pursuer,
evader, ic), summary.md / summary.csv (C7), curves.png (direct PPO's training curves) and
command.txt to --out.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from learning.eval.evaluate import write_netcdf
from learning.training import curves
from studies import collect, tables
from studies.cli import finish, run_study
from studies.plan import Plan, student_label

PROG = "python -m studies.direct_ppo"
EVADER = "random"
EVADERS = ("random", "dubins")


def claims(ds) -> list[str]:
    table, found = measured(ds)
    return [*table, "", *tables.CLAIMS_HEAD, *(c.row() for c in found)]


def measured(ds) -> tuple[list[str], list[tables.Claim]]:
    """(the pursuers' table, [C7])."""
    student = student_label(EVADER, "partial")
    cap = {p: ds.captured.sel(pursuer=p, evader=EVADER).values for p in ds.pursuer.values}
    t = {p: ds.time_to_capture.sel(pursuer=p, evader=EVADER).values for p in ds.pursuer.values}
    rate = lambda c: float(c.mean())  # noqa: E731
    diff = lambda a, b: float(a.mean() - b.mean())  # noqa: E731
    d_rand = tables.resample(
        diff, cap["direct-ppo"].astype(float), cap["random-action"].astype(float)
    )
    beats = d_rand[1] > 0
    lines = [
        "| pursuer | capture rate vs random | mean t [s] (captured) |",
        "|---|---|---|",
    ]
    for p in ("direct-ppo", "random-action", student):
        mean_t = float(np.nanmean(t[p])) if np.isfinite(t[p]).any() else float("nan")
        lines.append(
            f"| {p} | {tables.fmt(tables.resample(rate, cap[p].astype(float)), 3)} | {mean_t:.2f} |"
        )
    c7 = tables.Claim(
        "C7",
        "PPO directly on partial observations never beats random",
        f"direct PPO - random-action capture rate: {tables.fmt(d_rand, 3)}; the distilled "
        f"student: {rate(cap[student].astype(float)):.3f}",
        "no: direct PPO beats the random-action pursuer" if beats else "yes",
        "capture rate, direct PPO - random-action pursuer",
        d_rand,
    )
    return lines, [c7]


def build(plan: Plan) -> dict[int, list[str]]:
    return {
        s: [
            plan.eval_direct_ppo(s, EVADER, EVADERS),
            plan.eval_random_action(s, EVADERS),
            plan.eval_student(EVADER, "partial", s),
        ]
        for s in plan.p["seeds"]
    }


def main(argv=None) -> int:
    got = run_study(PROG, __doc__, "results/direct_ppo", argv, build)
    if isinstance(got, int):
        return got
    args, argv, plan, per_seed, records = got
    out, seeds = args.out, plan.p["seeds"]
    ds = collect.gather(records, per_seed).sel(evader=list(EVADERS))
    write_netcdf(ds, out / "eval.nc")
    rows = tables.summarise(ds)
    tables.write_csv(rows, out / "summary.csv")
    histories = {
        f"direct PPO s{s}": curves.read_csv(
            Path(records[plan.direct_ppo(s, EVADER)]["folder"]) / "curves.csv"
        )
        for s in seeds
    }
    curves.plot_curves(
        histories, out / "curves.png", ("reward", "capture_rate", "eval_capture_rate")
    )
    head = [
        "# Direct PPO on partial observations",
        "",
        f"Preset `{args.preset}`, seeds {seeds}, {ds.sizes['ic']} ICs; every pursuer acts on "
        "the FOV camera (1.54 rad) + Kalman filter; trained against the random evader.",
    ]
    return finish(out, PROG, argv, [*head, "", tables.markdown(rows), "", *claims(ds), ""])


if __name__ == "__main__":
    raise SystemExit(main())
