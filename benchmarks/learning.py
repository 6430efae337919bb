"""Learning benchmark (issue 4 targets), on whatever machine runs it:

    python -m benchmarks.learning [--preset quick] [--seed 0] [--ics 500] [--device cpu]

1. the clairvoyant bound of the evaluation ICs vs the random evader (learning.eval.clairvoyant);
2. the preset's lookahead teacher trained against the random evader, probed every eval_every
   iterations on the ICs: minutes of training wall-clock until >= 99 % capture with a mean
   time-to-capture within 1.15x the clairvoyant bound (mean over ICs of t / t_clairvoyant);
3. that teacher against the game evader (and dubins, straight), with the HJI optimum per IC;
4. the partial-observation DAgger student of that teacher (FOV 1.54 rad, KF estimate) vs the
   random evader, and against pure pursuit on the same KF estimate vs random, dubins, straight.

Writes results/benchmarks/learning.{md,json} and the two training-curve PNGs; the runs
themselves (checkpoints) go to cache/benchmarks/learning/. Game parts need the value tube
(hjreach cache; solved on first use).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.report import RESULTS, machine
from core.atomic import write_text
from learning.agents.learned import StudentPursuer, TeacherPursuer
from learning.eval.evaluate import evaluate, summary
from learning.training import curves
from learning.training.student import StudentConfig
from learning.training.student import train as train_student
from learning.training.teacher import TeacherConfig, greedy_episodes
from learning.training.teacher import train as train_teacher
from learning.world.sensing import SensingConfig

CAPTURE_TARGET, RATIO_TARGET = 0.99, 1.15


def _ratio(t: np.ndarray, bound: np.ndarray) -> float:
    ok = np.isfinite(t) & np.isfinite(bound)
    return float(np.mean(t[ok] / bound[ok])) if ok.any() else math.nan


def _nanmean(a) -> float:
    a = np.asarray(a, float)
    return float(np.nanmean(a)) if np.isfinite(a).any() else math.nan


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.learning")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ics", type=int, default=500)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--student-minutes", type=float, default=10.0)
    ap.add_argument("--runs", type=Path, default=Path("cache/benchmarks/learning"))
    ap.add_argument("--results", type=Path, default=RESULTS)
    ap.add_argument("--no-game", action="store_true", help="skip the game evader")
    return ap.parse_args(argv)


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def clairvoyant_bound(n: int) -> tuple[np.ndarray, dict]:
    """1. The clairvoyant bound of the random evader's realised paths on the evaluation ICs."""
    t = time.perf_counter()
    cv = evaluate(["pure-pursuit"], ["random"], n, 0, sensing=None, clairvoyant=True)
    bound = cv.clairvoyant_time.sel(evader="random").values
    return bound, {
        "clairvoyant_mean_time": _nanmean(bound),
        "clairvoyant_s": time.perf_counter() - t,
    }


def train_teacher_target(args, bound: np.ndarray) -> tuple[dict, Path, dict]:
    """2. The lookahead teacher vs random, probed on the ICs while it trains: its training
    result, its run directory and the minutes to the targets (its curves written)."""
    n = args.ics
    tcfg = TeacherConfig.from_preset(
        args.preset,
        evader="random",
        arch="lookahead",
        seed=args.seed,
        eval_ics=n,
        device=args.device,
    )

    def probe(policy):
        out = greedy_episodes(policy, tcfg, n)
        ttc = out["time_to_capture"]
        return {
            "eval_capture_rate": float(out["captured"].mean()),
            "eval_mean_ttc": _nanmean(ttc),
            "eval_clairvoyant_ratio": _ratio(ttc, bound),
        }

    teacher_dir = args.runs / f"teacher-lookahead-random-s{args.seed}"
    tres = train_teacher(tcfg, teacher_dir, resume=False, probe=probe)
    hist = tres["history"]
    probes = [r for r in hist if "eval_capture_rate" in r]
    hit = [
        r
        for r in probes
        if r["eval_capture_rate"] >= CAPTURE_TARGET and r["eval_clairvoyant_ratio"] <= RATIO_TARGET
    ]
    hit99 = [r for r in probes if r["eval_capture_rate"] >= CAPTURE_TARGET]
    curves.plot_curves(
        {"lookahead teacher vs random": hist},
        args.results / "learning_teacher_curves.png",
        ("reward", "capture_rate", "eval_capture_rate", "eval_clairvoyant_ratio", "value_loss"),
    )
    return (
        tres,
        teacher_dir,
        {
            "teacher_train_minutes": hist[-1]["wall_s"] / 60,
            "teacher_iterations": hist[-1]["iteration"],
            "teacher_env_steps": hist[-1]["env_steps"],
            "minutes_to_target": hit[0]["wall_s"] / 60 if hit else None,
            "minutes_to_99_capture": hit99[0]["wall_s"] / 60 if hit99 else None,
        },
    )


