"""Latent-intent ablation (SPEC C1, C2): reactive vs lookback vs lookahead against the Dubins
evader, on true state, over several seeds.

    python -m studies.latent_ablation [--preset default|smoke|paper] [--seeds 0,1,2]
        [--iterations 200] [--num-envs 512] [--student-iterations 300] [--jobs 2] [--cache DIR]
        [--variant NAME] [--world KEY=VALUE] [--out results/latent_ablation]

- reactive: PPO on the present x_rel; lookback: recurrent PPO on the history of x_rel and past
  actions; lookahead (the paper's): the DAgger student in "full" mode (history LSTM supervised
  by z = E*(future) of a PPO lookahead teacher). The lookahead teacher's own curve is shown too;
  the lookahead wall-clock is teacher + student.
- Writes curves.png (all runs, against env steps and wall-clock), curves_<run>.csv,
  heatmaps.png (seed 0, time-to-capture over the 500 ICs), trajectories.png, eval.nc and
  claims.md (C1, C2 as the paper states them and as measured, mean and 95 % t-interval over
  seeds, and whether each holds), command.txt.
- Its trainings and evaluation are stages of the studies' pipeline (studies.pipeline): cached
  under --cache with the other studies' stages, resumed when interrupted, run --jobs at once.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from core import checkpoints  # noqa: E402
from core.atomic import save_figure, write_text  # noqa: E402
from learning.eval.evaluate import summary, write_netcdf  # noqa: E402
from learning.eval.replay import draw_snapshot, episode  # noqa: E402
from learning.training import curves  # noqa: E402
from learning.training.student import StudentConfig  # noqa: E402
from learning.training.teacher import TeacherConfig  # noqa: E402
from learning.variants import run_values  # noqa: E402
from studies.cli import finish, run_study  # noqa: E402
from studies.pipeline import Stage  # noqa: E402
from studies.plan import Plan  # noqa: E402
from studies.plots import capture_heatmaps  # noqa: E402
from studies.stages import EVAL_FILE  # noqa: E402
from studies.tables import CLAIMS_HEAD, Claim, fmt, resample  # noqa: E402
from studies.tables import t_interval as interval  # noqa: E402
from studies.verdicts import judge  # noqa: E402

PROG = "python -m studies.latent_ablation"
EVADER = "dubins"
#: the ablation's sizes: "default" is its CLI's; studies.claims runs each at its preset's. The
#: evaluation's ICs are the pipeline preset's (studies.presets), so the oracles' bounds apply
SIZES = {
    "smoke": dict(preset="smoke", iterations=4, num_envs=32, student_iterations=4, eval_every=2,
                  probe_ics=20, ics=40, capture_level=0.95),
    "default": dict(preset="quick", iterations=200, num_envs=512, student_iterations=300,
                    eval_every=10, probe_ics=200, ics=500, capture_level=0.95),
    "paper": dict(preset="paper", iterations=1000, num_envs=4096, student_iterations=1000,
                  eval_every=20, probe_ics=500, ics=500, capture_level=0.95),
}  # fmt: skip


def time_to(rows, key: str, level: float) -> float:
    """Wall-clock seconds of the first row with rows[key] >= level (inf if never)."""
    for r in rows:
        v = r.get(key, math.nan)
        if math.isfinite(v) and v >= level:
            return r["wall_s"]
    return math.inf


def final_reward(rows, k: int = 10) -> float:
    xs = [r["reward"] for r in rows[-k:] if math.isfinite(r["reward"])]
    return float(np.mean(xs)) if xs else math.nan


ARCHS = ("reactive", "lookback", "lookahead")
S = "studies.stages:"


def stages(args, seeds: list[int], variant: dict | None) -> tuple[list[Stage], dict, str]:
    """The ablation on the studies' pipeline: a PPO teacher per architecture and seed, a
    full-mode student of each lookahead teacher, and one evaluation of all of them, in a
    variant (Variant.data(): its world and its run overrides; every run is on true state
    against Dubins, so its filter and its evader parameters play no part). Returns (stages,
    {(label, seed): training stage}, the evaluation stage)."""
    world = (variant or {}).get("world", {})
    # the variant's Dubins parameters reach every run and the evaluation, as in studies.plan
    params = (variant or {}).get("evaders", {}).get(EVADER)
    evader_params = {"evader_params": {EVADER: params}} if params else {}
    common = dict(
        evader=EVADER,
        iterations=args.iterations,
        num_envs=args.num_envs,
        eval_every=args.eval_every,
        eval_ics=args.probe_ics,
    )
    out, runs, specs, needs = [], {}, [], {}
    for seed in seeds:
        for arch in ARCHS:
            values = TeacherConfig.preset_values(args.preset, arch=arch, seed=seed, **common)
            values = run_values(values, "teacher", variant)
            name = f"teacher/{EVADER}-{arch}/s{seed}"
            out.append(Stage(name, S + "teacher", {"values": values, **evader_params}))
            label = arch if arch != "lookahead" else "lookahead-teacher"
            runs[label, seed] = name
        values = StudentConfig.preset_values(
            args.preset,
            mode="full",
            evader=EVADER,
            seed=seed,
            num_envs=args.num_envs,
            iterations=args.student_iterations,
            checkpoint_every=max(1, args.student_iterations // 3),
            eval_every=max(1, args.student_iterations // 10),
            eval_ics=args.probe_ics,
        )
        values = run_values(values, "student", variant)
        name = f"student/full-{EVADER}-lookahead/s{seed}"
        teacher = runs["lookahead-teacher", seed]
        out.append(Stage(name, S + "student", {"values": values, **evader_params},
                         {"teacher": teacher}))  # fmt: skip
        runs["lookahead", seed] = name
        for label in ("reactive", "lookback", "lookahead-teacher", "lookahead"):
            key = f"{label}-s{seed}"
            kind = "student" if label == "lookahead" else "teacher"
            specs.append({"kind": kind, "label": key, "input": key})
            needs[key] = runs[label, seed]
    ev = {"pursuers": specs, "evaders": [EVADER], "ics": args.ics, "sensing": False,
          "trajectories": True, **({"world": world} if world else {}), **evader_params}  # fmt: skip
    out.append(Stage(f"eval/latent-ablation-{EVADER}", S + "evaluate", ev, needs))
    return out, runs, out[-1].name


ARCH_LABELS = ("reactive", "lookback", "lookahead-teacher", "lookahead")


def histories_of(records: dict, runs: dict, curves_to: Path | None = None) -> dict:
    """{label: {seed: training history}} of the runs; the lookahead curve is its teacher's PPO,
    then the DAgger. curves_to: write each run's own curve there (CSV)."""
    histories: dict[str, dict[int, list]] = {}
    for (label, seed), name in runs.items():
        folder = Path(records[name]["folder"])
        history = checkpoints.load(folder / "checkpoint.pt")["history"]
        if curves_to is not None:
            file = "lookahead-student" if label == "lookahead" else label
            curves.write_csv(history, curves_to / f"curves_{file}_s{seed}.csv")
        if label == "lookahead":
            t_hist = histories["lookahead-teacher"][seed]
            t_end, s_end = t_hist[-1]["wall_s"], t_hist[-1]["env_steps"]
            history = [
                {**r, "wall_s": r["wall_s"] + t_end, "env_steps": r["env_steps"] + s_end}
                for r in history
            ]
        histories.setdefault(label, {})[seed] = history
    return histories


