"""The MARL evader: PPO against a frozen, fully observable teacher pursuer (SPEC "marl").

    python -m learning.marl --preset quick --pursuer runs/teacher-random/checkpoint.pt \
        --out runs/marl [--seed 0] [--iterations N] [--max-minutes M] [--device cuda]

Writes <out>/checkpoint.pt (training state), <out>/evader.pt (evaders.marl.save_actor format:
evaders.make("marl", checkpoint=...) loads it), curves.csv and curves.png. Re-running the same
command resumes from the last checkpoint; segments, seeding and resume work as in
learning.training.loop (bitwise-identical final weights after a kill).

The evader is rewarded as its world rewards an evader (WorldConfig.evader_reward: +0.4 d^2 per
step and -16 on capture, SPEC, R's scaling of the paper's +2 d^2 / -80; the world is its pursuer
checkpoint's, as the PettingZoo evader's is its env's); PPO sees it times `reward_scale` (0.01:
d grows to tens of metres while the pursuer is slow, and the value clip is absolute), the curves
show it unscaled. Its action fills an 8-step command buffer (evaders.marl.MarlEvader): the
command chosen now is executed `buffer_steps` steps later. PPO works in the actor's raw
(pre-squash) output space: the Gaussian action a ~ N(mu, std) is squashed onto the evader's
bounds only when it enters the buffer. The critic sees the actor's features, the committed
buffer (in the order due, scaled to [-1, 1]) and the time-to-go, so its state is Markov although
the actor's is not.

Pursuer speed curriculum: the paper raises the pre-trained pursuer's speed by 20 % at iterations
[1800, 2000, 2400, 2800, 3100, 3800] of 4001 and does not say where it starts; SPEC caps it at
3 m/s. We start at cap / 1.2^6 (~1.0 m/s), so the sixth step lands exactly on the 3 m/s cap, and
scale the milestones to the run length (fractions of `iterations`). The teacher's linear speed
command is multiplied by speed / v_max (its turn rate is untouched). Greedy evaluations always
use the teacher at full speed.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import Tensor, nn

from core.checks import ConfigError, check_int, check_number
from core.registry import no_imports
from evaders.base import EvaderObs, WorldSpec
from evaders.marl import MarlActorConfig, MarlEvader, save_actor
from learning.agents.learned import TeacherPursuer
from learning.agents.networks import EmpiricalNormalization, mlp
from learning.cli import training_cli
from learning.training import loop, presets
from learning.training.ppo import PPO, PPOConfig, gaussian_log_prob
from learning.training.storage import RolloutStorage
from learning.training.teacher import load_teacher
from learning.world.env import PursuitEvasionEnv, WorldConfig

#: the paper's curriculum milestones, as fractions of its 4001 iterations
PAPER_MILESTONES = tuple(m / 4001 for m in (1800, 2000, 2400, 2800, 3100, 3800))


@dataclass(frozen=True)
class MarlConfig(presets.RunConfig):
    PRESETS = presets.MARL
    WORLD_FROM = "pursuer"
    NESTED = {"actor": MarlActorConfig, "ppo": PPOConfig}

    pursuer: str = ""  # a teacher checkpoint (learning.training.teacher), trained vs random
    iterations: int = 300
    eval_every: int = 25  # iterations between greedy evaluations on fixed ICs; 0: off
    reward_scale: float = 0.01  # the learner sees reward * reward_scale (curves: unscaled)
    init_std: float = 1.0  # initial action std in the actor's raw (pre-squash) space
    actor: MarlActorConfig = field(default_factory=MarlActorConfig)
    critic_hidden: tuple[int, ...] = (128, 128)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    milestones: tuple[float, ...] = PAPER_MILESTONES  # fractions of `iterations`
    speed_factor: float = 1.2
    speed_cap: float = 3.0  # [m/s]
    speed_start: float = 0.0  # [m/s]; 0: speed_cap / speed_factor ** len(milestones)

    def __post_init__(self) -> None:
        c = "MarlConfig"
        if not isinstance(self.pursuer, str) or not self.pursuer:
            raise ConfigError(f"{c}.pursuer = {self.pursuer!r} must name a teacher checkpoint")
        self.check_run()
        check_number(c, "reward_scale", self.reward_scale, 0.0, 1e6, lo_open=True)
        check_number(c, "init_std", self.init_std, 0.0, 10.0, lo_open=True)
        hidden = tuple(int(h) for h in self.critic_hidden)
        object.__setattr__(self, "critic_hidden", hidden)
        for i, h in enumerate(hidden):
            check_int(c, f"critic_hidden[{i}]", h, 1, 1 << 16)
        ms = tuple(float(m) for m in self.milestones)
        object.__setattr__(self, "milestones", ms)
        for i, m in enumerate(ms):
            check_number(c, f"milestones[{i}]", m, 0.0, 1.0)
        if list(ms) != sorted(ms):
            raise ConfigError(f"{c}.milestones = {ms} must be non-decreasing")
        check_number(c, "speed_factor", self.speed_factor, 1.0, 100.0)
        check_number(c, "speed_cap", self.speed_cap, 0.0, 1e3, lo_open=True)
        check_number(c, "speed_start", self.speed_start, 0.0, self.speed_cap)
        if self.ppo.minibatches > self.num_envs * self.ppo.steps_per_env:
            raise ConfigError(
                f"{c}.ppo.minibatches = {self.ppo.minibatches} exceeds the rollout's samples"
            )
        # the frozen pursuer: fails now, naming the field, if missing or not a teacher
        load_teacher(self.pursuer, f"{c}.pursuer")

    def world(self, seed: int = 0, num_envs: int | None = None) -> WorldConfig:
        """The world the evader trains in: its pursuer's (the teacher checkpoint's training
        world), whose evader reward terms are the evader's reward."""
        return pursuer_of(self)[1].world(seed, num_envs or self.num_envs)

    @property
    def first_speed(self) -> float:
        if self.speed_start > 0:
            return self.speed_start
        return self.speed_cap / self.speed_factor ** len(self.milestones)

    def milestone_iterations(self) -> list[int]:
        """The curriculum milestones of this run, in iterations (the paper's at 4001)."""
        return [round(m * self.iterations) for m in self.milestones]

    def pursuer_speed(self, iteration: int) -> float:
        """The pursuer's top speed [m/s] during 0-based `iteration`: x speed_factor at every
        milestone reached, capped at speed_cap."""
        k = sum(iteration >= m for m in self.milestone_iterations())
        return min(self.speed_cap, self.first_speed * self.speed_factor**k)


