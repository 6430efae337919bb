"""The fully observable teacher: PPO over the batched world (CleanRL-style loop, rsl_rl parts).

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
from learning.training.ppo import PPO, PPOConfig, gaussian_log_prob
from learning.training.storage import RolloutStorage
from learning.world.env import PursuitEvasionEnv, WorldConfig
from learning.world.features import ActionScale, TeacherObs
from learning.world.sensing import SensingConfig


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


class PPORun(loop.Training):
    """PPO of a pursuer's actor-critic on the world (the teacher's, and direct PPO's).
    build: actor(obs, prev_action) and critic(obs, prev_action) inputs from the Observation;
    sensing: the world's camera and filter (None: true state only); evaluate: f(policy) ->
    the numbers added to a row at each evaluation."""

    metrics = ("reward", "capture_rate", "eval_capture_rate", "value_loss", "surrogate_loss", "lr")

    def __init__(self, cfg, policy: ActorCritic, build, *, kind: str, evaluate,
                 sensing: SensingConfig | None = None):  # fmt: skip
        super().__init__(cfg)
        self.kind, self.label = kind, f"{cfg.arch} vs {cfg.evader}"
        self.desc = f"{kind} {self.label}"
        self.policy, self.build, self.sensing, self._evaluate = policy, build, sensing, evaluate
        self.algo = PPO(policy, cfg.ppo)
        self.dev = torch.device(cfg.device)
        n, T = cfg.num_envs, cfg.ppo.steps_per_env
        self.samples = n * T
        self.storage = RolloutStorage(T, n, policy.actor_dim, policy.critic_dim).to(self.dev)
        self.scale = ActionScale(cfg.world(0).pursuer, device=self.dev)

    def state(self) -> dict:
        return self.algo.state()

    def load_state(self, ck: dict) -> None:
        self.algo.load_state(ck)

    def segment(self, seed: int) -> None:
        cfg, n, dev = self.cfg, self.cfg.num_envs, self.dev
        self.env = PursuitEvasionEnv(
            cfg.world(seed), cfg.evader, sensing=self.sensing, **cfg.evader_params
        )
        self.obs = self.env.reset()
        self.gen = torch.Generator(device=dev).manual_seed(seed)
        self.cpu_gen = torch.Generator().manual_seed(seed + 1)
        self.hidden = self.policy.init_hidden(n, dev)
        self.prev = torch.zeros(n, 2, device=dev)
        self.starts = torch.ones(n, dtype=torch.bool, device=dev)
        self.stats = loop.EpisodeStats(n, dev, returns=True)

    def iteration(self, it: int) -> dict:
        policy, build, storage, env, stats = (
            self.policy, self.build, self.storage, self.env, self.stats
        )  # fmt: skip
        obs, hidden, prev, starts = self.obs, self.hidden, self.prev, self.starts
        storage.clear()
        storage.hidden0 = None if hidden is None else tuple(h.clone() for h in hidden)
        storage.log_std = policy.log_std.detach().clone()
        stats.begin()
        with torch.no_grad():
            for _ in range(storage.steps):
                ao, co = build.actor(obs, prev).float(), build.critic(obs, prev).float()
                policy.update_normalizers(ao, co)
                mu, hidden = policy.actor_mean(ao, hidden, starts)
                value = policy.value(co)
                noise = torch.randn(mu.shape, generator=self.gen, device=self.dev)
                a = mu + policy.std * noise
                logp = gaussian_log_prob(a, mu, policy.log_std.expand_as(mu))
                obs, reward, done, info = env.step(self.scale.to_command(a).to(env.dtype))
                done = done.clone()
                r = reward.float()
                timeout = info["truncated"] & ~info["captured"]
                storage.add(ao, co, starts, a, mu, logp, value, r * self.cfg.reward_scale, done,
                            timeout)  # fmt: skip
                stats.step(done, info["captured"], r)
                prev = a.clamp(-1.0, 1.0) * (~done).unsqueeze(-1)
                starts = done
            last_value = policy.value(build.critic(obs, prev).float())
        self.obs, self.hidden, self.prev, self.starts = obs, hidden, prev, starts
        p = self.cfg.ppo
        storage.compute_returns(last_value, p.gamma, p.lam, p.bootstrap_timeouts)
        update = self.algo.update(storage, self.cpu_gen)
        return {**stats.row(), **update}

    def evaluate(self) -> dict:
        return self._evaluate(self.policy)

    def postfix(self, row: dict) -> dict:
        return {**super().postfix(row), "reward": f"{row['reward']:.1f}"}

    def result(self, complete: bool) -> dict:
        return {"policy": self.policy.eval() if complete else self.policy}


def train(
    cfg: TeacherConfig,
    out: str | Path,
    *,
    probe=None,
    **run,
) -> dict:
    """Train (or resume) and return {'policy', 'history', 'checkpoint'} (learning.training.loop).

    probe: f(policy) -> dict of numbers added to the row at each evaluation (default: greedy
    capture rate and mean time-to-capture on the fixed ICs)."""
    with torch.random.fork_rng(devices=[]):  # the initial weights come from the seed alone
        torch.manual_seed(cfg.seed)
        policy = ActorCritic(cfg.arch, cfg.future_steps, cfg.net).to(torch.device(cfg.device))

    def evaluate(policy):
        if probe is not None:
            return probe(policy)
        return loop.greedy_eval(TeacherPursuer(policy), cfg, policy, cfg.eval_ics)

    build = TeacherObs(cfg.arch, cfg.world(0).horizon_s, cfg.net.angle)
    algo = PPORun(cfg, policy, build, kind="teacher", evaluate=evaluate)
    return loop.run(algo, out, **run)


#: the CLI: its options are the config fields it names
main = training_cli("python -m learning.teacher", __doc__, TeacherConfig, train, ("evader", "arch"))


if __name__ == "__main__":
    raise SystemExit(main())
