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
from studies.tables import CLAIMS_HEAD, Claim, fmt  # noqa: E402
from studies.tables import t_interval as interval  # noqa: E402

PROG = "python -m studies.latent_ablation"
EVADER = "dubins"
#: the ablation's sizes: "default" is its CLI's; studies.claims runs each at its preset's
SIZES = {
    "smoke": dict(preset="smoke", iterations=4, num_envs=32, student_iterations=4, eval_every=2,
                  probe_ics=20, ics=20, capture_level=0.95),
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
            out.append(Stage(name, S + "teacher", {"values": values}))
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
        out.append(Stage(name, S + "student", {"values": values}, {"teacher": teacher}))
        runs["lookahead", seed] = name
        for label in ("reactive", "lookback", "lookahead-teacher", "lookahead"):
            key = f"{label}-s{seed}"
            kind = "student" if label == "lookahead" else "teacher"
            specs.append({"kind": kind, "label": key, "input": key})
            needs[key] = runs[label, seed]
    ev = {"pursuers": specs, "evaders": [EVADER], "ics": args.ics, "sensing": False,
          "trajectories": True, **({"world": world} if world else {})}  # fmt: skip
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


def measures(ds, histories: dict, seeds: list[int], capture_level: float) -> dict:
    """Per architecture and seed: mean time-to-capture (uncaptured ICs count as the horizon,
    so a policy cannot look fast by failing the hard ones), capture rate, wall-clock to the
    capture level, final reward; and per seed the C1 speedup and the C2 ratio."""
    horizon = float(ds.attrs["horizon_s"])
    ttc = {
        a: [
            float(ds.time_to_capture.sel(pursuer=f"{a}-s{s}", evader=EVADER).fillna(horizon).mean())
            for s in seeds
        ]
        for a in ARCH_LABELS
    }
    cap = {
        a: [float(ds.captured.sel(pursuer=f"{a}-s{s}", evader=EVADER).mean()) for s in seeds]
        for a in ttc
    }
    conv = {
        a: [time_to(histories[a][s], "eval_capture_rate", capture_level) for s in seeds]
        for a in ARCH_LABELS
    }
    rew = {a: [final_reward(histories[a][s]) for s in seeds] for a in ARCH_LABELS[:3]}
    speedup = [
        lb / la if math.isfinite(la) and la > 0 else math.nan
        for lb, la in zip(conv["lookback"], conv["lookahead"], strict=True)
    ]
    ratio = [a / r for a, r in zip(ttc["lookahead"], ttc["reactive"], strict=True)]
    return {"seeds": seeds, "ttc": ttc, "capture": cap, "time_to_capture_level_s": conv,
            "final_reward": rew, "c1_speedup": speedup, "c2_ratio": ratio}  # fmt: skip


def claims(m: dict, capture_level: float) -> list[Claim]:
    """C1 (speed, the teacher alone, reward) and C2 from measures(); intervals over seeds."""
    conv, rew, seeds = m["time_to_capture_level_s"], m["final_reward"], m["seeds"]
    finite = [x for x in m["c1_speedup"] if math.isfinite(x)]
    never_lb = sum(not math.isfinite(x) for x in conv["lookback"])
    never_la = sum(not math.isfinite(x) for x in conv["lookahead"])
    c1_speed = interval(finite)
    if never_la == len(seeds):
        c1_speed_holds = "no (lookahead never reached the level)"
    elif never_lb == len(seeds):
        c1_speed_holds = "yes (lookback never reached the level)"
    elif c1_speed[0] >= 10:
        c1_speed_holds = "yes"
    elif c1_speed[0] > 1:
        c1_speed_holds = "partly: faster, not 10x"
    else:
        c1_speed_holds = "no"
    pairs = zip(conv["lookback"], conv["lookahead-teacher"], strict=True)
    teacher_speed = interval([b / a for b, a in pairs if math.isfinite(a + b) and a > 0])
    la, lb = rew["lookahead-teacher"], rew["lookback"]
    c1_holds_reward = np.mean(la) > np.mean(lb)
    c2 = interval(m["c2_ratio"])
    never = f" (lookback never reached it in {never_lb} seeds)" if never_lb else ""
    level = f"{capture_level:.0%}"
    return [
        Claim("C1 speed", "lookahead converges ~10x faster than lookback (wall-clock)",
              f"lookback / lookahead time to {level} probe capture: {fmt(c1_speed)}{never}",
              c1_speed_holds, f"lookback / lookahead time to {level} capture", c1_speed),
        Claim("C1 speed, teacher alone", "(not a paper claim: the lookahead PPO teacher without "
              "the student's DAgger time)",
              f"lookback / lookahead-teacher time: {fmt(teacher_speed)}", "-",
              "lookback / lookahead-teacher time", teacher_speed),
        Claim("C1 reward", "lookahead converges to a higher reward than lookback",
              f"final reward lookahead teacher {fmt(interval(la), 1)} vs lookback "
              f"{fmt(interval(lb), 1)}", "yes" if c1_holds_reward else "no",
              "final reward, lookahead teacher - lookback",
              interval([x - y for x, y in zip(la, lb, strict=True)])),
        Claim("C2", "future supervision quarters the capture time vs reactive (ratio ~0.25)",
              f"lookahead / reactive mean time-to-capture: {fmt(c2)}",
              "yes" if c2[0] <= 0.3 else ("partly: shorter, not quartered" if c2[0] < 1 else "no"),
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
        f"{sizes.ics} ICs (seed 0). Intervals: mean [95 % t-interval] over seeds. Wall-clock on "
        "a shared 2-core CPU.",
        "",
        "| arch | capture rate | mean time-to-capture [s] (uncaptured = 20 s) | final reward | "
        f"time to {capture_level:.0%} probe capture [s] |",
        "|---|---|---|---|---|",
    ]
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
            f"{fmt(interval(rew[a]), 1) if a in rew else 'n/a'} | {conv_txt} |"
        )
    lines += [
        "",
        *CLAIMS_HEAD,
        *(c.row() for c in claims(m, capture_level)),
        "",
        summary(ds),
    ]
    write_text(out / "claims.json", json.dumps(m, indent=2) + "\n")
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