def steps_to(rows, key: str, level: float, smooth: int = 1) -> tuple[float, bool]:
    """(env steps of the first row whose `key`, averaged over it and the smooth - 1 rows with
    a value before it, reaches `level`; whether it did). A run that never does gives its last
    row's env steps: a lower bound, so a ratio stays conservative rather than infinite."""
    seen = []
    for r in rows:
        v = r.get(key, math.nan)
        if not math.isfinite(v):
            continue
        seen.append(v)
        if np.mean(seen[-smooth:]) >= level:
            return float(r["env_steps"]), True
    return (float(rows[-1]["env_steps"]) if rows else math.nan), False


#: rows a reward curve is averaged over before it is read against a level (its noise)
REWARD_SMOOTH = 5


def measures(ds, histories: dict, seeds: list[int], capture_level: float) -> dict:
    """Per architecture and seed: mean time-to-capture (uncaptured ICs count as the horizon,
    so a policy cannot look fast by failing the hard ones), capture rate, env steps and
    wall-clock to the probe's capture level, final reward; per seed the C1 speedups in env
    steps (lookahead = its teacher counted to the level, then its student to the level: what
    the lookahead needs had the teacher been stopped there; the teacher alone; the teachers to
    the lower of their two final rewards) and the C2 arrays (seed, ic)."""
    horizon = float(ds.attrs["horizon_s"])
    filled = {
        a: np.stack([ds.time_to_capture.sel(pursuer=f"{a}-s{s}", evader=EVADER)
                     .fillna(horizon).values for s in seeds])
        for a in ARCH_LABELS
    }  # fmt: skip
    ttc = {a: [float(x) for x in filled[a].mean(1)] for a in ARCH_LABELS}
    cap = {
        a: [float(ds.captured.sel(pursuer=f"{a}-s{s}", evader=EVADER).mean()) for s in seeds]
        for a in ttc
    }
    conv = {
        a: [time_to(histories[a][s], "eval_capture_rate", capture_level) for s in seeds]
        for a in ARCH_LABELS
    }
    steps = {
        a: [steps_to(histories[a][s], "eval_capture_rate", capture_level) for s in seeds]
        for a in ARCH_LABELS
    }
    la, la_reached = [], []  # teacher to its level + student to its own (history offset)
    for k, s in enumerate(seeds):
        teacher_end = histories["lookahead-teacher"][s][-1]["env_steps"]
        la.append(steps["lookahead-teacher"][k][0] + steps["lookahead"][k][0] - teacher_end)
        la_reached.append(steps["lookahead-teacher"][k][1] and steps["lookahead"][k][1])
    rew = {a: [final_reward(histories[a][s]) for s in seeds] for a in ARCH_LABELS[:3]}
    by_reward = {"lookback": [], "lookahead-teacher": []}
    reward_reached = []
    for k, s in enumerate(seeds):
        level = min(rew["lookback"][k], rew["lookahead-teacher"][k])
        for a in by_reward:
            got, ok = steps_to(histories[a][s], "reward", level, REWARD_SMOOTH)
            by_reward[a].append(got)
            if a == "lookahead-teacher":
                reward_reached.append(ok)
    lb = [x for x, _ in steps["lookback"]]
    teacher = [x for x, _ in steps["lookahead-teacher"]]
    teacher_reached = [ok for _, ok in steps["lookahead-teacher"]]

    def ratio(tops, bottoms, reached=None):
        """top / bottom per seed; a bottom cut short at its budget would overstate the ratio,
        so that seed drops out (a top cut short only understates it: kept, a lower bound)."""
        reached = reached or [True] * len(bottoms)
        return [x / y if ok and y > 0 else math.nan
                for x, y, ok in zip(tops, bottoms, reached, strict=True)]  # fmt: skip

    return {
        "seeds": seeds,
        "ttc": ttc,
        "capture": cap,
        "time_to_capture_level_s": conv,
        "steps_to_capture_level": {a: [x for x, _ in v] for a, v in steps.items()},
        "reached_capture_level": {a: [ok for _, ok in v] for a, v in steps.items()},
        "lookahead_steps_to_level": la,
        "steps_to_reward_level": by_reward,
        "final_reward": rew,
        # the training budget each run was read at: its last row's env steps
        "budget": {a: [histories[a][s][-1]["env_steps"] for s in seeds] for a in ARCH_LABELS},
        "c1_speedup": ratio(lb, la, la_reached),
        "c1_teacher_speedup": ratio(lb, teacher, teacher_reached),
        "c1_reward_speedup": ratio(
            by_reward["lookback"], by_reward["lookahead-teacher"], reward_reached
        ),  # fmt: skip
        "c2_ratio": ratio(ttc["lookahead"], ttc["reactive"]),
        "filled": filled,
    }


