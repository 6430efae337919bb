"""The fully observable teacher: PPO over the batched world (CleanRL-style loop, rsl_rl parts).

    python -m learning.teacher --preset quick --evader random --arch lookahead --seed 0 \
        --out runs/teacher-random [--device cuda] [--iterations N] [--max-minutes M]

Writes <out>/checkpoint.pt (weights + full config), curves.csv and curves.png. Re-running the
same command resumes from the last checkpoint.

Determinism and resume: training is cut into segments of `checkpoint_every` iterations. Each
segment builds its world and its random generators afresh from (seed, segment index), and a
checkpoint is written at the end of every segment. A killed run therefore resumes at a segment
boundary with exactly the state an uninterrupted run has there, and ends with the same weights.
(The price: episodes running at a boundary are cut, once per segment.)
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

import evaders as evaders_pkg
from evaders.base import Evader
from evaders.checks import ConfigError, check_choice, check_int, check_number
from learning import checkpoints, curves, presets
from learning.cli import OneLineParser, add_run_arguments, overrides, run_training
from learning.env import PursuitEvasionEnv, WorldConfig
from learning.features import ActionScale, future_features, rel_features
from learning.networks import ARCHS, ActorCritic, NetConfig
from learning.ppo import PPO, PPOConfig, gaussian_log_prob
from learning.pursuers import Pursuer
from learning.sensing import SensingConfig
from learning.storage import RolloutStorage


def check_evader(owner: str, name: str) -> str:
    try:
        evaders_pkg.EVADERS.resolve(name)
    except ValueError:
        raise ConfigError(
            f"{owner}.evader = {name!r} is not a registered evader "
            f"({', '.join(evaders_pkg.names())})"
        ) from None
    return name


@dataclass(frozen=True)
class TeacherConfig(presets.PresetConfig):
    PRESETS = presets.TEACHER
    NESTED = ("net", "ppo")

    evader: str = "random"
    arch: str = "lookahead"
    seed: int = 0
    num_envs: int = 1024
    iterations: int = 250
    checkpoint_every: int = 25  # iterations per segment (see the module docstring)
    eval_every: int = 10  # iterations between greedy evaluations on fixed ICs; 0: off
    eval_ics: int = 500
    max_minutes: float = 0.0  # stop after this much wall-clock; 0: no limit
    future_steps: int = 8
    lag_tau: float = 0.0
    reward_scale: float = 1.0  # the learner sees reward * reward_scale (curves: unscaled)
    device: str = "cpu"
    evader_params: dict = field(default_factory=dict)
    net: NetConfig = field(default_factory=NetConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)

    def __post_init__(self) -> None:
        c = "TeacherConfig"
        check_evader(c, self.evader)
        check_choice(c, "arch", self.arch, ARCHS)
        check_int(c, "seed", self.seed, 0)
        check_int(c, "num_envs", self.num_envs, 1)
        check_int(c, "iterations", self.iterations, 1)
        check_int(c, "checkpoint_every", self.checkpoint_every, 1)
        check_int(c, "eval_every", self.eval_every, 0)
        check_int(c, "eval_ics", self.eval_ics, 1)
        check_number(c, "max_minutes", self.max_minutes, 0.0, math.inf)
        check_int(c, "future_steps", self.future_steps, 1, 1000)
        check_number(c, "reward_scale", self.reward_scale, 0.0, 1e6, lo_open=True)
        if isinstance(self.net, dict):
            object.__setattr__(self, "net", NetConfig(**self.net))
        if isinstance(self.ppo, dict):
            object.__setattr__(self, "ppo", PPOConfig(**self.ppo))
        if self.ppo.minibatches > (
            self.num_envs if self.arch == "lookback" else self.num_envs * self.ppo.steps_per_env
        ):
            raise ConfigError(
                f"{c}.ppo.minibatches = {self.ppo.minibatches} exceeds the rollout's "
                f"{'environments' if self.arch == 'lookback' else 'samples'}"
            )
        presets.check_device(c, self.device)

    def world(self, seed: int, num_envs: int | None = None) -> WorldConfig:
        return WorldConfig(
            num_envs=num_envs or self.num_envs,
            future_steps=self.future_steps,
            lag_tau=self.lag_tau,
            stagger_start=True,
            seed=seed,
            device=self.device,
        )


def segment_seed(seed: int, segment: int) -> int:
    return int(np.random.SeedSequence([seed, segment]).generate_state(1)[0])


class TeacherObs:
    """Builds the actor and critic inputs of an architecture from the world's Observation."""

    def __init__(self, arch: str, horizon_s: float):
        self.arch, self.horizon_s = arch, horizon_s

    def actor(self, obs, prev_action: Tensor | None = None) -> Tensor:
        rel = rel_features(obs.rel)
        if self.arch == "lookahead":
            return torch.cat((rel, future_features(obs.future)), -1)
        if self.arch == "lookback":
            return torch.cat((rel, prev_action), -1)
        return rel

    def critic(self, obs, prev_action: Tensor | None = None) -> Tensor:
        ttg = (obs.time_to_go / self.horizon_s).unsqueeze(-1).to(obs.rel.dtype)
        return torch.cat((rel_features(obs.rel), future_features(obs.future), ttg), -1)


