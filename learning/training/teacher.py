"""The fully observable teacher: PPO over the batched world (learning.training.ppo.PPORun).

    python -m learning.teacher --preset quick --evader random --arch lookahead --seed 0 \
        --out runs/teacher-random [--device cuda] [--iterations N] [--max-minutes M]

Writes <out>/checkpoint.pt (weights + full config), curves.csv and curves.png. Re-running the
same command resumes from the last checkpoint (segments and resume: learning.training.loop).
The trained teacher plays as `agents.make("teacher", checkpoint=...)`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch

from core import checkpoints
from core.checks import ConfigError, check_choice, check_int, check_number
from evaders.registry import check_evader
from learning.agents.learned import TeacherPursuer, teacher_policy
from learning.agents.networks import ARCHS, ActorCritic, NetConfig
from learning.cli import training_cli
from learning.training import loop, presets
from learning.training.ppo import GradNorms, PPOConfig, PPORun
from learning.world.env import WorldConfig
from learning.world.features import TeacherObs


@dataclass(frozen=True)
class TeacherConfig(presets.RunConfig):
    PRESETS = presets.TEACHER
    NESTED = {"net": NetConfig, "ppo": PPOConfig}

    evader: str = "random"
    arch: str = "lookahead"
    iterations: int = 250
    future_steps: int = 8
    lag_tau: float = 0.0
    reward_scale: float = 1.0  # the learner sees reward * reward_scale (curves: unscaled)
    evader_params: dict = field(default_factory=dict)
    net: NetConfig = field(default_factory=NetConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)

    def __post_init__(self) -> None:
        c = "TeacherConfig"
        check_evader(c, self.evader)
        check_choice(c, "arch", self.arch, ARCHS)
        self.check_run()
        check_int(c, "future_steps", self.future_steps, 1, 1000)
        check_number(c, "reward_scale", self.reward_scale, 0.0, 1e6, lo_open=True)
        if self.ppo.minibatches > (
            self.num_envs if self.arch == "lookback" else self.num_envs * self.ppo.steps_per_env
        ):
            raise ConfigError(
                f"{c}.ppo.minibatches = {self.ppo.minibatches} exceeds the rollout's "
                f"{'environments' if self.arch == 'lookback' else 'samples'}"
            )

    def sensing(self) -> None:
        return None  # the teacher sees the true state

    def world(self, seed: int, num_envs: int | None = None) -> WorldConfig:
        return self.make_world(
            num_envs=num_envs or self.num_envs,
            future_steps=self.future_steps,
            lag_tau=self.lag_tau,
            stagger_start=True,
            seed=seed,
            device=self.device,
        )


def load_teacher(path, field: str = "teacher") -> tuple[ActorCritic, TeacherConfig]:
    """The network and its training config (validated: its evader must be known here)."""
    ck = checkpoints.load(path, "teacher", field)
    try:
        cfg = TeacherConfig.from_dict(ck["config"], checkpoint=path)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{field} = {str(path)!r}: its config does not load ({e})") from None
    return teacher_policy(ck, f"{field} = {str(path)!r}"), cfg


def greedy_episodes(policy: ActorCritic, cfg: TeacherConfig, n_ics: int, evader=None) -> dict:
    """The greedy teacher on the fixed evaluation ICs (loop.greedy_episodes), true state."""
    return loop.greedy_episodes(TeacherPursuer(policy), cfg, policy, n_ics, evader)


def train(
    cfg: TeacherConfig,
    out: str | Path,
    *,
    probe=None,
    on_grad_norms: GradNorms | None = None,
    **run,
) -> dict:
    """Train (or resume) and return {'policy', 'history', 'checkpoint'} (learning.training.loop).

    probe: f(policy) -> dict of numbers added to the row at each evaluation (default: greedy
    capture rate and mean time-to-capture on the fixed ICs); on_grad_norms: PPO's observer of
    the gradient norms before each clip (learning.training.ppo.GradNorms)."""
    with torch.random.fork_rng(devices=[]):  # the initial weights come from the seed alone
        torch.manual_seed(cfg.seed)
        policy = ActorCritic(cfg.arch, cfg.future_steps, cfg.net).to(torch.device(cfg.device))

    def evaluate(policy):
        if probe is not None:
            return probe(policy)
        return loop.greedy_eval(TeacherPursuer(policy), cfg, policy, cfg.eval_ics)

    build = TeacherObs(cfg.arch, cfg.world(0).horizon_s, cfg.net.angle, cfg.net.obstacles)
    algo = PPORun(cfg, policy, build, kind="teacher", evaluate=evaluate,
                  on_grad_norms=on_grad_norms)  # fmt: skip
    return loop.run(algo, out, **run)


#: the CLI: its options are the config fields it names
main = training_cli("python -m learning.teacher", __doc__, TeacherConfig, train, ("evader", "arch"))


if __name__ == "__main__":
    raise SystemExit(main())
