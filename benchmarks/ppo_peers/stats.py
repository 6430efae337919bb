"""The statistics of benchmarks.ppo_peers: per learner over its seeds, from the runs' greedy
evaluation rows (benchmarks.ppo_peers.runs): first iterations / env steps / wall-clock at the
capture target, final capture rates, and the ablations' and the pooled seeds' numbers."""

from __future__ import annotations

import math

import numpy as np

LEARNERS = ("ours", "rsl_rl")  # the two compared; every other learner is an ablation


def first_hit(rows, target: float) -> dict | None:
    return next((r for r in rows if r["eval_capture_rate"] >= target), None)


def summarise(runs: list[dict], target: float) -> dict:
    out = {}
    for name in dict.fromkeys(r["learner"] for r in runs):
        mine = [r for r in runs if r["learner"] == name]
        hits = [first_hit(r["rows"], target) for r in mine]
        ok = [h for h in hits if h is not None]
        finals = [r["rows"][-1]["eval_capture_rate"] for r in mine]
        out[name] = {
            "seeds": [r["seed"] for r in mine],
            "final_capture": finals,
            "final_capture_mean": float(np.mean(finals)),
            "final_mean_ttc_mean": float(
                np.nanmean([r["rows"][-1]["eval_mean_ttc"] for r in mine])
            ),
            "reached": len(ok),
            "steps_to_target": [h and h["env_steps"] for h in hits],
            "wall_s_to_target": [h and h["wall_s"] for h in hits],
            "iterations_to_target": [h and h["iteration"] for h in hits],
            "steps_to_target_mean": float(np.mean([h["env_steps"] for h in ok])) if ok else None,
            "wall_s_to_target_mean": float(np.mean([h["wall_s"] for h in ok])) if ok else None,
            "train_wall_s_mean": float(np.mean([r["train_wall_s"] for r in mine])),
            "s_per_iteration_mean": float(
                np.mean([r["train_wall_s"] / r["rows"][-1]["iteration"] for r in mine])
            ),
            "final_lr_mean": float(np.mean([r["per_iteration"]["lr"][-1] for r in mine])),
            "final_std_mean": float(np.mean([r["per_iteration"]["action_std"][-1] for r in mine])),
        }
    return out


def summarise_at(runs: list[dict], target: float, iterations: int) -> dict:
    """Every learner over its first `iterations` (the ablations' length)."""
    out = {}
    for name in dict.fromkeys(r["learner"] for r in runs):
        mine = [r for r in runs if r["learner"] == name]
        rows = [[x for x in r["rows"] if x["iteration"] <= iterations] for r in mine]
        hits = [first_hit(rw, target) for rw in rows]
        ok = [h["iteration"] for h in hits if h is not None]
        out[name] = {
            "capture_at": [rw[-1]["eval_capture_rate"] for rw in rows],
            "capture_at_mean": float(np.mean([rw[-1]["eval_capture_rate"] for rw in rows])),
            "iterations_to_target": [h and h["iteration"] for h in hits],
            "reached": len(ok),
            "iterations_to_target_mean": float(np.mean(ok)) if ok else None,
            "seeds": len(mine),
        }
    return out


def pooled(res: dict) -> dict:
    """Iterations to the target within the first K (the ablations' length; a miss counts as
    K + 2) over the seeds of the main run and of the confirmation run, per learner, and paired
    with rsl_rl on the same seed."""
    k, t = res["args"]["ablation_iterations"], res["target"]
    runs = res["runs"] + res["confirmation"]["runs"]

    def its(run):
        h = first_hit([r for r in run["rows"] if r["iteration"] <= k], t)
        return h["iteration"] if h else k + 2

    base = {r["seed"]: its(r) for r in runs if r["learner"] == "rsl_rl"}
    out = {}
    for name in dict.fromkeys(r["learner"] for r in runs):
        mine = {r["seed"]: its(r) for r in runs if r["learner"] == name}
        v = np.array(list(mine.values()), float)
        d = np.array([mine[s] - base[s] for s in mine if s in base], float)
        sem = lambda x: float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else math.nan  # noqa: E731
        out[name] = {
            "seeds": sorted(mine),
            "iterations": [mine[s] for s in sorted(mine)],
            "mean": float(v.mean()),
            "sem": sem(v),
            "paired_vs_rsl_rl": float(d.mean()) if len(d) else math.nan,
            "paired_sem": sem(d),
        }
    return out