class TeacherPursuer(Pursuer):
    """A trained actor as a greedy (clipped-mean) pursuer for learning.evaluate; it keeps the
    lookback LSTM state and previous action per environment, and exposes the lookahead latent
    of its last step as `latent` (the student's target)."""

    source = "truth"

    def __init__(self, policy: ActorCritic):
        self.policy = policy
        self.latent = None

    def bind(self, config) -> None:
        super().bind(config)
        self.scale = ActionScale(config.pursuer, device=config.device)
        self.build = TeacherObs(self.policy.arch, config.horizon_s)
        self.hidden = self.policy.init_hidden(config.num_envs, config.device)
        self.prev = torch.zeros(config.num_envs, 2, device=config.device)

    def reset(self, ids=None) -> None:
        if ids is None:
            self.prev.zero_()
            if self.hidden is not None:
                self.hidden = tuple(h.zero_() for h in self.hidden)
        else:
            self.prev[ids] = 0.0
            if self.hidden is not None:
                for h in self.hidden:
                    h[:, ids] = 0.0

    @torch.no_grad()
    def act_normalised(self, obs) -> Tensor:
        x = self.build.actor(obs, self.prev).float()
        self.latent = self.policy.latent(x)
        mu, self.hidden = self.policy.actor_mean(x, self.hidden)
        a = mu.clamp(-1.0, 1.0)
        self.prev = a
        return a

    def act(self, obs) -> Tensor:
        return self.scale.to_command(self.act_normalised(obs)).to(obs.rel.dtype)


def load_teacher(path, field: str = "teacher") -> tuple[ActorCritic, TeacherConfig]:
    ck = checkpoints.load(path, "teacher", field)
    try:
        cfg = TeacherConfig.from_dict(ck["config"])
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{field} = {str(path)!r}: its config does not load ({e})") from None
    policy = ActorCritic(cfg.arch, cfg.future_steps, cfg.net)
    try:
        policy.load_state_dict(ck["model"])
    except RuntimeError as e:
        first = str(e).splitlines()[0] if str(e) else "shape mismatch"
        raise ConfigError(
            f"{field} = {str(path)!r}: weights do not match its config ({first})"
        ) from None
    policy.eval()
    return policy, cfg


def greedy_episodes(policy: ActorCritic, cfg: TeacherConfig, n_ics: int, evader: str | Evader = ""):
    """learning.evaluate.run_episodes of the greedy policy on the fixed evaluation ICs (seed 0,
    the same world and random streams as learning.evaluate.evaluate), true state. evader: a
    registry name (default: cfg.evader; made with cfg.evader_params) or an Evader instance."""
    from learning.evaluate import initial_conditions, run_episodes

    world = dataclasses.replace(cfg.world(0, n_ics), stagger_start=False)
    ics = initial_conditions(n_ics, 0, world)
    if isinstance(evader, Evader):
        ev = evader
    else:
        ev = evaders_pkg.make(evader or cfg.evader, **cfg.evader_params)
    was_training = policy.training
    policy.eval()
    out = run_episodes(TeacherPursuer(policy), ev, ics, world, None)
    policy.train(was_training)
    return out


def greedy_eval(policy: ActorCritic, cfg: TeacherConfig, n_ics: int, evader: str = ""):
    """(capture rate, mean time-to-capture over the captured) of greedy_episodes."""
    out = greedy_episodes(policy, cfg, n_ics, evader)
    cap = out["captured"]
    return float(cap.mean()), float(np.nanmean(out["time_to_capture"])) if cap.any() else math.nan


