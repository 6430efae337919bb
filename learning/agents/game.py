"""The HJI game pursuer: argmin_up max_ue grad V . f of the value tube the game evader reads."""

from __future__ import annotations

import torch
from torch import Tensor

from evaders.checks import check_choice
from evaders.value_tube import GameSolveConfig, game_policy, in_grid
from learning.agents.base import Pursuer
from learning.agents.scripted import PurePursuit


class GamePursuer(Pursuer):
    """The HJI-optimal pursuer, argmin_up max_ue grad V . f, of the same cached value tube as
    the game evader (evaders.value_tube), with time-to-go T - t. Off the grid it falls back to pure
    pursuit. On the estimate it plays the game as if the Kalman mean were the truth."""

    def __init__(self, source: str = "truth", progress: bool = True, **solve_params):
        self.source = check_choice("GamePursuer", "source", source, ("truth", "estimate"))
        self.solve_config = GameSolveConfig(**solve_params)
        self.progress = progress
        self._fallback = PurePursuit(source)

    def bind(self, config) -> None:
        super().bind(config)
        self._fallback.bind(config)
        self.hj, self.key = game_policy(
            config.pursuer,
            config.evader,
            config.capture_radius,
            config.horizon_s,
            self.solve_config,
            self.progress,
        )

    def act(self, obs) -> Tensor:
        rel = self.state(obs)
        u = self.hj.pursuer(rel, obs.time_to_go.clamp(min=0.0)).to(rel.dtype)
        inside = in_grid(rel, self.solve_config.extent).unsqueeze(-1)
        return torch.where(inside, u, self._fallback.act(obs))
