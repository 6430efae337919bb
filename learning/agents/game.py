"""The HJI game pursuer: argmin_up max_ue grad V . f of the value tube the game evader reads."""

from __future__ import annotations

import torch
from torch import Tensor

from core.checks import check_choice
from core.unicycle import to_global
from core.value_tube import GameSolveConfig, game_layout, game_policy, in_grid, in_layout_grid
from learning.agents.base import Pursuer
from learning.agents.scripted import PurePursuit


class GamePursuer(Pursuer):
    """The HJI-optimal pursuer, argmin_up max_ue grad V . f, of the same cached value tube as
    the game evader (core.value_tube), with time-to-go T - t. Off the grid it falls back to pure
    pursuit. On the estimate it plays the game as if the Kalman mean were the truth. In a world
    whose pursuer lags (lag_tau > 0) it plays the 5-D lagged game, knowing its own velocity.
    Among obstacles it plays the 5-D game around them (core.value_tube.game_layout: named
    layouts with a solved game only; elsewhere binding fails and says so), from its own pose
    and the evader's position in the episode frame."""

    def __init__(self, source: str = "truth", progress: bool = True, model: str = "auto",
                 **solve_params):  # fmt: skip
        """model: "auto" plays the lagged game where the world lags; "ideal" the 3-D game
        always (a pursuer that ignores its own lag)."""
        self.source = check_choice("GamePursuer", "source", source, ("truth", "estimate"))
        self.model = check_choice("GamePursuer", "model", model, ("auto", "ideal"))
        self.solve_config = GameSolveConfig(**solve_params)
        self.progress = progress
        self._fallback = PurePursuit(source)

    def bind(self, config) -> None:
        super().bind(config)
        self._fallback.bind(config)
        lag = config.lag_tau if self.model == "auto" else 0.0
        self.lagged = lag > 0
        self.layout = game_layout(getattr(config, "obstacles", None), "GamePursuer")
        self.hj, self.key = game_policy(
            config.pursuer,
            config.evader,
            config.capture_radius,
            config.horizon_s,
            self.solve_config,
            self.progress,
            lag,
            self.layout,
        )
        self.extent = self.solve_config.extent_for(lag)

    def act(self, obs) -> Tensor:
        rel = self.state(obs)
        if self.layout is not None:
            pose = obs.pose.to(rel.dtype)
            x = torch.cat((pose, to_global(pose, rel)[:, :2]), -1)
            u = self.hj.pursuer(x, obs.time_to_go.clamp(min=0.0)).to(rel.dtype)
            inside = in_layout_grid(x, self.layout).unsqueeze(-1)
            return torch.where(inside, u, self._fallback.act(obs))
        x = rel
        if self.lagged:  # the lagged game's state: with the pursuer's own current velocity
            x = torch.cat((rel, obs.velocity.to(rel.dtype)), -1)
        u = self.hj.pursuer(x, obs.time_to_go.clamp(min=0.0)).to(rel.dtype)
        inside = in_grid(rel, self.extent).unsqueeze(-1)
        return torch.where(inside, u, self._fallback.act(obs))