def train(
    cfg: TeacherConfig,
    out: str | Path,
    *,
    progress: bool = True,
    resume: bool = True,
    stop_after: int | None = None,
    probe=None,
) -> dict:
    """Train (or resume) and return {'policy', 'history', 'checkpoint'}.

    stop_after: return after this many iterations of *this* call without a final checkpoint,
    as a kill would (for resume tests). probe: f(policy) -> dict of numbers added to the row
    at each evaluation (default: greedy capture rate and mean time-to-capture on the ICs)."""
    dev = torch.device(cfg.device)
    with torch.random.fork_rng(devices=[]):  # the initial weights come from the seed alone
        torch.manual_seed(cfg.seed)
        policy = ActorCritic(cfg.arch, cfg.future_steps, cfg.net).to(dev)
    horizon_s = cfg.world(0).horizon_s

    def evaluate(policy):
        if probe is not None:
            return probe(policy)
        cap, ttc = greedy_eval(policy, cfg, cfg.eval_ics)
        return {"eval_capture_rate": cap, "eval_mean_ttc": ttc}

    return run_ppo(
        cfg,
        out,
        policy,
        TeacherObs(cfg.arch, horizon_s),
        kind="teacher",
        label=f"{cfg.arch} vs {cfg.evader}",
        evaluate=evaluate,
        progress=progress,
        resume=resume,
        stop_after=stop_after,
    )


