"""PPO in the style of rsl_rl with the SPEC defaults: clipped surrogate and clipped value loss,
advantage normalisation, adaptive-KL learning rate, and two things taken from rsl_rl because
they made it learn ~1.3x faster per sample (results/benchmarks/ppo_peers.md):

- the grad norms of actor and critic are clipped apart. Rewards are unscaled, so the critic's
  gradient norm grows to ~100 while the actor's stays below 1, and one clip over both shrank
  the actor's step to ~0.002 of its size (grad_clip="global" is that former clip);
- a time-out step is bootstrapped, its reward + gamma V(s) (bootstrap_timeouts=False: the time
  limit a terminal, as before; the critic sees the time to go either way).

Two layers, as rsl_rl splits its algorithms from its runners: `PPO` is the update (one rollout's
storage -> the epochs of minibatch steps), `PPORun` the runner that collects the rollouts of a
pursuer's actor-critic on the world and hands each to it (a learning.training.loop.Training: the
teacher's and direct PPO's algorithm).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import torch
from torch import Tensor

from core.checks import check_bool, check_choice, check_int, check_number
from learning.agents.networks import ActorCritic
from learning.training import loop
from learning.training.storage import RolloutStorage
from learning.world.env import PursuitEvasionEnv
from learning.world.features import ActionScale
from learning.world.sensing import SensingConfig


@dataclass(frozen=True)
class PPOConfig:
    clip: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    lr: float = 1e-3
    schedule: str = "adaptive"  # "adaptive" (KL) or "fixed"
    desired_kl: float = 0.01
    lr_bounds: tuple[float, float] = (1e-5, 1e-2)
    epochs: int = 5
    minibatches: int = 4
    value_coef: float = 1.0
    clip_value: bool = True
    entropy_coef: float = 0.0
    max_grad_norm: float = 1.0
    grad_clip: str = "separate"  # "separate": actor and critic each to max_grad_norm; "global"
    bootstrap_timeouts: bool = True  # a time-out step's reward += gamma V(s), as rsl_rl
    steps_per_env: int = 10

    def __post_init__(self) -> None:
        c = "PPOConfig"
        check_number(c, "clip", self.clip, 0.0, 1.0, lo_open=True)
        check_number(c, "gamma", self.gamma, 0.0, 1.0)
        check_number(c, "lam", self.lam, 0.0, 1.0)
        check_number(c, "lr", self.lr, 0.0, 1.0, lo_open=True)
        check_choice(c, "schedule", self.schedule, ("adaptive", "fixed"))
        check_number(c, "desired_kl", self.desired_kl, 0.0, 10.0, lo_open=True)
        check_int(c, "epochs", self.epochs, 1)
        check_int(c, "minibatches", self.minibatches, 1)
        check_number(c, "value_coef", self.value_coef, 0.0, 1e3)
        check_number(c, "entropy_coef", self.entropy_coef, -1.0, 1.0)
        check_number(c, "max_grad_norm", self.max_grad_norm, 0.0, 1e6, lo_open=True)
        check_choice(c, "grad_clip", self.grad_clip, ("separate", "global"))
        check_bool(c, "clip_value", self.clip_value)
        check_bool(c, "bootstrap_timeouts", self.bootstrap_timeouts)
        check_int(c, "steps_per_env", self.steps_per_env, 1)


def gaussian_log_prob(a: Tensor, mu: Tensor, log_std: Tensor) -> Tensor:
    z = (a - mu) * torch.exp(-log_std)
    return (-0.5 * z.square() - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


def grad_norm(params: Iterable[Tensor]) -> float:
    """The 2-norm of the gradients of params (those that have one; 0 if none): the norm
    torch.nn.utils.clip_grad_norm_ clips."""
    norms = [p.grad.norm() for p in params if p.grad is not None]
    return float(torch.linalg.vector_norm(torch.stack(norms))) if norms else 0.0


#: f(actor gradient norm, critic gradient norm), called before each minibatch's clip
GradNorms = Callable[[float, float], None]


class PPO:
    """The update. on_grad_norms: a GradNorms observer of every minibatch step (diagnostics;
    it reads the gradients, the step is the same with it or without)."""

    def __init__(self, policy: ActorCritic, config: PPOConfig, *,
                 on_grad_norms: GradNorms | None = None):  # fmt: skip
        self.policy = policy
        self.config = config
        self.lr = config.lr
        self.on_grad_norms = on_grad_norms
        self.optimizer = torch.optim.Adam(policy.parameters(), lr=config.lr)
        named = list(policy.named_parameters())
        critic = [p for n, p in named if n.startswith("critic.")]
        actor = [p for n, p in named if not n.startswith("critic.")]
        if not critic:
            raise ValueError(f"{type(policy).__name__} has no 'critic.' parameters to clip apart")
        self.actor_params, self.critic_params = actor, critic  # the actor's: encoder, log-std
        self.clip_groups = [actor, critic] if config.grad_clip == "separate" else [actor + critic]

    def state(self) -> dict:
        """The checkpoint fields of a PPO run: weights, optimiser and the adapted lr."""
        return {
            "model": self.policy.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "lr": self.lr,
        }

    def load_state(self, ck: dict) -> None:
        self.policy.load_state_dict(ck["model"])
        self.optimizer.load_state_dict(ck["optimizer"])
        self.lr = float(ck["lr"])

    def update(self, storage: RolloutStorage, generator: torch.Generator) -> dict[str, float]:
        cfg, pol = self.config, self.policy
        sums = {"value_loss": 0.0, "surrogate_loss": 0.0, "entropy": 0.0, "kl": 0.0}
        n = 0
        for _ in range(cfg.epochs):
            batches = (
                storage.env_minibatches(cfg.minibatches, generator)
                if pol.is_recurrent
                else storage.minibatches(cfg.minibatches, generator)
            )
            for mb in batches:
                if pol.is_recurrent:
                    mu = pol.actor_mean_seq(mb["actor_obs"], mb["hidden0"], mb["starts"])
                else:
                    mu = pol.actor_mean(mb["actor_obs"])[0]
                log_std = pol.log_std.expand_as(mu)
                value = pol.value(mb["critic_obs"])
                log_prob = gaussian_log_prob(mb["actions"], mu, log_std)

                with torch.no_grad():
                    # KL(old || new) of diagonal Gaussians with a shared old std
                    old_log_std = storage.log_std  # (2,), fixed during the rollout
                    kl = (
                        (
                            log_std
                            - old_log_std
                            + (torch.exp(2 * old_log_std) + (mb["mu"] - mu).square())
                            / (2 * torch.exp(2 * log_std))
                            - 0.5
                        )
                        .sum(-1)
                        .mean()
                    )
                if cfg.schedule == "adaptive":
                    lo, hi = cfg.lr_bounds
                    if kl > 2 * cfg.desired_kl:
                        self.lr = max(lo, self.lr / 1.5)
                    elif 0 < kl < cfg.desired_kl / 2:
                        self.lr = min(hi, self.lr * 1.5)
                    for g in self.optimizer.param_groups:
                        g["lr"] = self.lr

                ratio = torch.exp(log_prob - mb["log_prob"])
                adv = mb["advantages"]
                surrogate = -torch.min(
                    adv * ratio, adv * ratio.clamp(1 - cfg.clip, 1 + cfg.clip)
                ).mean()
                ret, old_v = mb["returns"], mb["values"]
                if cfg.clip_value:
                    v_clip = old_v + (value - old_v).clamp(-cfg.clip, cfg.clip)
                    value_loss = torch.max((value - ret).square(), (v_clip - ret).square()).mean()
                else:
                    value_loss = (value - ret).square().mean()
                entropy = (log_std + 0.5 * math.log(2 * math.pi * math.e)).sum(-1).mean()
                loss = surrogate + cfg.value_coef * value_loss - cfg.entropy_coef * entropy

                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if self.on_grad_norms is not None:
                    self.on_grad_norms(grad_norm(self.actor_params), grad_norm(self.critic_params))
                for group in self.clip_groups:
                    torch.nn.utils.clip_grad_norm_(group, cfg.max_grad_norm)
                self.optimizer.step()
                sums["value_loss"] += value_loss.item()
                sums["surrogate_loss"] += surrogate.item()
                sums["entropy"] += entropy.item()
                sums["kl"] += kl.item()
                n += 1
        out = {k: v / n for k, v in sums.items()}
        out["lr"] = self.lr
        out["action_std"] = pol.std.mean().item()
        return out


class PPORun(loop.Training):
    """PPO of a pursuer's actor-critic on the world (the teacher's, and direct PPO's).
    build: actor(obs, prev_action) and critic(obs, prev_action) inputs from the Observation;
    sensing: the world's camera and filter (None: true state only); evaluate: f(policy) ->
    the numbers added to a row at each evaluation; on_grad_norms: PPO's observer.

    Determinism (with learning.training.loop's segments): the initial weights are the caller's;
    each segment builds its world (spawns, evader streams) from the segment seed, draws its
    action noise from a generator on the device seeded with it and its minibatch permutations
    from a CPU generator seeded with it + 1; the global torch RNG is never drawn from."""

    metrics = ("reward", "capture_rate", "eval_capture_rate", "value_loss", "surrogate_loss", "lr")

    def __init__(self, cfg, policy: ActorCritic, build, *, kind: str, evaluate,
                 sensing: SensingConfig | None = None,
                 on_grad_norms: GradNorms | None = None):  # fmt: skip
        super().__init__(cfg)
        self.kind, self.label = kind, f"{cfg.arch} vs {cfg.evader}"
        self.desc = f"{kind} {self.label}"
        self.policy, self.build, self.sensing, self._evaluate = policy, build, sensing, evaluate
        self.algo = PPO(policy, cfg.ppo, on_grad_norms=on_grad_norms)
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