def _capture_and_time(sel, key: str, ev: str) -> dict:
    """{key}_capture_rate_{ev} and {key}_mean_time_to_capture_{ev} of one pursuer x evader."""
    return {
        f"{key}_capture_rate_{ev}": float(sel.captured.mean()),
        f"{key}_mean_time_to_capture_{ev}": _nanmean(sel.time_to_capture),
    }


def measure_teacher(policy, bound: np.ndarray, n: int, game: bool) -> tuple[dict, list[str]]:
    """3. The final teacher on the ICs: random (with the bound), dubins, straight and (game)
    the game evader with the HJI optimum per IC -> its numbers and its tables."""
    res: dict = {}
    teacher = ("lookahead-teacher", lambda: TeacherPursuer(policy))
    final = evaluate([teacher], ["random", "dubins", "straight"], n, 0, sensing=None)
    sel = final.sel(pursuer="lookahead-teacher", evader="random")
    ttc = sel.time_to_capture.values
    res["capture_rate"] = float(sel.captured.mean())
    res["mean_time_to_capture"] = _nanmean(ttc)
    res["clairvoyant_ratio"] = _ratio(ttc, bound)
    res["clairvoyant_ratio_of_means"] = res["mean_time_to_capture"] / _nanmean(
        bound[np.isfinite(ttc)]
    )
    for ev in ("dubins", "straight"):
        res |= _capture_and_time(final.sel(pursuer="lookahead-teacher", evader=ev), "teacher", ev)
    tables = ["### Teacher (true state)", summary(final)]
    if game:
        t = time.perf_counter()
        g = evaluate([teacher, "game"], ["game"], n, 0, sensing=None, hji=True)
        res["game_eval_s"] = time.perf_counter() - t
        for p, key in (("lookahead-teacher", "teacher"), ("game", "hji_pursuer")):
            s = g.sel(pursuer=p, evader="game")
            res |= _capture_and_time(s, key, "game")
            res[f"{key}_median_ratio_to_hji_game"] = float(np.nanmedian(s.ratio_to_hji.values))
        res["hji_mean_time_game"] = _nanmean(g.hji_time)
        tables += ["### Against the game evader (HJI optimum per IC)", summary(g)]
    return res, tables


def train_student_target(args, teacher_dir: Path) -> tuple[dict, dict]:
    """4a. The partial-observation DAgger student of that teacher for <= student_minutes: its
    training result and its minutes to 97 % capture (its curves written)."""
    scfg = StudentConfig.from_preset(
        args.preset,
        teacher=str(teacher_dir / "checkpoint.pt"),
        mode="partial",
        seed=args.seed,
        eval_ics=args.ics,
        max_minutes=args.student_minutes,
        device=args.device,
    )
    sres = train_student(scfg, args.runs / f"student-partial-random-s{args.seed}", resume=False)
    hist = sres["history"]
    s_probes = [r for r in hist if "eval_capture_rate" in r]
    s_hit = [r for r in s_probes if r["eval_capture_rate"] >= 0.97]
    curves.plot_curves(
        {"partial student vs random": hist},
        args.results / "learning_student_curves.png",
        ("capture_rate", "eval_capture_rate", "action_loss", "latent_loss"),
    )
    return sres, {
        "student_train_minutes": hist[-1]["wall_s"] / 60,
        "student_iterations": hist[-1]["iteration"],
        "student_minutes_to_97_capture": s_hit[0]["wall_s"] / 60 if s_hit else None,
    }


def measure_student(student, n: int) -> tuple[dict, list[str]]:
    """4b. The student against pure pursuit on the same KF estimate vs random, dubins and
    straight -> its numbers and its table."""
    se = evaluate(
        [("partial-student", lambda: StudentPursuer(student)), "pure-pursuit-kf"],
        ["random", "dubins", "straight"],
        n,
        0,
        sensing=SensingConfig(),
    )
    res: dict = {
        "student_capture_rate": float(
            se.captured.sel(pursuer="partial-student", evader="random").mean()
        )
    }
    for ev in ("random", "dubins", "straight"):
        for p, key in (("partial-student", "student"), ("pure-pursuit-kf", "pure_pursuit_kf")):
            res |= _capture_and_time(se.sel(pursuer=p, evader=ev), key, ev)
        res[f"student_beats_pure_pursuit_kf_{ev}"] = bool(
            res[f"student_capture_rate_{ev}"] > res[f"pure_pursuit_kf_capture_rate_{ev}"]
            or (
                res[f"student_capture_rate_{ev}"] == res[f"pure_pursuit_kf_capture_rate_{ev}"]
                and res[f"student_mean_time_to_capture_{ev}"]
                < res[f"pure_pursuit_kf_mean_time_to_capture_{ev}"]
            )
        )
    return res, ["### Partial-observation student vs pure pursuit on the KF estimate", summary(se)]