def pursuer_of(cfg: MarlConfig):
    """The frozen teacher of a run and its training config (on the run's device)."""
    teacher, tcfg = load_teacher(cfg.pursuer, "MarlConfig.pursuer")
    with no_imports():  # the teacher's evader is never played here
        return teacher, dataclasses.replace(tcfg, device=cfg.device)


def evader_reward(distance2: Tensor, captured: Tensor, world: WorldConfig | MarlConfig) -> Tensor:
    """The evader's reward of one step in float32: its world's (WorldConfig.evader_reward; a
    MarlConfig's world is its pursuer's, MarlConfig.world)."""
    if isinstance(world, MarlConfig):
        world = world.world()
    return world.evader_reward(distance2.float(), captured.float())


class MarlActorCritic(nn.Module):
    """The MARL actor (an evaders.marl MLP, saved alone) with a state-std Gaussian and a critic,
    in the interface learning.training.ppo.PPO trains."""

    is_recurrent = False

    def __init__(self, actor: MarlActorConfig, critic_hidden: tuple[int, ...], init_std: float):
        super().__init__()
        self.config = actor
        self.actor = actor.build()
        self.critic_dim = actor.obs_dim + 2 * actor.buffer_steps + 1
        self.critic_norm = EmpiricalNormalization(self.critic_dim)
        self.critic = mlp(self.critic_dim, critic_hidden, 1)
        self.log_std = nn.Parameter(torch.full((2,), math.log(init_std)))

    @property
    def actor_dim(self) -> int:
        return self.config.obs_dim

    @property
    def std(self) -> Tensor:
        return self.log_std.exp()

    def actor_mean(self, actor_obs: Tensor, hidden=None, starts=None):
        return self.actor(actor_obs), None

    def value(self, critic_obs: Tensor) -> Tensor:
        return self.critic(self.critic_norm(critic_obs)).squeeze(-1)


