"""PPO directly on partial observations, no teacher (SPEC C7: it "never beat random").

    python -m learning.direct_ppo --preset quick --evader random --arch feedforward --seed 0 \
        --out runs/direct-ppo-random [--device cuda] [--iterations N] [--max-minutes M]

Actor and critic see only what the partial student sees: the Kalman filter's mean and (log)
covariance under the limited field of view, this step's detection flag and the previous action
(arch "feedforward": one MLP on them; "recurrent": an LSTM over them, like the lookback
teacher). Rewards, PPO, segments, checkpoints, resume and curves are learning.teacher's loop
(learning.teacher.run_ppo). Evaluate with learning.evaluate (with sensing) through the registry:
`pursuers.make("direct-ppo", checkpoint=PATH)`; compare with the "random-action" pursuer.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

import evaders as evaders_pkg
from evaders.checks import ConfigError, check_choice, check_int, check_number
from learning import checkpoints, presets
from learning.cli import OneLineParser, add_run_arguments, overrides, run_training
from learning.env import WorldConfig
from learning.networks import ACTION_DIM, ActorCritic, NetConfig, student_obs_dim
from learning.ppo import PPOConfig
from learning.sensing import DetectorConfig, KalmanConfig, SensingConfig
from learning.student import student_obs
from learning.teacher import TeacherPursuer, check_evader, run_ppo

DIRECT_ARCHS = {"feedforward": "reactive", "recurrent": "lookback"}  # -> ActorCritic arch
OBS_DIM = student_obs_dim("partial")  # KF mean (4), log-variance (3), detected (1)


@dataclass(frozen=True)
class DirectPPOConfig(presets.PresetConfig):
    PRESETS = presets.DIRECT_PPO
    NESTED = ("net", "ppo")

    evader: str = "random"
    arch: str = "feedforward"  # "feedforward" or "recurrent"
    seed: int = 0
    num_envs: int = 1024
    iterations: int = 200
    checkpoint_every: int = 25
    eval_every: int = 20
    eval_ics: int = 500
    max_minutes: float = 0.0
    fov: float = 1.54  # [rad] the camera
    kf_init: str = "truth"  # the filter's initial mean: "truth" (the SPEC world) or "zero"
    reward_scale: float = 1.0
    device: str = "cpu"
    evader_params: dict = field(default_factory=dict)
    net: NetConfig = field(default_factory=NetConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)

    def __post_init__(self) -> None:
        c = "DirectPPOConfig"
        check_evader(c, self.evader)
        check_choice(c, "arch", self.arch, tuple(DIRECT_ARCHS))
        check_int(c, "seed", self.seed, 0)
        check_int(c, "num_envs", self.num_envs, 1)
        check_int(c, "iterations", self.iterations, 1)
        check_int(c, "checkpoint_every", self.checkpoint_every, 1)
        check_int(c, "eval_every", self.eval_every, 0)
        check_int(c, "eval_ics", self.eval_ics, 1)
        check_number(c, "max_minutes", self.max_minutes, 0.0, math.inf)
        check_number(c, "fov", self.fov, 0.0, 2 * math.pi, lo_open=True)
        check_choice(c, "kf_init", self.kf_init, ("truth", "zero"))
        check_number(c, "reward_scale", self.reward_scale, 0.0, 1e6, lo_open=True)
        if isinstance(self.net, dict):
            object.__setattr__(self, "net", NetConfig(**self.net))
        if isinstance(self.ppo, dict):
            object.__setattr__(self, "ppo", PPOConfig(**self.ppo))
        units = self.num_envs * (1 if self.arch == "recurrent" else self.ppo.steps_per_env)
        if self.ppo.minibatches > units:
            raise ConfigError(
                f"{c}.ppo.minibatches = {self.ppo.minibatches} exceeds the rollout's "
                f"{'environments' if self.arch == 'recurrent' else 'samples'}"
            )
        presets.check_device(c, self.device)

    def world(self, seed: int, num_envs: int | None = None) -> WorldConfig:
        return WorldConfig(
            num_envs=num_envs or self.num_envs,
            future_steps=0,  # nobody sees the future
            stagger_start=True,
            seed=seed,
            device=self.device,
        )

    def sensing(self) -> SensingConfig:
        return SensingConfig(
            detector=DetectorConfig(fov=self.fov), kalman=KalmanConfig(init_mean=self.kf_init)
        )


def make_policy(cfg: DirectPPOConfig) -> ActorCritic:
    arch = DIRECT_ARCHS[cfg.arch]
    return ActorCritic(arch, 0, cfg.net, obs_dim=OBS_DIM + ACTION_DIM * (arch == "reactive"),
                       critic_dim=OBS_DIM + ACTION_DIM)  # fmt: skip


class PartialObs:
    """Actor and critic inputs from the partial observation and the previous action; the
    recurrent actor appends nothing itself (the previous action is part of its input)."""

    def __init__(self, arch: str):
        self.arch = arch

    def actor(self, obs, prev_action: Tensor) -> Tensor:
        return torch.cat((student_obs("partial", obs), prev_action.to(obs.estimate.dtype)), -1)

    def critic(self, obs, prev_action: Tensor) -> Tensor:
        return self.actor(obs, prev_action)


class DirectPPOPursuer(TeacherPursuer):
    """A direct-PPO actor as a greedy (clipped-mean) pursuer; it acts on the Kalman estimate,
    so evaluate it with sensing."""

    source = "estimate"

    def bind(self, config) -> None:
        super().bind(config)
        self.build = PartialObs(self.policy.arch)

    def act(self, obs) -> Tensor:
        self.state(obs)  # a clear error when the world has no sensing
        return super().act(obs)

    @classmethod
    def load(cls, checkpoint) -> DirectPPOPursuer:
        return cls(load_direct(checkpoint, "checkpoint")[0])


def load_direct(path, field: str = "checkpoint") -> tuple[ActorCritic, DirectPPOConfig]:
    ck = checkpoints.load(path, "direct-ppo", field)
    cfg = DirectPPOConfig.from_dict(ck["config"])
    policy = make_policy(cfg)
    policy.load_state_dict(ck["model"])
    return policy.eval(), cfg


def greedy_eval(policy: ActorCritic, cfg: DirectPPOConfig, n_ics: int, evader: str = ""):
    """(capture rate, mean time-to-capture) of the greedy policy on the fixed ICs (seed 0), with
    the config's sensing."""
    from learning.evaluate import initial_conditions, run_episodes

    world = dataclasses.replace(cfg.world(0, n_ics), stagger_start=False)
    ics = initial_conditions(n_ics, 0, world)
    ev = evaders_pkg.make(evader or cfg.evader, **cfg.evader_params)
    was = policy.training
    policy.eval()
    out = run_episodes(DirectPPOPursuer(policy), ev, ics, world, cfg.sensing())
    policy.train(was)
    cap = out["captured"]
    return float(cap.mean()), float(np.nanmean(out["time_to_capture"])) if cap.any() else math.nan


