"""PPO directly on partial observations, no teacher (SPEC C7: it "never beat random").

    python -m learning.direct_ppo --preset quick --evader random --arch feedforward --seed 0 \
        --out runs/direct-ppo-random [--device cuda] [--iterations N] [--max-minutes M]

Actor and critic see only what the partial student sees: the Kalman filter's mean and (log)
covariance under the limited field of view, this step's detection flag and the previous action
(arch "feedforward": one MLP on them; "recurrent": an LSTM over them, like the lookback
teacher). Rewards and PPO are the teacher's (learning.training.ppo.PPORun), segments,
checkpoints, resume and curves learning.training.loop's. Evaluate through the registry:
`agents.make("direct-ppo", checkpoint=PATH)`, which brings the camera and filter it was trained
with; compare with the "random-action" pursuer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import torch

from core.checks import ConfigError, check_choice, check_number
from evaders.registry import check_evader
from learning.agents.learned import DirectPPOPursuer
from learning.agents.networks import DIRECT_ARCHS, NetConfig, direct_actor_critic
from learning.cli import training_cli
from learning.training import loop, presets
from learning.training.ppo import PPOConfig, PPORun
from learning.world.env import WorldConfig
from learning.world.features import PartialObs
from learning.world.sensing import SensingConfig


@dataclass(frozen=True)
class DirectPPOConfig(presets.RunConfig):
    PRESETS = presets.DIRECT_PPO
    NESTED = {"net": NetConfig, "ppo": PPOConfig}

    evader: str = "random"
    evader_params: dict = field(default_factory=dict)
    arch: str = "feedforward"  # "feedforward" or "recurrent"
    net: NetConfig = field(default_factory=NetConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    reward_scale: float = 1.0
    eval_every: int = 20
    fov: float = 1.54  # [rad] the camera
    kf_init: str = "truth"  # the filter's initial mean: "truth" (the SPEC world) or "zero"

    def __post_init__(self) -> None:
        c = "DirectPPOConfig"
        self.check_run()
        check_evader(c, self.evader)
        check_choice(c, "arch", self.arch, tuple(DIRECT_ARCHS))
        check_choice(c, "kf_init", self.kf_init, ("truth", "zero"))
        check_number(c, "fov", self.fov, 0.0, 2 * math.pi, lo_open=True)
        check_number(c, "reward_scale", self.reward_scale, 0.0, 1e6, lo_open=True)
        units = self.num_envs * (1 if self.arch == "recurrent" else self.ppo.steps_per_env)
        if self.ppo.minibatches > units:
            raise ConfigError(
                f"{c}.ppo.minibatches = {self.ppo.minibatches} exceeds the rollout's "
                f"{'environments' if self.arch == 'recurrent' else 'samples'}"
            )

    def world(self, seed: int, num_envs: int | None = None) -> WorldConfig:
        return self.make_world(
            num_envs=num_envs or self.num_envs,
            future_steps=0,  # nobody sees the future
            stagger_start=True,
            seed=seed,
            device=self.device,
        )

    def sensing(self) -> SensingConfig:
        return self.make_camera(self.fov, self.kf_init)


def train(cfg: DirectPPOConfig, out: str | Path, **run) -> dict:
    """Train (or resume) and return {'policy', 'history', 'checkpoint'} (learning.training.loop)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        policy = direct_actor_critic(cfg.arch, cfg.net).to(torch.device(cfg.device))

    def evaluate(policy):
        return loop.greedy_eval(DirectPPOPursuer(policy, cfg.sensing()), cfg, policy, cfg.eval_ics)

    build = PartialObs(policy.arch, policy.config.angle)
    algo = PPORun(cfg, policy, build, kind="direct-ppo", evaluate=evaluate, sensing=cfg.sensing())
    return loop.run(algo, out, **run)


#: the CLI: its options are the config fields it names
main = training_cli(
    "python -m learning.direct_ppo", __doc__, DirectPPOConfig, train, ("evader", "arch", "kf_init")
)


if __name__ == "__main__":
    raise SystemExit(main())