def claims(m: dict, capture_level: float) -> list[Claim]:
    """C1 (speed in env steps: the lookahead with its student, the teacher alone, to a reward
    level; reward) and C2 from measures(), each judged by its rule (studies.verdicts);
    intervals: t over seeds for C1, two-level bootstrap (seeds, then ICs) for C2."""
    reached = m["reached_capture_level"]
    never = {a: sum(not ok for ok in v) for a, v in reached.items() if not all(v)}
    never_txt = (
        " (never reached: "
        + ", ".join(f"{a} {n} of {len(m['seeds'])}" for a, n in never.items())
        + "; a lookback cut short counts at its budget, a lower bound on the ratio; a "
        "lookahead cut short leaves its seed out)"
        if never
        else ""
    )
    level = f"{capture_level:.0%}"
    speed = interval(m["c1_speedup"])
    teacher = interval(m["c1_teacher_speedup"])
    by_reward = interval(m["c1_reward_speedup"])
    la, lb = m["final_reward"]["lookahead-teacher"], m["final_reward"]["lookback"]
    reward = interval([x - y for x, y in zip(la, lb, strict=True)])
    spent = {a: sorted(set(m["budget"][a])) for a in ("lookahead-teacher", "lookback")}
    if spent["lookahead-teacher"] == spent["lookback"] and len(spent["lookback"]) == 1:
        budget = f"at the common budget of {spent['lookback'][0]:.3g} env steps each"
    else:
        budget = "at their budgets of " + " and ".join(
            f"{'-'.join(f'{x:.3g}' for x in sorted({min(v), max(v)}))} env steps ({a})"
            for a, v in spent.items()
        )  # fmt: skip
    fa, fr = m["filled"]["lookahead"], m["filled"]["reactive"]
    c2 = resample(lambda a, r: float(a.mean() / r.mean()), fa, fr)
    return [
        judge("C1 speed", "lookahead converges ~10x faster than lookback",
              f"lookback / lookahead env steps to {level} probe capture (the teacher counted "
              f"to its level, then the student): {fmt(speed)}{never_txt}",
              f"lookback / lookahead env steps to {level} capture", speed),
        judge("C1 speed, teacher alone", "(the lookahead PPO teacher without its student)",
              f"lookback / lookahead-teacher env steps to {level}: {fmt(teacher)}",
              f"lookback / lookahead-teacher env steps to {level} capture", teacher),
        judge("C1 speed, reward", "lookahead converges ~10x faster than lookback",
              f"lookback / lookahead-teacher env steps to the lower final reward of the two "
              f"(mean of {REWARD_SMOOTH} rows): {fmt(by_reward)}",
              "lookback / lookahead-teacher env steps to a reward level", by_reward),
        judge("C1 reward", "lookahead converges to a higher reward than lookback",
              f"final reward {budget}: lookahead teacher {fmt(interval(la), 1)} vs lookback "
              f"{fmt(interval(lb), 1)}", "final reward, lookahead teacher - lookback", reward),
        judge("C2", "future supervision quarters the capture time vs reactive (ratio ~0.25)",
              f"lookahead / reactive mean time-to-capture: {fmt(c2)}",
              "lookahead / reactive mean time-to-capture", c2),
    ]  # fmt: skip


