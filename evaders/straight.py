"""Flees straight ahead at full speed: it spawns facing away from the pursuer and never turns."""

from __future__ import annotations

import torch
from torch import Tensor

from evaders.base import Evader, EvaderObs, WorldSpec


class StraightEvader(Evader):
    reactive = False

    def __init__(self, speed: float | None = None):
        self.speed = speed  # None: the evader's top speed

    def bind(self, spec: WorldSpec) -> None:
        super().bind(spec)
        v = spec.limits.v_max if self.speed is None else self.speed
        lo, hi = spec.limits.v
        if not lo <= v <= hi:
            raise ValueError(
                f"StraightEvader.speed = {v:g} is outside the allowed range [{lo:g}, {hi:g}]"
            )
        self.command = torch.tensor([v, 0.0], device=spec.device, dtype=spec.dtype)

    def reset(self, ids: Tensor | None = None) -> None:
        pass

    def act(self, obs: EvaderObs) -> Tensor:
        return self.command.expand(obs.step.shape[0], 2)

    def plan(self, obs: EvaderObs, n: int) -> Tensor:
        return self.command.expand(obs.step.shape[0], n, 2)
