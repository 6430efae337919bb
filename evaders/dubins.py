"""The Dubins-path evader (SPEC "dubins", paper appendix).

Per environment and episode: go straight at full speed for tau_fwd ~ U[2, 4] s, then turn at
full speed and full turn rate for tau_turn ~ U[0.6, 1.4] s, and repeat. The first turn's side is
uniform; each later turn goes the opposite way with probability 0.7. The switch times are
quantised to the step a command starts in, since commands are held for a whole step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from core.checks import ConfigError, check_bool, check_interval, check_number
from evaders.base import PlannedEvader


@dataclass(frozen=True)
class DubinsEvaderConfig:
    forward_s: tuple[float, float] = (2.0, 4.0)
    turn_s: tuple[float, float] = (0.6, 1.4)
    p_opposite: float = 0.7
    steer: bool = True  # turn away from obstacles ahead (evaders.steer; no-op in the open field)

    def __post_init__(self) -> None:
        c = "DubinsEvaderConfig"
        object.__setattr__(
            self, "forward_s", check_interval(c, "forward_s", self.forward_s, 0, 1e6)
        )
        object.__setattr__(self, "turn_s", check_interval(c, "turn_s", self.turn_s, 0, 1e6))
        check_number(c, "p_opposite", self.p_opposite, 0.0, 1.0)
        check_bool(c, "steer", self.steer)
        if self.forward_s[0] + self.turn_s[0] <= 0:
            raise ConfigError(
                f"{c}.forward_s[0] + turn_s[0] = 0: the shortest straight-and-turn cycle must last "
                "longer than 0 s"
            )


class DubinsEvader(PlannedEvader):
    def __init__(self, **params):
        self.config = DubinsEvaderConfig(**params)
        self.steer = self.config.steer

    def sample_plan(self, k: int, length: int) -> Tensor:
        cfg, spec, g = self.config, self.spec, self.generator
        kw = dict(device=spec.device, dtype=torch.float64)
        u = torch.rand(k, 2, generator=g, **kw)
        fwd = cfg.forward_s[0] + (cfg.forward_s[1] - cfg.forward_s[0]) * u[:, :1]
        turn = cfg.turn_s[0] + (cfg.turn_s[1] - cfg.turn_s[0]) * u[:, 1:]
        period = fwd + turn
        t = torch.arange(length, **kw).unsqueeze(0) * spec.dt  # start time of each step
        cycle = torch.floor(t / period + 1e-9)
        turning = (t - cycle * period) >= fwd - 1e-9
        shortest_period = cfg.forward_s[0] + cfg.turn_s[0]
        n_cycles = math.ceil(length * spec.dt / shortest_period) + 1
        first = torch.where(torch.rand(k, 1, generator=g, **kw) < 0.5, -1.0, 1.0)
        flip = torch.rand(k, n_cycles - 1, generator=g, **kw) < cfg.p_opposite
        signs = torch.cat((first, torch.where(flip, -1.0, 1.0)), 1).cumprod(1)
        side = signs.gather(1, cycle.long().clamp(max=n_cycles - 1))
        w_turn = torch.where(side > 0, spec.limits.w[1], spec.limits.w[0])
        w = torch.where(turning, w_turn, 0.0)
        v = torch.full_like(w, spec.limits.v_max)
        return torch.stack((v, w), -1).to(spec.dtype)
