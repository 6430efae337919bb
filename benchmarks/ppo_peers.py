"""Our PPO side by side with rsl_rl's PPO (rsl-rl-lib) on the same world, hyperparameters and
network sizes: the quick lookahead teacher vs the random evader.

    python -m benchmarks.ppo_peers [--iterations 100] [--seeds 0 1 2] [--num-envs 1024]
        [--eval-every 2] [--ics 200] [--target 0.9] [--ablations] [--threads 1]

For each seed: our PPO (learning.training.teacher.train, preset quick) and rsl_rl's
OnPolicyRunner on learning.adapters.rsl_rl.RslRlVecEnv with learning.adapters.rsl_rl.runner_config (the same
settings), the same iteration count and the same first world (seed). Every eval_every
iterations both are played greedily on the same fixed ICs (loop.greedy_eval: seed-0 ICs, the
random evader's seed-0 streams). Rows: env steps, training wall-clock (evaluation time
excluded) and the greedy capture rate.

--ablations adds variants, each trained for --ablation-iterations: our PPO with one of the two
things it took from rsl_rl undone (ours+global-clip: one grad-norm clip over actor and critic
together; ours+no-bootstrap: time-outs terminal) or both (ours+before: our PPO before this
benchmark), and rsl_rl moved one step towards that former PPO: the global clip, time-outs
terminal, our lookahead encoder network and small last-layer init, and all three together.

Writes results/benchmarks/ppo_peers.{md,json,png}; run directories go to --runs.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import math
import re
import sys
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.report import RESULTS, machine
from core.atomic import save_figure, write_text
from learning.agents.learned import TeacherPursuer
from learning.training import loop
from learning.training.teacher import TeacherConfig
from learning.training.teacher import train as train_ours

LEARNERS = ("ours", "rsl_rl")


def _rsl():
    """rsl_rl's pieces and the ablation variants (imported late: rsl-rl-lib is optional)."""
    from rsl_rl.algorithms import PPO
    from rsl_rl.modules import MLP
    from rsl_rl.runners import OnPolicyRunner

    from learning.adapters.rsl_rl import RslRlPursuer, RslRlVecEnv, runner_config

    class GlobalClipPPO(PPO):
        """rsl_rl's PPO with one grad-norm clip over actor and critic together (ours)."""

        def __init__(self, *args, **kw):
            super().__init__(*args, **kw)
            self.global_max_norm, self.max_grad_norm = self.max_grad_norm, math.inf
            params = [p for g in self.optimizer.param_groups for p in g["params"]]
            step = self.optimizer.step

            def clipped_step(*a, **k):
                torch.nn.utils.clip_grad_norm_(params, self.global_max_norm)
                return step(*a, **k)

            self.optimizer.step = clipped_step

    class NoBootstrapPPO(PPO):
        """rsl_rl's PPO with time-outs terminal (ours: the critic sees the time-to-go)."""

        def process_env_step(self, obs, rewards, dones, extras):
            extras = {k: v for k, v in extras.items() if k != "time_outs"}
            return super().process_env_step(obs, rewards, dones, extras)

    class GlobalClipNoBootstrapPPO(GlobalClipPPO, NoBootstrapPPO):
        pass

    class SmallInitMLP(MLP):
        """rsl_rl's MLP with the actor's last layer scaled by 0.01 (our init)."""

        def __init__(self, input_dim, output_dim, hidden_dims, activation="elu"):
            super().__init__(input_dim, output_dim, hidden_dims, activation)
            with torch.no_grad():
                self.output_layer.weight.mul_(0.01)
                self.output_layer.bias.zero_()

    def net(kind: str, **kw):
        def apply(rcfg: dict) -> None:
            if kind == "small-init":
                rcfg["actor"]["network_cfg"] = {
                    "class_name": SmallInitMLP,
                    "hidden_dims": rcfg["actor"]["hidden_dims"],
                }
            elif kind == "lookahead":
                rcfg["actor"]["network_cfg"].update(kw)

        return ("lookahead" if kind == "lookahead" else "mlp"), apply

    # name -> (algorithm class or None for rsl_rl's PPO, (actor network, config edit))
    mlp, ours = net("mlp"), net("lookahead")
    variants = {
        "rsl_rl": (None, mlp),
        "rsl_rl+global-clip": (GlobalClipPPO, mlp),
        "rsl_rl+no-bootstrap": (NoBootstrapPPO, mlp),
        "rsl_rl+small-init": (None, net("small-init")),
        "rsl_rl+our-net": (None, ours),
        "rsl_rl+our-net-default-init": (None, net("lookahead", out_gain=1.0)),
        "rsl_rl+global-clip+our-net": (GlobalClipPPO, ours),
        "rsl_rl+all-three": (GlobalClipNoBootstrapPPO, ours),
    }
    return OnPolicyRunner, RslRlVecEnv, RslRlPursuer, runner_config, variants


