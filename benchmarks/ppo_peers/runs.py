"""The training runs of benchmarks.ppo_peers: our PPO (learning.training.teacher.train) and
rsl_rl's OnPolicyRunner with its variants (learning.adapters.rsl_rl), each a dict of greedy
evaluation rows and per-iteration numbers, and the gradient-norm diagnostic of both."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import time

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

from benchmarks.ppo_peers.stats import first_hit
from learning.adapters.rsl_rl import (
    GlobalClipNoBootstrapPPO,
    GlobalClipPPO,
    NoBootstrapPPO,
    RslRlPursuer,
    RslRlVecEnv,
    StepClipPPO,
    runner_config,
)
from learning.agents.learned import TeacherPursuer
from learning.training import loop
from learning.training.teacher import TeacherConfig
from learning.training.teacher import train as train_ours

# name -> PPOConfig overrides: our PPO with one of the two things it took from rsl_rl undone,
# and with both undone (before: our PPO until this benchmark)
OURS_VARIANTS = {
    "ours+global-clip": {"grad_clip": "global"},
    "ours+no-bootstrap": {"bootstrap_timeouts": False},
    "ours+before": {"grad_clip": "global", "bootstrap_timeouts": False},
}


# name -> runner_config's options: the algorithm (rsl_rl's PPO or a variant), the actor network
RSL_VARIANTS = {
    "rsl_rl": {},
    "rsl_rl+global-clip": {"algorithm": GlobalClipPPO},
    "rsl_rl+no-bootstrap": {"algorithm": NoBootstrapPPO},
    "rsl_rl+small-init": {"actor": "small-init"},
    "rsl_rl+our-net": {"actor": "lookahead"},
    "rsl_rl+our-net-default-init": {"actor": "lookahead", "out_gain": 1.0},
    "rsl_rl+global-clip+our-net": {"algorithm": GlobalClipPPO, "actor": "lookahead"},
    "rsl_rl+all-three": {"algorithm": GlobalClipNoBootstrapPPO, "actor": "lookahead"},
}


def ablations(only: list[str] | None = None) -> list[str]:
    """The ablation variants (ours, then rsl_rl's), or those of them named in only."""
    names = [*OURS_VARIANTS, *(v for v in RSL_VARIANTS if v != "rsl_rl")]
    if only:
        unknown = sorted(set(only) - set(names))
        if unknown:
            raise ValueError(f"unknown {', '.join(unknown)}; known: {', '.join(names)}")
        names = [v for v in names if v in only]
    return names


def run_all(args, extra: list[str], log) -> list[dict]:
    """ours and rsl_rl, then the `extra` variants (for --ablation-iterations), on every seed; a
    seed's runs one after the other, so that load falls on them alike."""
    out = []
    for seed in args.seeds:
        for name in ["ours", "rsl_rl", *extra]:
            t = time.perf_counter()
            its = args.ablation_iterations if name in extra else None
            if name == "ours" or name in OURS_VARIANTS:
                run = run_ours(args, seed, name, its)
            else:
                run = run_rsl(args, seed, name, its)
            out.append(run)
            hit = first_hit(run["rows"], args.target)
            log(f"{name} seed {seed}: final capture {run['rows'][-1]['eval_capture_rate']:.3f}, "
                f"target at {hit and hit['env_steps']} steps / "
                f"{hit and round(hit['wall_s'], 1)} s, train {run['train_wall_s']:.1f} s "
                f"({time.perf_counter() - t:.0f} s with evals)")  # fmt: skip
    return out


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


def _result(name: str, seed: int, rows, per_it, train_wall_s: float, evals) -> dict:
    return {"learner": name, "seed": seed, "rows": rows, "per_iteration": per_it,
            "train_wall_s": train_wall_s, "eval_s": sum(evals)}  # fmt: skip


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
    return _result(name, seed, rows, per_it, hist[-1]["wall_s"] - sum(evals), evals)


def _runner(cfg: TeacherConfig, rcfg: dict) -> OnPolicyRunner:
    """rsl_rl's runner on the same first world as our run (its first segment's seed), its
    initial weights and action noise from the seed."""
    torch.manual_seed(cfg.seed)
    env = RslRlVecEnv(world=cfg.world(loop.segment_seed(cfg.seed, 0)))
    with contextlib.redirect_stdout(io.StringIO()):  # it prints its models
        return OnPolicyRunner(env, rcfg, log_dir=None, device=cfg.device)


def run_rsl(args, seed: int, variant: str, iterations: int | None = None) -> dict:
    cfg = teacher_config(args, seed, iterations)
    runner = _runner(cfg, runner_config(cfg, **RSL_VARIANTS[variant]))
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
    return _result(variant, seed, rows, per_it, time.perf_counter() - t0[0] - sum(evals), evals)


def diagnose(args, seed: int, iterations: int) -> dict:
    """Gradient norms per minibatch of both PPOs over their first iterations (separate runs,
    not timed): the actor's and the critic's gradient norm before clipping and the actor's
    after it (each clips actor and critic apart; PPOConfig.grad_clip="global" is one clip).
    Our run is the teacher's training itself, observed through its PPO's on_grad_norms; rsl_rl's
    is its runner with learning.adapters.rsl_rl.StepClipPPO (rsl_rl's PPO step, observed)."""
    cfg = teacher_config(args, seed, iterations)
    m = cfg.ppo.max_grad_norm
    ours: list[tuple[float, float, float]] = []

    def record_ours(a: float, c: float) -> None:  # the actor's norm includes encoder, log-std
        if cfg.ppo.grad_clip == "separate":
            ours.append((a, c, min(a, m)))
        else:
            ours.append((a, c, a * min(1.0, m / (math.hypot(a, c) + 1e-6))))

    hist = train_ours(cfg, args.runs / f"diagnose-ours-s{seed}", resume=False, progress=False,
                      probe=lambda policy: {}, on_grad_norms=record_ours)["history"]  # fmt: skip
    out = {"ours": _per_iteration(ours, [r["lr"] for r in hist], [r["value_loss"] for r in hist])}

    runner = _runner(cfg, runner_config(cfg, algorithm=StepClipPPO))
    theirs: list[tuple[float, float, float]] = []
    runner.alg.on_grad_norms = lambda a, c: theirs.append((a, c, min(a, m)))
    lrs, vls = [], []
    runner.iteration_callbacks.append(
        lambda r, it, loss, stats: (
            lrs.append(stats["Optimizer/learning_rate"]),
            vls.append(loss["value"]),
        )
    )
    runner.learn(cfg.iterations)
    out["rsl_rl"] = _per_iteration(theirs, lrs, vls)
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
