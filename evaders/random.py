"""The random motion-primitive evader (SPEC "random").

Each episode draws, per environment, how long a primitive is held (duration_s, quantised to
whole steps); every time that runs out a new (v, w) primitive is drawn uniformly. The release's
primitive set is the default, the paper's stays reachable with primitives="paper".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from evaders.base import PlannedEvader, WorldSpec
from evaders.checks import ConfigError, check_choice, check_interval


@dataclass(frozen=True)
class RandomEvaderConfig:
    duration_s: tuple[float, float] = (1.0, 3.0)
    primitives: str = "release"  # "release": v in {0, v/3, v/2, v, v, v, v}; "paper": 5 x 5 grid

    def __post_init__(self) -> None:
        d = check_interval("RandomEvaderConfig", "duration_s", self.duration_s, 1e-6, 1e6)
        object.__setattr__(self, "duration_s", d)
        check_choice("RandomEvaderConfig", "primitives", self.primitives, ("release", "paper"))


def primitive_sets(kind: str, v: tuple[float, float], w: tuple[float, float]):
    """The speed and turn-rate values a primitive is drawn from (repeats weight the draw)."""
    v_lo, v_hi = v
    w_lo, w_hi = w
    turns = [w_lo, 0.5 * w_lo, 0.0, 0.5 * w_hi, w_hi]
    if kind == "release":
        speeds = [0.0, v_hi / 3, v_hi / 2, v_hi, v_hi, v_hi, v_hi]
    else:
        speeds = [v_lo, 0.5 * v_lo, 0.0, 0.5 * v_hi, v_hi]
    return speeds, turns


class RandomEvader(PlannedEvader):
    reactive = False

    def __init__(self, **params):
        self.config = RandomEvaderConfig(**params)

    def bind(self, spec: WorldSpec) -> None:
        super().bind(spec)
        lo, hi = self.config.duration_s
        self.min_steps = max(1, math.ceil(lo / spec.dt - 1e-9))
        self.max_steps = math.floor(hi / spec.dt + 1e-9)
        if self.max_steps < self.min_steps:
            raise ConfigError(
                f"RandomEvaderConfig.duration_s = {self.config.duration_s} holds no whole step "
                f"of dt = {spec.dt:g}"
            )
        speeds, turns = primitive_sets(self.config.primitives, spec.limits.v, spec.limits.w)
        kw = dict(device=spec.device, dtype=spec.dtype)
        self.speeds = torch.tensor(speeds, **kw)
        self.turns = torch.tensor(turns, **kw)

    def sample_plan(self, k: int, length: int) -> Tensor:
        dev, g, dtype = self.spec.device, self.generator, self.spec.dtype
        hold = torch.randint(self.min_steps, self.max_steps + 1, (k, 1), device=dev, generator=g)
        # float floor-division: integer division is several times slower on a CPU; the 0.5
        # keeps j / hold clear of rounding at exact multiples
        step = torch.arange(length, device=dev, dtype=dtype).add_(0.5).unsqueeze(0)
        segment = (step / hold.to(dtype)).floor_().long()  # (k, length)
        n_seg = -(-length // self.min_steps)
        iv = torch.randint(0, self.speeds.numel(), (k, n_seg), device=dev, generator=g)
        iw = torch.randint(0, self.turns.numel(), (k, n_seg), device=dev, generator=g)
        v = self.speeds[iv].gather(1, segment)
        w = self.turns[iw].gather(1, segment)
        return torch.stack((v, w), -1)