def teacher_config(args, seed: int, iterations: int | None = None) -> TeacherConfig:
    return TeacherConfig.from_preset(
        "quick",
        evader="random",
        arch="lookahead",
        seed=seed,
        iterations=iterations or args.iterations,
        num_envs=args.num_envs,
        eval_every=args.eval_every,
        eval_ics=args.ics,
    )


# name -> PPOConfig overrides: our PPO with one of the two things it took from rsl_rl undone,
# and with both undone (before: our PPO until this benchmark)
OURS_VARIANTS = {
    "ours+global-clip": {"grad_clip": "global"},
    "ours+no-bootstrap": {"bootstrap_timeouts": False},
    "ours+before": {"grad_clip": "global", "bootstrap_timeouts": False},
}


def run_ours(args, seed: int, name: str = "ours", iterations: int | None = None) -> dict:
    cfg = teacher_config(args, seed, iterations)
    if name != "ours":
        cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **OURS_VARIANTS[name]))
    evals: list[float] = []

    def probe(policy):
        t = time.perf_counter()
        out = loop.greedy_eval(TeacherPursuer(policy), cfg, policy, cfg.eval_ics)
        evals.append(time.perf_counter() - t)
        return out

    res = train_ours(cfg, args.runs / f"{name}-s{seed}", resume=False, progress=False, probe=probe)
    hist = res["history"]
    rows, j = [], 0
    for r in hist:
        if "eval_capture_rate" in r:
            # the row's wall_s was taken before its own probe, after the earlier ones
            rows.append(_row(r["iteration"], r["env_steps"], r["wall_s"] - sum(evals[:j]), r))
            j += 1
    per_it = {
        "lr": [r["lr"] for r in hist],
        "action_std": [r["action_std"] for r in hist],
        "value_loss": [r["value_loss"] for r in hist],
    }
    total = hist[-1]["wall_s"] - sum(evals)
    return {"learner": name, "seed": seed, "rows": rows, "per_iteration": per_it,
            "train_wall_s": total, "eval_s": sum(evals)}  # fmt: skip


def run_rsl(args, seed: int, variant: str, iterations: int | None = None) -> dict:
    OnPolicyRunner, RslRlVecEnv, RslRlPursuer, runner_config, variants = _rsl()
    cfg = teacher_config(args, seed, iterations)
    algo, (net, edit) = variants[variant]
    rcfg = runner_config(cfg, actor=net)
    edit(rcfg)
    if algo is not None:
        rcfg["algorithm"]["class_name"] = algo
    torch.manual_seed(cfg.seed)  # initial weights and the action noise
    # the same first world as our run (its first segment's seed)
    env = RslRlVecEnv(world=cfg.world(loop.segment_seed(cfg.seed, 0)))
    with contextlib.redirect_stdout(io.StringIO()):  # it prints its models
        runner = OnPolicyRunner(env, rcfg, log_dir=None, device=cfg.device)
    samples = cfg.num_envs * cfg.ppo.steps_per_env
    rows, per_it, evals = [], {"lr": [], "action_std": [], "value_loss": []}, []
    t0 = [0.0]

    def callback(r, it, loss, stats):
        now = time.perf_counter()
        per_it["lr"].append(stats["Optimizer/learning_rate"])
        per_it["action_std"].append(stats["Model/mean_policy_std"])
        per_it["value_loss"].append(loss["value"])
        n = it + 1
        if n % cfg.eval_every == 0 or n == cfg.iterations:
            actor = r.alg.get_policy()
            t = time.perf_counter()
            out = loop.greedy_eval(RslRlPursuer(actor), cfg, actor, cfg.eval_ics)
            rows.append(_row(n, n * samples, now - t0[0] - sum(evals), out))
            evals.append(time.perf_counter() - t)

    runner.iteration_callbacks.append(callback)
    t0[0] = time.perf_counter()
    runner.learn(cfg.iterations)
    total = time.perf_counter() - t0[0] - sum(evals)
    return {"learner": variant, "seed": seed, "rows": rows, "per_iteration": per_it,
            "train_wall_s": total, "eval_s": sum(evals)}  # fmt: skip