def train(
    cfg: DirectPPOConfig,
    out: str | Path,
    *,
    progress: bool = True,
    resume: bool = True,
    stop_after: int | None = None,
) -> dict:
    """Train (or resume) and return {'policy', 'history', 'checkpoint'} (see learning.teacher)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        policy = make_policy(cfg).to(torch.device(cfg.device))

    def evaluate(policy):
        cap, ttc = greedy_eval(policy, cfg, cfg.eval_ics)
        return {"eval_capture_rate": cap, "eval_mean_ttc": ttc}

    return run_ppo(
        cfg,
        out,
        policy,
        PartialObs(policy.arch),
        kind="direct-ppo",
        label=f"{cfg.arch} vs {cfg.evader}",
        evaluate=evaluate,
        sensing=cfg.sensing(),
        progress=progress,
        resume=resume,
        stop_after=stop_after,
    )


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m learning.direct_ppo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--evader", default="random")
    ap.add_argument("--arch", default="feedforward")
    ap.add_argument("--kf-init", default="truth", help="the filter's initial mean: truth, zero")
    add_run_arguments(ap)
    args = ap.parse_args(argv)
    over = dict(
        evader=args.evader, arch=args.arch, kf_init=args.kf_init, seed=args.seed, device=args.device
    )
    over.update(overrides(args))
    return run_training(ap, args, lambda: DirectPPOConfig.from_preset(args.preset, **over), train)


if __name__ == "__main__":
    raise SystemExit(main())
