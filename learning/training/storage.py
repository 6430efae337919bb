"""Rollout storage for PPO: (T, N) buffers of one iteration, GAE, and minibatches.

Feed-forward policies are trained on minibatches of single samples; a recurrent policy on
minibatches of whole environments (all T steps each), replayed from the LSTM state stored at the
start of the rollout, with the state zeroed where an episode started (CleanRL's LSTM-PPO).
"""

from __future__ import annotations

from collections.abc import Iterator

import torch
from torch import Tensor


class RolloutStorage:
    def __init__(self, steps: int, num_envs: int, actor_dim: int, critic_dim: int, action_dim=2):
        z = lambda *s, **kw: torch.zeros(steps, num_envs, *s, **kw)  # noqa: E731
        self.steps, self.num_envs = steps, num_envs
        self.actor_obs = z(actor_dim)
        self.critic_obs = z(critic_dim)
        self.actions = z(action_dim)
        self.mu = z(action_dim)
        self.log_prob = z()
        self.values = z()
        self.rewards = z()
        self.dones = z(dtype=torch.bool)  # the episode ended with this step (terminal)
        self.timeouts = z(dtype=torch.bool)  # ... by the time limit, not by capture
        self.starts = z(dtype=torch.bool)  # the episode began at this observation
        self.returns = z()
        self.advantages = z()
        self.hidden0 = None  # recurrent policies: LSTM state before step 0
        self.log_std = None  # the policy's log-std while the rollout was taken
        self.t = 0

    def to(self, device) -> RolloutStorage:
        for k, v in vars(self).items():
            if isinstance(v, Tensor):
                setattr(self, k, v.to(device))
        return self

    def add(self, actor_obs, critic_obs, starts, action, mu, log_prob, value, reward, done,
            timeout=False):  # fmt: skip
        t = self.t
        self.timeouts[t] = timeout
        self.actor_obs[t] = actor_obs
        self.critic_obs[t] = critic_obs
        self.starts[t] = starts
        self.actions[t] = action
        self.mu[t] = mu
        self.log_prob[t] = log_prob
        self.values[t] = value
        self.rewards[t] = reward
        self.dones[t] = done
        self.t += 1

    def clear(self) -> None:
        self.t = 0
        self.hidden0 = None

    def compute_returns(
        self, last_value: Tensor, gamma: float, lam: float, bootstrap_timeouts: bool = False
    ) -> None:
        """GAE(lambda). Episodes end by capture or by the time limit. The critic sees the
        time-to-go, so both are true terminals of its MDP; bootstrap_timeouts adds
        gamma V(s) to the reward of a time-out step as rsl_rl does, which treats the limit
        as a cut of an endless game (learned faster: results/benchmarks/ppo_peers.md)."""
        adv = torch.zeros_like(last_value)
        rewards = self.rewards
        if bootstrap_timeouts:
            rewards = rewards + gamma * self.values * self.timeouts
        for t in reversed(range(self.steps)):
            next_value = last_value if t == self.steps - 1 else self.values[t + 1]
            live = (~self.dones[t]).to(adv.dtype)
            delta = rewards[t] + gamma * next_value * live - self.values[t]
            adv = delta + gamma * lam * live * adv
            self.advantages[t] = adv
        self.returns.copy_(self.advantages + self.values)
        a = self.advantages
        self.advantages.copy_((a - a.mean()) / (a.std() + 1e-8))

    def minibatches(self, n: int, generator: torch.Generator) -> Iterator[dict]:
        """Flat samples in n shuffled minibatches."""
        total = self.steps * self.num_envs
        perm = torch.randperm(total, generator=generator)
        flat = {k: getattr(self, k).flatten(0, 1) for k in self._keys()}
        for idx in perm.chunk(n):
            yield {k: v[idx] for k, v in flat.items()}

    def env_minibatches(self, n: int, generator: torch.Generator) -> Iterator[dict]:
        """Whole-environment sequences (T, n_env, ...) with their initial LSTM state."""
        perm = torch.randperm(self.num_envs, generator=generator)
        for idx in perm.chunk(n):
            mb = {k: getattr(self, k)[:, idx] for k in self._keys()}
            mb["starts"] = self.starts[:, idx]
            mb["hidden0"] = tuple(h[:, idx] for h in self.hidden0)
            yield mb

    @staticmethod
    def _keys():
        return (
            "actor_obs",
            "critic_obs",
            "actions",
            "mu",
            "log_prob",
            "values",
            "returns",
            "advantages",
        )
