"""The world as a PettingZoo ParallelEnv: a pursuer and an evader, both acting from outside
(optional: pip install -e ".[gym]").

    from learning.adapters.pettingzoo import parallel_env
    env = parallel_env(evader_features=("rel_pursuer", "time_to_go"))
    env = parallel_env(sensing=True, variant="legged", render_mode="rgb_array")

Agents "pursuer" and "evader" in one world (num_envs = 1). The pursuer's observation, action and
reward are the Gymnasium env's (learning.adapters.gymnasium); the evader sees the MARL evader's
features (evaders.marl), commands [v, w] within the evader's bounds and is rewarded as the world
rewards an evader (WorldConfig.evader_reward: +0.4 d^2 per step, -16 on capture; the MARL
training reads the same terms from its world). An episode ends for both on capture or at the
time limit. render_mode "rgb_array" / "human" draw as the Gymnasium env does.
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv

from evaders.base import Evader
from evaders.marl import MarlActorConfig
from learning.adapters.gymnasium import RENDER_MODES, Batch, Rendering, command_box


class _Puppet(Evader):
    """An evader whose command is set from outside every step (PettingZoo's "evader")."""

    reactive = True

    def bind(self, spec) -> None:
        super().bind(spec)
        self.command = torch.zeros(spec.num_envs, 2, device=spec.device, dtype=spec.dtype)

    def reset(self, ids=None) -> None:
        pass

    def act(self, obs):
        return self.command

    def plan(self, obs, n: int):
        return self.command.unsqueeze(1).expand(-1, n, -1)


def parallel_env(**kwargs):
    """PettingZoo's naming: the two-agent ParallelEnv (PursuitParallelEnv)."""
    return PursuitParallelEnv(**kwargs)


class PursuitParallelEnv(Rendering, ParallelEnv):
    """Agents "pursuer" and "evader", both acting from outside, in one world (see the module
    docstring)."""

    metadata = {"name": "hjpursuit_pursuit_v0", "render_modes": RENDER_MODES, "render_fps": 5.0}
    possible_agents = ["pursuer", "evader"]

    def __init__(self, sensing=None, world: dict | None = None,
                 evader_features=("rel_pursuer", "time_to_go"),
                 variant: str | None = None, render_mode: str | None = None):  # fmt: skip
        self._features = MarlActorConfig(features=tuple(evader_features))
        self._b = Batch(type(self), 1, _Puppet, sensing, False, world, {}, variant)
        evader_obs = spaces.Box(-np.inf, np.inf, (self._features.obs_dim,), np.float32)
        self._spaces = {
            "pursuer": (self._b.view.observation_space, self._b.view.action_space),
            "evader": (evader_obs, command_box(self._b.view.world.evader)),
        }
        self.agents = []
        self._rng = np.random.default_rng()
        self._init_render(render_mode, RENDER_MODES, {"pursuer": "agent", "evader": "agent"})

    def observation_space(self, agent):
        return self._spaces[agent][0]

    def action_space(self, agent):
        return self._spaces[agent][1]

    def _evader_obs(self) -> np.ndarray:
        return self._features.features_of(self._b.env.evader_obs()).float().numpy()[0]

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        p = self._b.start(int(self._rng.integers(2**31)))
        self.agents = list(self.possible_agents)
        obs = {"pursuer": p[0], "evader": self._evader_obs()}
        self._shown()
        return obs, {a: {} for a in self.agents}

    def step(self, actions: dict):
        env = self._b.env
        env.evader.command.copy_(torch.as_tensor(np.asarray(actions["evader"])).reshape(1, 2))
        p, r, term, trunc, _ = self._b.step(actions["pursuer"], autoreset=False)
        evader = env.config.evader_reward(float(env.distance2[0]), float(term[0]))
        rewards = {"pursuer": float(r[0]), "evader": evader}
        obs = {"pursuer": p[0], "evader": self._evader_obs()}
        terms = {a: bool(term[0]) for a in self.agents}
        truncs = {a: bool(trunc[0]) for a in self.agents}
        infos = {a: {} for a in self.agents}
        if term[0] or trunc[0]:
            self.agents = []
        self._shown()
        return obs, rewards, terms, truncs, infos


__all__ = ["PursuitParallelEnv", "parallel_env"]