@contextlib.contextmanager
def _recording_clips(record):
    """torch.nn.utils.clip_grad_norm_ that first hands (parameters with a gradient, max_norm)
    to record, before they are clipped; observation only, the clipping is torch's."""
    orig = torch.nn.utils.clip_grad_norm_

    def clip(parameters, max_norm, *a, **kw):
        params = [p for p in parameters if p.grad is not None]
        record(params, float(max_norm))
        return orig(params, max_norm, *a, **kw)

    torch.nn.utils.clip_grad_norm_ = clip
    try:
        yield
    finally:
        torch.nn.utils.clip_grad_norm_ = orig


def _norm(params) -> float:
    return float(torch.linalg.vector_norm(torch.stack([p.grad.norm() for p in params])))


def diagnose(args, seed: int, iterations: int) -> dict:
    """Gradient norms per minibatch of both PPOs over their first iterations (separate runs,
    not timed): the actor's and the critic's gradient norm before clipping and the actor's
    after it (each clips actor and critic apart; PPOConfig.grad_clip="global" is one clip)."""
    from learning.agents.networks import ActorCritic
    from learning.training.teacher import PPORun
    from learning.world.features import TeacherObs

    out = {}
    # ours: the body of learning.training.teacher.train, to hold the policy's parameters
    cfg = teacher_config(args, seed, iterations)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        policy = ActorCritic(cfg.arch, cfg.future_steps, cfg.net)
    critic = {id(p) for p in policy.critic.parameters()}
    calls: list[tuple[float, float, float]] = []

    def record_ours(params, max_norm):
        c = [p for p in params if id(p) in critic]
        a = [p for p in params if id(p) not in critic]  # actor, encoder, log-std
        calls.append((_norm(a) if a else 0.0, _norm(c) if c else 0.0, max_norm))

    algo = PPORun(cfg, policy, TeacherObs(cfg.arch, cfg.world(0).horizon_s), kind="teacher",
                  evaluate=lambda p: {})  # fmt: skip
    with _recording_clips(record_ours):
        hist = loop.run(algo, args.runs / f"diagnose-ours-s{seed}", resume=False,
                        progress=False)["history"]  # fmt: skip
    if cfg.ppo.grad_clip == "separate":  # two clips per minibatch, actor then critic
        rec = [(a, c, min(a, m)) for (a, _, m), (_, c, _) in zip(calls[::2], calls[1::2],
                                                                   strict=True)]  # fmt: skip
    else:
        rec = [(a, c, a * min(1.0, m / (math.hypot(a, c) + 1e-6))) for a, c, m in calls]
    out["ours"] = _per_iteration(rec, [r["lr"] for r in hist], [r["value_loss"] for r in hist])

    # rsl_rl: its two clips per minibatch, actor then critic
    OnPolicyRunner, RslRlVecEnv, _, runner_config, _ = _rsl()
    torch.manual_seed(cfg.seed)
    env = RslRlVecEnv(world=cfg.world(loop.segment_seed(cfg.seed, 0)))
    with contextlib.redirect_stdout(io.StringIO()):
        runner = OnPolicyRunner(env, runner_config(cfg), log_dir=None, device=cfg.device)
    calls: list[float] = []
    lrs, vls = [], []
    runner.iteration_callbacks.append(
        lambda r, it, loss, stats: (
            lrs.append(stats["Optimizer/learning_rate"]),
            vls.append(loss["value"]),
        )
    )
    with _recording_clips(lambda params, max_norm: calls.append((_norm(params), max_norm))):
        runner.learn(cfg.iterations)
    rec = [(a, c, min(a, m)) for (a, m), (c, _) in zip(calls[::2], calls[1::2], strict=True)]
    out["rsl_rl"] = _per_iteration(rec, lrs, vls)
    return out


def _per_iteration(rec, lrs, value_losses) -> dict:
    per = len(rec) // len(lrs)  # minibatch updates per iteration
    arr = np.array(rec).reshape(len(lrs), per, 3)
    med = np.median(arr, 1)
    return {
        "actor_grad_norm": med[:, 0].tolist(),
        "critic_grad_norm": med[:, 1].tolist(),
        "actor_grad_norm_after_clip": med[:, 2].tolist(),
        "lr": list(lrs),
        "value_loss": list(value_losses),
    }