#: the ablation's own options (default: its preset's size, SIZES)
OPTIONS = ("iterations", "num_envs", "student_iterations", "eval_every", "probe_ics", "ics",
           "capture_level")  # fmt: skip


def add_arguments(ap) -> tuple[str, ...]:
    for name in OPTIONS:
        kind = float if name == "capture_level" else int
        flag = "--" + name.replace("_", "-")
        ap.add_argument(flag, type=kind, help=f"default: the preset's {name} (SIZES)")
    return OPTIONS


def sizes_of(plan: Plan) -> argparse.Namespace:
    """The ablation's sizes: its preset's (SIZES[--preset]), with the options given."""
    given = {k: v for k, v in plan.options.items() if v is not None}
    return argparse.Namespace(**{**SIZES[plan.p["size"]], **given})


def build(plan: Plan) -> tuple[dict, str, float]:
    """The ablation's stages added to the plan; (its runs, its evaluation, capture level)."""
    sizes = sizes_of(plan)
    added, runs, eval_stage = stages(sizes, plan.p["seeds"], plan.variant)
    for stage in added:
        if stage.run.endswith(":teacher"):  # every config is checked before anything trains
            TeacherConfig(**stage.config["values"])
        plan.add(stage)
    return runs, eval_stage, sizes.capture_level