def run_ppo(
    cfg,
    out: str | Path,
    policy: ActorCritic,
    build,
    *,
    kind: str,
    label: str,
    evaluate,
    sensing: SensingConfig | None = None,
    progress: bool = True,
    resume: bool = True,
    stop_after: int | None = None,
) -> dict:
    """The PPO loop of train, shared with learning.direct_ppo. cfg: a config with the run
    fields of TeacherConfig (seed, num_envs, iterations, checkpoint_every, eval_every,
    max_minutes, reward_scale, device, evader, evader_params, ppo, world(seed), to_dict());
    build: actor(obs, prev_action) and critic(obs, prev_action) inputs from the Observation;
    evaluate: f(policy) -> dict of numbers added to the row at each evaluation; sensing: the
    world's camera and filter (None: true state only). Checkpoints are of `kind`."""
    out = Path(out)
    dev = torch.device(cfg.device)
    ck_path = out / "checkpoint.pt"
    algo = PPO(policy, cfg.ppo)
    history: list[dict] = []
    start, wall0 = 0, 0.0
    if resume and ck_path.exists():
        ck = checkpoints.load(ck_path, kind, "checkpoint")
        if ck["config"] != cfg.to_dict():
            diff = [k for k in cfg.to_dict() if ck["config"].get(k) != cfg.to_dict()[k]]
            raise ConfigError(
                f"{ck_path} was made by a different config (fields: {', '.join(diff)}); "
                "use another --out or remove it"
            )
        policy.load_state_dict(ck["model"])
        algo.optimizer.load_state_dict(ck["optimizer"])
        algo.lr = float(ck["lr"])
        start, history = int(ck["iteration"]), list(ck["history"])
        wall0 = history[-1]["wall_s"] if history else 0.0
        if ck.get("final"):
            return {"policy": policy.eval(), "history": history, "checkpoint": ck_path}

    ppo, n, T = cfg.ppo, cfg.num_envs, cfg.ppo.steps_per_env
    storage = RolloutStorage(T, n, policy.actor_dim, policy.critic_dim)
    storage = _to(storage, dev)
    scale = ActionScale(cfg.world(0).pursuer, device=dev)
    t0 = time.perf_counter() - wall0
    bar = curves.progress(cfg.iterations, start, f"{kind} {label}", progress)
    env = None
    done_here = 0
    final = False
    for it in range(start, cfg.iterations):
        if it % cfg.checkpoint_every == 0 or env is None:
            seg = segment_seed(cfg.seed, it // cfg.checkpoint_every)
            env = PursuitEvasionEnv(
                cfg.world(seg), cfg.evader, sensing=sensing, **cfg.evader_params
            )
            obs = env.reset()
            gen = torch.Generator(device=dev).manual_seed(seg)
            cpu_gen = torch.Generator().manual_seed(seg + 1)
            hidden = policy.init_hidden(n, dev)
            prev = torch.zeros(n, 2, device=dev)
            starts = torch.ones(n, dtype=torch.bool, device=dev)
            ep_ret = torch.zeros(n, device=dev)
            # the first episode of each env after a segment's reset runs on a staggered clock
            # (cut short); only episodes begun by an ordinary reset enter the statistics
            whole = torch.zeros(n, dtype=torch.bool, device=dev)

        storage.clear()
        storage.hidden0 = None if hidden is None else tuple(h.clone() for h in hidden)
        storage.log_std = policy.log_std.detach().clone()
        ended, caught, returns = 0, 0, []
        with torch.no_grad():
            for _ in range(T):
                ao, co = build.actor(obs, prev).float(), build.critic(obs, prev).float()
                policy.update_normalizers(ao, co)
                mu, hidden = policy.actor_mean(ao, hidden, starts)
                value = policy.value(co)
                noise = torch.randn(mu.shape, generator=gen, device=dev)
                a = mu + policy.std * noise
                logp = gaussian_log_prob(a, mu, policy.log_std.expand_as(mu))
                obs, reward, done, info = env.step(scale.to_command(a).to(env.dtype))
                done = done.clone()
                r = reward.float()
                storage.add(ao, co, starts, a, mu, logp, value, r * cfg.reward_scale, done)
                ep_ret += r
                if done.any():
                    counted = done & whole
                    ended += int(counted.sum())
                    caught += int((info["captured"] & counted).sum())
                    returns.append(ep_ret[counted].clone())
                    ep_ret[done] = 0.0
                    whole |= done
                prev = a.clamp(-1.0, 1.0) * (~done).unsqueeze(-1)
                starts = done
            last_value = policy.value(build.critic(obs, prev).float())
        storage.compute_returns(last_value, ppo.gamma, ppo.lam)
        stats = algo.update(storage, cpu_gen)

        row = {
            "iteration": it + 1,
            "env_steps": (it + 1) * n * T,
            "wall_s": time.perf_counter() - t0,
            "reward": float(torch.cat(returns).mean()) if ended else math.nan,
            "capture_rate": caught / ended if ended else math.nan,
            "episodes": ended,
            **stats,
        }
        if cfg.eval_every and ((it + 1) % cfg.eval_every == 0 or it + 1 == cfg.iterations):
            row.update(evaluate(policy))
        history.append(row)
        bar.update(1)
        cap = row.get("eval_capture_rate", row["capture_rate"])
        bar.set_postfix(capture=f"{cap:.3f}", reward=f"{row['reward']:.1f}")

        done_here += 1
        final = it + 1 == cfg.iterations or (
            cfg.max_minutes > 0 and row["wall_s"] >= 60 * cfg.max_minutes
        )
        if stop_after is not None and done_here >= stop_after and not final:
            bar.close()
            return {"policy": policy, "history": history, "checkpoint": None}
        if (it + 1) % cfg.checkpoint_every == 0 or final:
            _save(ck_path, kind, cfg, policy, algo, it + 1, history, final)
            curves.write_csv(history, out / "curves.csv")
        if final:
            break
    bar.close()
    curves.write_csv(history, out / "curves.csv")
    curves.plot_curves(
        {label: history},
        out / "curves.png",
        ("reward", "capture_rate", "eval_capture_rate", "value_loss", "surrogate_loss", "lr"),
    )
    return {"policy": policy.eval(), "history": history, "checkpoint": ck_path}


def _to(storage: RolloutStorage, dev) -> RolloutStorage:
    for k, v in vars(storage).items():
        if isinstance(v, Tensor):
            setattr(storage, k, v.to(dev))
    return storage


def _save(path, kind, cfg, policy, algo, iteration, history, final):
    checkpoints.save(
        path,
        kind,
        cfg.to_dict(),
        model=policy.state_dict(),
        optimizer=algo.optimizer.state_dict(),
        lr=algo.lr,
        iteration=iteration,
        history=history,
        final=final,
    )


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m learning.teacher", description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--evader", default="random")
    ap.add_argument("--arch", default="lookahead")
    add_run_arguments(ap)
    args = ap.parse_args(argv)
    over = dict(evader=args.evader, arch=args.arch, seed=args.seed, device=args.device)
    over.update(overrides(args))
    return run_training(ap, args, lambda: TeacherConfig.from_preset(args.preset, **over), train)


if __name__ == "__main__":
    raise SystemExit(main())