def _row(it, steps, wall, r) -> dict:
    return {
        "iteration": int(it),
        "env_steps": int(steps),
        "wall_s": float(wall),
        "eval_capture_rate": float(r["eval_capture_rate"]),
        "eval_mean_ttc": float(r["eval_mean_ttc"]),
    }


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


def _rounded(x):
    if isinstance(x, float):
        return float(f"{x:.5g}") if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_rounded(v) for v in x]
    return x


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


def plot(runs: list[dict], path: Path, target: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["learner"] for r in runs))
    ablations = [n for n in names if n not in LEARNERS]
    nrows = 2 if ablations else 1
    fig, axes = plt.subplots(nrows, 2, figsize=(11, 4 * nrows), squeeze=False,
                             constrained_layout=True)  # fmt: skip
    colors = dict(zip(names, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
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
            "time towards that former PPO (learning.adapters.rsl_rl / this script): global-clip = that",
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.ppo_peers")
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--num-envs", type=int, default=1024)
    ap.add_argument("--eval-every", type=int, default=2)
    ap.add_argument("--ics", type=int, default=200)
    ap.add_argument("--target", type=float, default=0.9)
    ap.add_argument("--ablations", action="store_true", help="also the rsl_rl variants")
    ap.add_argument("--ablation-iterations", type=int, default=40)
    ap.add_argument("--variants", nargs="+", metavar="NAME",
                    help="with --ablations: only these rsl_rl variants")  # fmt: skip
    ap.add_argument("--diagnose", type=int, default=30, metavar="N",
                    help="grad-norm diagnostic over the first N iterations (0: off)")  # fmt: skip
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--runs", type=Path, default=Path("cache/benchmarks/ppo_peers"))
    ap.add_argument("--results", type=Path, default=RESULTS)
    ap.add_argument("--finding", type=Path, help="a Markdown file: the finding section")
    ap.add_argument("--confirmation", type=Path, metavar="JSON",
                    help="the ppo_peers.json of a run on further seeds, pooled in")  # fmt: skip
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite the .md and .png from the .json (with --finding)")  # fmt: skip
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.report_only:
        res = json.loads((args.results / "ppo_peers.json").read_text())
        return _write(res, args)
    from importlib.metadata import version

    import rsl_rl  # noqa: F401 - fail early without rsl-rl-lib

    *_, variants = _rsl()
    extra = [*OURS_VARIANTS, *(v for v in variants if v != "rsl_rl")] if args.ablations else []
    if args.variants:
        unknown = sorted(set(args.variants) - set(extra))
        if unknown:
            ap.error(f"--variants: unknown {', '.join(unknown)}; known: {', '.join(extra)}")
        extra = [v for v in extra if v in args.variants]
    log = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    runs = []
    t_all = time.perf_counter()
    for seed in args.seeds:
        for name in ["ours", "rsl_rl", *extra]:
            t = time.perf_counter()
            its = args.ablation_iterations if name in extra else None
            if name == "ours" or name in OURS_VARIANTS:
                run = run_ours(args, seed, name, its)
            else:
                run = run_rsl(args, seed, name, its)
            runs.append(run)
            hit = first_hit(run["rows"], args.target)
            log(f"{name} seed {seed}: final capture {run['rows'][-1]['eval_capture_rate']:.3f}, "
                f"target at {hit and hit['env_steps']} steps / "
                f"{hit and round(hit['wall_s'], 1)} s, train {run['train_wall_s']:.1f} s "
                f"({time.perf_counter() - t:.0f} s with evals)")  # fmt: skip
    diag = diagnose(args, args.seeds[0], args.diagnose) if args.diagnose else None
    cmd = "python -m benchmarks.ppo_peers " + " ".join(argv if argv is not None else sys.argv[1:])
    res = {
        "command": cmd.strip(),
        "machine": machine(),
        "torch": torch.__version__,
        "rsl_rl": version("rsl-rl-lib"),
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "target": args.target,
        "total_s": time.perf_counter() - t_all,
        "summary": summarise(runs, args.target),
        "ablation_summary": summarise_at(runs, args.target, args.ablation_iterations),
        "diagnostic": diag,
        "runs": runs,
    }
    _write(res, args)
    log(json.dumps({k: {kk: v[kk] for kk in ("final_capture_mean", "steps_to_target_mean",
                                              "wall_s_to_target_mean")}
                    for k, v in res["summary"].items()}))  # fmt: skip
    return 0


def _write(res: dict, args) -> int:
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


if __name__ == "__main__":
    raise SystemExit(main())
