"""PPO in the style of rsl_rl with the SPEC defaults: clipped surrogate and clipped value loss,
advantage normalisation, adaptive-KL learning rate, and two things taken from rsl_rl because
they made it learn ~1.3x faster per sample (results/benchmarks/ppo_peers.md):

- the grad norms of actor and critic are clipped apart. Rewards are unscaled, so the critic's
  gradient norm grows to ~100 while the actor's stays below 1, and one clip over both shrank
  the actor's step to ~0.002 of its size (grad_clip="global" is that former clip);
- a time-out step is bootstrapped, its reward + gamma V(s) (bootstrap_timeouts=False: the time
  limit a terminal, as before; the critic sees the time to go either way).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from core.checks import check_bool, check_choice, check_int, check_number
from learning.agents.networks import ActorCritic
from learning.training.storage import RolloutStorage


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


class PPO:
    def __init__(self, policy: ActorCritic, config: PPOConfig):
        self.policy = policy
        self.config = config
        self.lr = config.lr
        self.optimizer = torch.optim.Adam(policy.parameters(), lr=config.lr)
        named = list(policy.named_parameters())
        critic = [p for n, p in named if n.startswith("critic.")]
        actor = [p for n, p in named if not n.startswith("critic.")]
        if not critic:
            raise ValueError(f"{type(policy).__name__} has no 'critic.' parameters to clip apart")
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