class LearningMarlEvader(MarlEvader):
    """A MarlEvader that explores: each step it commits squash(a), a ~ N(mu, std) around the
    actor's raw output, and records the actor input, mu, a and log-prob of that step.

    The noise of the next step is drawn ahead (`pending`), so plan() of an environment whose
    buffer is not yet filled predicts exactly the command act() will commit."""

    def __init__(self, model: MarlActorCritic):
        super().__init__(actor=model.actor, config=model.config)
        self.model = model

    def bind(self, spec: WorldSpec) -> None:
        super().bind(spec)
        self.pending = torch.randn(
            spec.num_envs, 2, generator=self.generator, device=spec.device, dtype=spec.dtype
        )
        self.centre, self.half = (self.high + self.low) / 2, (self.high - self.low) / 2
        self.record: dict[str, Tensor] = {}

    @torch.no_grad()
    def _sample(self, obs: EvaderObs):
        x = self.config.features_of(obs).float()
        mu = self.actor(x)
        a = mu + self.model.std * self.pending.float()
        return x, mu, a

    def command(self, obs: EvaderObs) -> Tensor:  # used by plan() for unfilled buffers
        return self.squash(self._sample(obs)[2]).to(self.buffer.dtype)

    def act(self, obs: EvaderObs) -> Tensor:
        x, mu, a = self._sample(obs)
        logp = gaussian_log_prob(a, mu, self.model.log_std.detach().expand_as(mu))
        self.record = {"actor_obs": x, "mu": mu, "action": a, "log_prob": logp}
        new = self.squash(a).to(self.buffer.dtype)
        self._fill_fresh(obs, new)
        now = self.buffer[:, self.head].clone()
        self.buffer[:, self.head] = new
        self.head = (self.head + 1) % self.config.buffer_steps
        self.pending = torch.randn(
            self.pending.shape, generator=self.generator, device=self.pending.device
        ).to(self.pending.dtype)
        return now

    def critic_obs(self, obs: EvaderObs) -> Tensor:
        """Actor features + the committed buffer (order due, in [-1, 1]) + (T - t) / T."""
        b = self.config.buffer_steps
        buf = (self.plan(obs, b) - self.centre) / self.half
        ttg = (obs.time_to_go / obs.horizon_s).unsqueeze(-1)
        return torch.cat((self.config.features_of(obs), buf.flatten(1), ttg), -1).float()


class CurriculumPursuer(TeacherPursuer):
    """The frozen teacher with its linear speed command scaled by speed / v_max."""

    def __init__(self, policy, speed: float):
        super().__init__(policy)
        self.speed = speed

    def act(self, obs) -> Tensor:
        u = super().act(obs)
        scale = torch.tensor([self.speed / self.world.pursuer.v_max, 1.0], device=u.device)
        return u * scale.to(u.dtype)


