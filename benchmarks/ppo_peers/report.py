"""The report of benchmarks.ppo_peers: results/benchmarks/ppo_peers.json (the runs and their
statistics), .png (capture curves) and .md (the tables and what is matched)."""

from __future__ import annotations

import itertools
import json
import math
import re
from pathlib import Path

import numpy as np

from benchmarks.ppo_peers.stats import LEARNERS, pooled
from core.atomic import save_figure, write_text
from learning.training.teacher import TeacherConfig


def write(res: dict, args) -> int:
    """Write the .json, .png and .md of res into args.results, with args.finding's section and
    args.confirmation's runs pooled in (each where given)."""
    if args.finding is not None:
        res["finding"] = args.finding.read_text().strip()
    if args.confirmation is not None:
        c = json.loads(args.confirmation.read_text())
        res["confirmation"] = {k: c[k] for k in ("command", "args", "total_s", "runs")}
        res["pooled"] = pooled(res)
    args.results.mkdir(parents=True, exist_ok=True)
    # lists of numbers on one line each: the file stays readable and small
    text = re.sub(
        r"\[[-0-9.eE,\snul]*\]",
        lambda m: "[" + ", ".join(m.group(0)[1:-1].split()).replace(",,", ",") + "]",
        json.dumps(_rounded(res), indent=1),
    )
    write_text(args.results / "ppo_peers.json", text + "\n")
    plot(res["runs"], args.results / "ppo_peers.png", res["target"])
    write_text(args.results / "ppo_peers.md", markdown(res))
    return 0


def _rounded(x):
    if isinstance(x, float):
        return float(f"{x:.5g}") if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_rounded(v) for v in x]
    return x


def plot(runs: list[dict], path: Path, target: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["learner"] for r in runs))
    ablations = [n for n in names if n not in LEARNERS]
    nrows = 2 if ablations else 1
    fig, axes = plt.subplots(nrows, 2, figsize=(11, 4 * nrows), squeeze=False,
                             constrained_layout=True)  # fmt: skip
    cycle = itertools.cycle(plt.rcParams["axes.prop_cycle"].by_key()["color"])
    colors = dict(zip(names, cycle, strict=False))  # more learners than colours: they repeat
    for run in runs:
        if run["learner"] not in LEARNERS:
            continue
        rows = run["rows"]
        cap = [r["eval_capture_rate"] for r in rows]
        lab = f"{run['learner']} seed {run['seed']}"
        style = dict(color=colors[run["learner"]], alpha=0.8, lw=1.2,
                     ls=("-", "--", ":", "-.")[run["seed"] % 4])  # fmt: skip
        axes[0, 0].plot([r["env_steps"] / 1e6 for r in rows], cap, label=lab, **style)
        axes[0, 1].plot([r["wall_s"] for r in rows], cap, label=lab, **style)
    axes[0, 0].set_xlabel("env steps [millions]")
    axes[0, 1].set_xlabel("training wall-clock [s] (evaluation excluded)")
    for ax in axes[0]:
        ax.set_ylabel("greedy capture rate (fixed ICs)")
        ax.axhline(target, color="grey", lw=0.6, ls="--")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=2, loc="lower right")
    axes[0, 0].set_title("capture vs env steps (all seeds)")
    axes[0, 1].set_title("capture vs wall-clock (all seeds)")
    if ablations:
        for ax, key, xl in ((axes[1, 0], "env_steps", "env steps [millions]"),
                            (axes[1, 1], "iteration", "iteration")):  # fmt: skip
            for name in names:
                mine = [r for r in runs if r["learner"] == name]
                n = min(len(r["rows"]) for r in mine)
                x = np.array([r[key] for r in mine[0]["rows"][:n]], float)
                if key == "env_steps":
                    x = x / 1e6
                y = np.mean([[r["eval_capture_rate"] for r in m["rows"][:n]] for m in mine], 0)
                ax.plot(x, y, label=f"{name} (mean of {len(mine)})", color=colors[name],
                        lw=2 if name in LEARNERS else 1.2)  # fmt: skip
            ax.set_xlabel(xl)
            ax.set_ylabel("greedy capture rate, seed mean")
            ax.axhline(target, color="grey", lw=0.6, ls="--")
            ax.set_ylim(0, 1.02)
            ax.grid(alpha=0.3)
        axes[1, 0].legend(fontsize=7, loc="lower right")
        axes[1, 0].set_title("ablations: what differs, undone one at a time")
        axes[1, 1].set_xlim(0, 30)
        axes[1, 1].set_title("ablations, first 30 iterations")
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def _fmt(x, f="{:.0f}") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f.format(x)


