"""Pursuers that need no training: pure pursuit on the true or estimated state, and uniform
random commands (the reference that PPO on partial observations is compared with)."""

from __future__ import annotations

import torch
from torch import Tensor

from core.checks import check_choice, check_int, check_number
from learning.agents.base import Pursuer


class PurePursuit(Pursuer):
    """Full speed, turning toward the evader's current (true or estimated) position.

    The turn rate aims to face the target by the end of the step (gain 1/dt, clipped). On the
    estimate it keeps turning toward the estimate when the evader is out of view: the filter's
    prediction moves the estimate as the pursuer turns, so it sweeps back toward the last fix.
    """

    def __init__(self, source: str = "truth", gain: float | None = None):
        self.source = check_choice("PurePursuit", "source", source, ("truth", "estimate"))
        if gain is not None:
            check_number("PurePursuit", "gain", gain, 0.0, 1e6, lo_open=True)
        self.gain = gain

    def act(self, obs) -> Tensor:
        rel = self.state(obs)
        lim = self.world.pursuer
        gain = 1.0 / self.world.dt if self.gain is None else self.gain
        w = torch.atan2(rel[:, 1], rel[:, 0]).mul_(gain).clamp_(lim.w[0], lim.w[1])
        return torch.stack((torch.full_like(w, lim.v_max), w), -1)


class RandomAction(Pursuer):
    """Uniform random commands within the pursuer's [v, w] bounds, independent every step and
    environment; seeded, and reseeded on bind, so every evaluation run draws the same
    sequence (the reference that PPO on partial observations is compared with, SPEC C7)."""

    def __init__(self, seed: int = 0):
        check_int("RandomAction", "seed", seed, 0)
        self.seed = seed

    def bind(self, config) -> None:
        super().bind(config)
        lim = config.pursuer
        kw = dict(device=config.device, dtype=torch.float64)
        self.lo = torch.tensor([lim.v[0], lim.w[0]], **kw)
        self.span = torch.tensor([lim.v[1], lim.w[1]], **kw) - self.lo
        self.generator = torch.Generator(device=config.device).manual_seed(self.seed)

    def act(self, obs) -> Tensor:
        n = obs.rel.shape[0]
        r = torch.rand(n, 2, generator=self.generator, device=self.lo.device, dtype=self.lo.dtype)
        return (self.lo + self.span * r).to(obs.rel.dtype)