class MarlRun(loop.Training):
    """PPO of the evader against the frozen teacher, with the pursuer's speed curriculum."""

    kind = "marl"
    label = desc = "marl evader"
    # the evader's reward terms, now the world's (WorldConfig.evader_reward), at their defaults
    retired = {"distance_reward": 0.4, "capture_penalty": 16.0}
    metrics = ("reward", "capture_rate", "eval_capture_rate", "eval_mean_ttc", "pursuer_speed",
               "value_loss", "action_std")  # fmt: skip

    def __init__(self, cfg: MarlConfig, out: Path):
        super().__init__(cfg)
        self.dev = torch.device(cfg.device)
        self.ev_path = out / "evader.pt"
        teacher, self.tcfg = pursuer_of(cfg)
        self.teacher = teacher.to(self.dev)
        with torch.random.fork_rng(devices=[]):  # the initial weights come from the seed alone
            torch.manual_seed(cfg.seed)
            self.model = MarlActorCritic(cfg.actor, cfg.critic_hidden, cfg.init_std).to(self.dev)
        self.algo = PPO(self.model, cfg.ppo)
        n, T = cfg.num_envs, cfg.ppo.steps_per_env
        self.samples = n * T
        self.storage = RolloutStorage(T, n, self.model.actor_dim, self.model.critic_dim)
        self.storage.to(self.dev)

    def state(self) -> dict:
        return self.algo.state()

    def load_state(self, ck: dict) -> None:
        self.algo.load_state(ck)

    def segment(self, seed: int) -> None:
        n = self.cfg.num_envs
        self.learner = LearningMarlEvader(self.model)
        self.env = PursuitEvasionEnv(self.tcfg.world(seed, n), self.learner)
        self.pursuer = CurriculumPursuer(self.teacher, self.cfg.first_speed)
        self.pursuer.bind(self.env.config)
        self.obs = self.env.reset()
        self.cpu_gen = torch.Generator().manual_seed(seed + 1)
        self.starts = torch.ones(n, dtype=torch.bool, device=self.dev)
        self.stats = loop.EpisodeStats(n, self.dev, returns=True)

    def iteration(self, it: int) -> dict:
        cfg, model, storage, env, learner, stats = (
            self.cfg, self.model, self.storage, self.env, self.learner, self.stats
        )  # fmt: skip
        speed = cfg.pursuer_speed(it)
        self.pursuer.speed = speed
        obs, starts = self.obs, self.starts
        storage.clear()
        storage.log_std = model.log_std.detach().clone()
        stats.begin()
        with torch.no_grad():
            for _ in range(storage.steps):
                co = learner.critic_obs(env.evader_obs())
                model.critic_norm.update(co)
                value = model.value(co)
                obs, _, done, info = env.step(self.pursuer.act(obs))
                done = done.clone()
                r = evader_reward(info["distance2"], info["captured"], env.config)
                rec = learner.record
                storage.add(
                    rec["actor_obs"], co, starts, rec["action"], rec["mu"],
                    rec["log_prob"], value, r * cfg.reward_scale, done,
                    info["truncated"] & ~info["captured"],
                )  # fmt: skip
                stats.step(done, info["captured"], r)
                if done.any():
                    self.pursuer.reset(done.nonzero().squeeze(1))
                starts = done
            last_value = model.value(learner.critic_obs(env.evader_obs()))
        self.obs, self.starts = obs, starts
        storage.compute_returns(last_value, cfg.ppo.gamma, cfg.ppo.lam, cfg.ppo.bootstrap_timeouts)
        update = self.algo.update(storage, self.cpu_gen)
        return {**stats.row(), "pursuer_speed": speed, **update}

    def evaluate(self) -> dict:
        """The full-speed teacher against the greedy evader on the fixed evaluation ICs."""
        ev = MarlEvader(actor=copy.deepcopy(self.model.actor), config=self.model.config)
        pursuer = TeacherPursuer(self.teacher)
        return loop.greedy_eval(pursuer, self.tcfg, self.teacher, self.cfg.eval_ics, ev)

    def postfix(self, row: dict) -> dict:
        return {**super().postfix(row), "speed": f"{row['pursuer_speed']:.2f}"}

    def saving(self, iteration: int) -> None:
        save_actor(self.ev_path, self.model.actor, self.cfg.actor)

    def result(self, complete: bool) -> dict:
        return {"evader": self.ev_path if complete else None}


def train(cfg: MarlConfig, out: str | Path, **run) -> dict:
    """Train (or resume) and return {'evader': Path of evader.pt, 'history', 'checkpoint'};
    run: the options of learning.training.loop.run (progress, resume, stop_after)."""
    algo = MarlRun(cfg, Path(out))
    return loop.run(algo, out, **run)


#: the CLI: its options are the config fields it names
main = training_cli(
    "python -m learning.marl", __doc__, MarlConfig, train, ("pursuer",), required=("pursuer",)
)


if __name__ == "__main__":
    raise SystemExit(main())