def targets(res: dict) -> dict[str, bool]:
    """The issue 4 targets, met or not."""
    return {
        "teacher >= 99 % capture": res["capture_rate"] >= CAPTURE_TARGET,
        "teacher mean t within 1.15x clairvoyant": res["clairvoyant_ratio"] <= RATIO_TARGET,
        "target reached within 3 min": res["minutes_to_target"] is not None
        and res["minutes_to_target"] <= 3,
        "student >= 97 % capture vs random": res["student_capture_rate"] >= 0.97,
        **{
            f"student beats pure-pursuit-kf vs {ev}": res[f"student_beats_pure_pursuit_kf_{ev}"]
            for ev in ("random", "dubins", "straight")
        },
    }


def markdown(res: dict, tables: list[str], args) -> str:
    n = res["n_ic"]
    fmt = lambda v: "n/a" if v is None else f"{v:.2f}"  # noqa: E731
    md = [
        "# Learning benchmark",
        "",
        f"Machine: {res['machine']}. Preset `{args.preset}`, seed {args.seed}, {n} evaluation ICs "
        "(seed 0). Wall-clock is training time on this machine, shared with other jobs, "
        "including the evaluation probes.",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| teacher capture rate vs random | {res['capture_rate']:.3f} |",
        f"| teacher mean time-to-capture [s] | {res['mean_time_to_capture']:.2f} |",
        f"| clairvoyant bound, mean [s] | {res['clairvoyant_mean_time']:.2f} |",
        f"| mean over ICs of t / t_clairvoyant | {res['clairvoyant_ratio']:.3f} |",
        f"| minutes to >= 99 % capture and <= 1.15x | {fmt(res['minutes_to_target'])} |",
        f"| minutes to >= 99 % capture | {fmt(res['minutes_to_99_capture'])} |",
        f"| teacher training [min] ({res['teacher_iterations']} iterations) | "
        f"{res['teacher_train_minutes']:.2f} |",
        f"| student DAgger [min] ({res['student_iterations']} iterations) | "
        f"{res['student_train_minutes']:.2f} |",
        "| student capture rate vs random (partial, FOV 1.54) | "
        f"{res['student_capture_rate']:.3f} |",
    ]
    if not args.no_game:
        md += [
            f"| teacher capture rate vs game | {res['teacher_capture_rate_game']:.3f} |",
            f"| teacher median t / t_HJI vs game | {res['teacher_median_ratio_to_hji_game']:.2f} |",
        ]
    md += ["", "## Targets", "", "| target | met |", "|---|---|"]
    md += [f"| {k} | {'yes' if v else 'no'} |" for k, v in res["targets"].items()]
    md += ["", *[x for tab in tables for x in (tab, "")]]
    return "\n".join(md)


def write_report(res: dict, tables: list[str], args) -> str:
    """results/.../learning.json and learning.md -> the Markdown."""
    write_text(args.results / "learning.json", json.dumps(res, indent=2) + "\n")
    md = markdown(res, tables, args)
    write_text(args.results / "learning.md", md)
    return md


def main(argv=None) -> int:
    args = parse_args(argv)
    torch.set_num_threads(1)
    n = args.ics
    res: dict = {"machine": machine(), "preset": args.preset, "seed": args.seed, "n_ic": n}
    bound, numbers = clairvoyant_bound(n)
    res |= numbers
    log(f"clairvoyant bound: mean {res['clairvoyant_mean_time']:.2f} s")
    tres, teacher_dir, numbers = train_teacher_target(args, bound)
    res |= numbers
    log(f"teacher: {res['teacher_train_minutes']:.1f} min, target at {res['minutes_to_target']}")
    numbers, tables = measure_teacher(tres["policy"], bound, n, game=not args.no_game)
    res |= numbers
    log(json.dumps({k: v for k, v in res.items() if "capture" in k}))
    sres, numbers = train_student_target(args, teacher_dir)
    res |= numbers
    numbers, student_tables = measure_student(sres["student"], n)
    res |= numbers
    res["targets"] = targets(res)
    print(write_report(res, tables + student_tables, args))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