def main(argv=None) -> int:
    got = run_study(PROG, __doc__, "results/latent_ablation", argv, build, add_arguments)
    if isinstance(got, int):
        return got
    args, argv, plan, (runs, eval_stage, capture_level), records = got
    sizes, seeds, out = sizes_of(plan), plan.p["seeds"], args.out
    histories = histories_of(records, runs, out)
    ds = xr.load_dataset(Path(records[eval_stage]["folder"]) / EVAL_FILE, engine="h5netcdf")

    # ---------------------------------------------------------------- evaluation
    write_netcdf(
        ds.drop_vars(
            [
                v
                for v in ds.data_vars
                if v.endswith("_state") or v in ("pursuer_control", "evader_control", "future")
            ]
        ),
        out / "eval.nc",
    )
    s0 = seeds[0]
    show = [f"{a}-s{s0}" for a in ("reactive", "lookback", "lookahead")]
    fig = capture_heatmaps(ds.sel(pursuer=show), out / "heatmaps.png")
    plt.close(fig)
    _trajectories(ds, show, out / "trajectories.png")

    # ---------------------------------------------------------------- curves
    runs = {f"{k} s{s}": h for k, by in histories.items() for s, h in by.items()}
    curves.plot_curves(runs, out / "curves.png", ("reward", "capture_rate", "eval_capture_rate"))

    # ---------------------------------------------------------------- claims
    m = measures(ds, histories, seeds, capture_level)
    ttc, cap, conv, rew = m["ttc"], m["capture"], m["time_to_capture_level_s"], m["final_reward"]
    lines = [
        "# Latent-intent ablation vs the Dubins evader (true state)",
        "",
        f"Seeds {seeds}; PPO {sizes.iterations} iterations x {sizes.num_envs} envs x 10 steps "
        f"(preset {sizes.preset} networks); lookahead = full-mode DAgger student "
        f"({sizes.student_iterations} iterations) of a PPO lookahead teacher. Evaluation: "
        f"{sizes.ics} ICs (seed 0). Intervals: mean [95 % t-interval] over seeds. The lookahead's "
        "env steps: its teacher's to the level, then its student's; wall-clock (a secondary "
        "column, on a shared 2-core CPU) adds the teacher's whole run.",
        "",
        "| arch | capture rate | mean time-to-capture [s] (uncaptured = 20 s) | final reward | "
        f"env steps to {capture_level:.0%} probe capture | wall-clock to it [s] |",
        "|---|---|---|---|---|---|",
    ]
    steps = dict(m["steps_to_capture_level"], lookahead=m["lookahead_steps_to_level"])
    for a in ("reactive", "lookback", "lookahead-teacher", "lookahead"):
        conv_a = conv.get(a)
        conv_txt = (
            "n/a"
            if conv_a is None
            else (
                fmt(interval(conv_a), 0)
                + (
                    f" ({sum(not math.isfinite(x) for x in conv_a)} never)"
                    if not all(map(math.isfinite, conv_a))
                    else ""
                )
            )
        )
        lines.append(
            f"| {a} | {fmt(interval(cap[a]), 3)} | {fmt(interval(ttc[a]))} | "
            f"{fmt(interval(rew[a]), 1) if a in rew else 'n/a'} | {fmt(interval(steps[a]), 0)} | "
            f"{conv_txt} |"
        )
    lines += [
        "",
        *CLAIMS_HEAD,
        *(c.row() for c in claims(m, capture_level)),
        "",
        summary(ds),
    ]
    kept = {k: v for k, v in m.items() if k != "filled"}
    write_text(out / "claims.json", json.dumps(kept, indent=2) + "\n")
    return finish(out, PROG, argv, [*lines, ""], "claims.md")


def _trajectories(ds, pursuers, path):
    """One example episode per architecture on the same IC (the first the reactive policy
    needs longest for, among those all capture)."""
    t = ds.time_to_capture.sel(evader=EVADER, pursuer=pursuers).values
    ok = np.isfinite(t).all(0)
    ic = int(np.argmax(np.where(ok, t[0], -1))) if ok.any() else 0
    fig, axes = plt.subplots(
        1, len(pursuers), figsize=(5 * len(pursuers), 4.6), constrained_layout=True
    )
    for ax, p in zip(np.atleast_1d(axes), pursuers, strict=True):
        ep = episode(ds, p, EVADER, ic)
        ax.plot(ep["p"][:, 0], ep["p"][:, 1], color="tab:blue", label="pursuer")
        ax.plot(ep["e"][:, 0], ep["e"][:, 1], color="tab:red", label="evader")
        draw_snapshot(ax, ep, ep["last"])
        ttc = ep["ttc"]
        ax.set_title(f"{p}: IC {ic}, t = {ttc:.1f} s" if math.isfinite(ttc) else f"{p}: IC {ic}")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=8)
    save_figure(fig, path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