def markdown(res: dict) -> str:
    a, s, t = res["args"], res["summary"], res["target"]
    full = TeacherConfig.PRESETS["quick"]["iterations"]
    reduced = f" of the preset's {full}" if a["iterations"] < full else ""
    lines = [
        "# Our PPO vs rsl_rl's PPO (lookahead teacher vs random evader)",
        "",
        f"Command: `{res['command']}`",
        "",
        f"Machine: {res['machine']}; torch {res['torch']}, rsl-rl-lib {res['rsl_rl']}, "
        f"{a['threads']} torch thread(s), CPU, shared with other jobs (wall-clock is noisy). "
        f"Runs of a seed are interleaved so that load falls on both alike.",
        "",
        f"Setup: preset `quick` (num_envs {a['num_envs']}, 10 steps per env = "
        f"{a['num_envs'] * 10} env steps per iteration, {a['iterations']} iterations"
        f"{reduced}), seeds "
        f"{', '.join(map(str, a['seeds']))}. Greedy capture rate on {a['ics']} fixed ICs (seed 0) "
        f"every {a['eval_every']} iterations; wall-clock is training time with the evaluations "
        f"taken out. Target: capture >= {t}.",
        "",
        "| learner | final capture (mean) | per seed | seeds reaching target | "
        "env steps to target (mean) | wall s to target (mean) | iterations to target | "
        "s / iteration |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, v in s.items():
        if name not in LEARNERS:
            continue
        per = ", ".join(f"{c:.3f}" for c in v["final_capture"])
        its = ", ".join(_fmt(i) for i in v["iterations_to_target"])
        lines.append(
            f"| {name} | {v['final_capture_mean']:.3f} | {per} | {v['reached']}/"
            f"{len(v['seeds'])} | {_fmt(v['steps_to_target_mean'])} | "
            f"{_fmt(v['wall_s_to_target_mean'], '{:.1f}')} | {its} | "
            f"{v['s_per_iteration_mean']:.3f} |"
        )
    lines += ["", "Means over the seeds that reached the target.", "", "![curves](ppo_peers.png)"]
    abl = res.get("ablation_summary") or {}
    if any(n not in LEARNERS for n in abl):
        k = a["ablation_iterations"]
        lines += [
            "",
            f"## Ablations (first {k} iterations, the same seeds)",
            "",
            "Our PPO with what it took from rsl_rl undone: ours+global-clip = one grad-norm",
            "clip over actor and critic together; ours+no-bootstrap = time-outs terminal;",
            "ours+before = both (our PPO before this benchmark). rsl_rl moved one step at a",
            "time towards that former PPO (learning.adapters.rsl_rl / this script): "
            "global-clip = that",
            "one clip; no-bootstrap = time-outs terminal; small-init = rsl_rl's MLP with the",
            "last layer x0.01 (our init); our-net = our lookahead encoder network with our",
            "init; our-net-default-init = it with PyTorch's init; all-three = global clip, no",
            "bootstrap and our network.",
            "",
            f"| learner | capture at iteration {k} (mean) | per seed | seeds reaching target "
            f"| iterations to target | mean |",
            "|---|---|---|---|---|---|",
        ]
        for name, v in abl.items():
            per = ", ".join(f"{c:.3f}" for c in v["capture_at"])
            its = ", ".join(_fmt(i) for i in v["iterations_to_target"])
            lines.append(
                f"| {name} | {v['capture_at_mean']:.3f} | {per} | {v['reached']}/{v['seeds']} "
                f"| {its} | {_fmt(v['iterations_to_target_mean'], '{:.1f}')} |"
            )
    pool = res.get("pooled")
    if pool:
        k = a["ablation_iterations"]
        lines += [
            "",
            f"## Pooled with further seeds (first {k} iterations)",
            "",
            f"Confirmation run: `{res['confirmation']['command']}`. Iterations to capture >= "
            f"{t} (a miss within {k} counts as {k + 2}); mean +- standard error over seeds, and "
            "paired with rsl_rl on the same seed.",
            "",
            "| learner | seeds | iterations to target | mean +- sem | vs rsl_rl, paired |",
            "|---|---|---|---|---|",
        ]
        for name, v in pool.items():
            lines.append(
                f"| {name} | {len(v['seeds'])} | {', '.join(map(str, v['iterations']))} | "
                f"{v['mean']:.1f} +- {_fmt(v['sem'], '{:.1f}')} | "
                f"{v['paired_vs_rsl_rl']:+.1f} +- {_fmt(v['paired_sem'], '{:.1f}')} |"
            )
    diag = res.get("diagnostic")
    if diag:
        n = len(diag["ours"]["lr"])
        lines += [
            "",
            f"## Gradient norms (seed {a['seeds'][0]}, first {n} iterations, untimed runs)",
            "",
            "Median over an iteration's 20 minibatch updates, then over the iterations of the",
            "window; the actor's norm includes its encoder and log-std.",
            "",
            "| learner | iterations | actor grad norm | critic grad norm | actor grad norm after "
            "clip | lr | value loss |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, d in diag.items():
            for lo, hi in ((1, 5), (6, 15), (16, n)):
                if lo > n:
                    continue
                sl = slice(lo - 1, hi)
                med = {k: float(np.median(v[sl])) for k, v in d.items()}
                lines.append(
                    f"| {name} | {lo}-{hi} | {med['actor_grad_norm']:.3g} | "
                    f"{med['critic_grad_norm']:.3g} | {med['actor_grad_norm_after_clip']:.3g} | "
                    f"{med['lr']:.2g} | {med['value_loss']:.3g} |"
                )
    lines += ["", "## What is matched, what is not", "", MATCHED]
    lines += ["", "## Finding", "", res.get("finding", "(see the table)")]
    return "\n".join(lines) + "\n"


MATCHED = """\
Matched: the world and its first seed, 1024 envs x 10 steps, 5 epochs x 4 minibatches, clip 0.2,
gamma 0.99, lambda 0.95, Adam lr 1e-3 with the adaptive-KL schedule (target 0.01, x1.5, bounds
1e-5..1e-2), value coefficient 1 with the clipped value loss, entropy 0, max grad norm 1 for
the actor and for the critic apart and time-outs bootstrapped with r + gamma V(s) (both ours
since this benchmark found them), global advantage normalisation, ELU (128, 128) actor and
critic, running observation normalisation, state-independent Gaussian with initial std 0.5
(log-std), actions clipped to [-1, 1]^2 and mapped onto [v, w] the same way, the same actor
(36) and critic (37) inputs.

Not matched (rsl_rl's own design, kept): the actor is rsl_rl's plain MLP (36 -> 128 -> 128 -> 2)
where ours is the lookahead encoder E* (future 32 -> 64 -> 8) and the MLP on [rel 4, latent 8];
PyTorch's default init (ours scales the actor's last layer by 0.01); the normaliser updated
after each update (ours: before each step); one minibatch permutation per iteration (ours: per
epoch); our loop rebuilds the world every 25 iterations (resumable segments) and writes a
checkpoint then, rsl_rl's does neither."""
