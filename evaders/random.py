"""The random motion-primitive evader (SPEC "random").

Each episode draws, per environment, how long a primitive is held (duration_s, quantised to
whole steps); every time that runs out a new (v, w) primitive is drawn uniformly. The release's
primitive set is the default, the paper's stays reachable with primitives="paper"; the
release's single hold for all environments and episodes with hold="shared".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from core.checks import ConfigError, check_bool, check_choice, check_interval
from evaders.base import Evader, EvaderObs, SamplePool, WorldSpec


@dataclass(frozen=True)
class RandomEvaderConfig:
    duration_s: tuple[float, float] = (1.0, 3.0)
    primitives: str = "release"  # "release": v in {0, v/3, v/2, v, v, v, v}; "paper": 5 x 5 grid
    hold: str = "episode"  # "episode": drawn per env and episode; "shared": once for all (release)
    steer: bool = True  # turn away from obstacles ahead (evaders.steer; no-op in the open field)

    def __post_init__(self) -> None:
        d = check_interval("RandomEvaderConfig", "duration_s", self.duration_s, 1e-6, 1e6)
        object.__setattr__(self, "duration_s", d)
        check_choice("RandomEvaderConfig", "primitives", self.primitives, ("release", "paper"))
        check_choice("RandomEvaderConfig", "hold", self.hold, ("episode", "shared"))
        check_bool("RandomEvaderConfig", "steer", self.steer)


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


class RandomEvader(Evader):
    """Stored compactly, because a training batch resets some environments every step.

    Per environment: 1 / hold (in steps) and a (segment, env) table of the episode's primitives,
    plus its own clock. The next `plan_steps` commands live in a small ring (the window) that
    acting reads and refills one column per step, so the plan is one contiguous read and a
    reset writes a few dozen numbers per environment instead of a whole episode of commands.
    """

    reactive = False

    def __init__(self, **params):
        self.config = RandomEvaderConfig(**params)
        self.steer = self.config.steer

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
        n, kw = spec.num_envs, dict(device=spec.device, dtype=spec.dtype)
        self.speeds = torch.tensor(speeds, **kw)
        self.turns = torch.tensor(turns, **kw)
        self.width = max(spec.plan_steps, 1)
        self.n_segments = (spec.episode_steps + spec.drawn_plan_steps + 1) // self.min_steps + 2
        self.inv_hold = torch.ones(n, **kw)
        self.v_table = torch.zeros(self.n_segments, n, **kw)
        self.w_table = torch.zeros(self.n_segments, n, **kw)
        self.age = torch.zeros(n, dtype=torch.long, device=spec.device)  # steps since reset
        self.window = torch.zeros(self.width, 2, n, **kw)  # ([t, t + width), [v, w], env)
        self.tick = 0  # window column of the current step is tick % width
        self.shared_hold = None
        if self.config.hold == "shared":
            draw = torch.randint(self.min_steps, self.max_steps + 1, (1,), device=spec.device,
                                 generator=self.generator)  # fmt: skip
            self.shared_hold = int(draw)
        self._pool = SamplePool(self._sample, max(64, n // 8))
        self._steps = torch.arange(self.width, device=spec.device, dtype=spec.dtype)

    def _sample(self, k: int):
        dev, g, s = self.spec.device, self.generator, self.n_segments
        if self.shared_hold is None:
            hold = torch.randint(self.min_steps, self.max_steps + 1, (k,), device=dev, generator=g)
        else:
            hold = torch.full((k,), self.shared_hold, device=dev)
        iv = torch.randint(0, self.speeds.numel(), (s, k), device=dev, generator=g)
        iw = torch.randint(0, self.turns.numel(), (s, k), device=dev, generator=g)
        return 1.0 / hold.to(self.spec.dtype), self.speeds[iv], self.turns[iw]

    def _segment(self, step: Tensor, inv_hold: Tensor) -> Tensor:
        # (step + 0.5) / hold never lands on an integer, so floor() is safe from rounding
        seg = (step + 0.5).mul_(inv_hold).floor_().long()
        return seg.clamp_(max=self.n_segments - 1)

    def reset(self, ids: Tensor | None = None) -> None:
        idx = self._ids(ids)
        k = idx.numel()
        if not k:
            return
        inv_hold, v, w = (t.contiguous() for t in self._pool.draw(k))
        self.inv_hold.index_copy_(0, idx, inv_hold)
        self.v_table.index_copy_(1, idx, v)
        self.w_table.index_copy_(1, idx, w)
        self.age.index_fill_(0, idx, 0)
        seg = self._segment(self._steps.unsqueeze(1).expand(-1, k), inv_hold)  # (width, k)
        first = torch.stack((v.gather(0, seg), w.gather(0, seg)), 1)  # (width, 2, k)
        cut = self.width - self.tick % self.width  # window[(tick + j) % width] = first[j]
        self.window[-cut:].index_copy_(2, idx, first[:cut].contiguous())
        if cut < self.width:
            self.window[:-cut].index_copy_(2, idx, first[cut:].contiguous())

    def act(self, obs: EvaderObs) -> Tensor:
        col = self.window[self.tick % self.width]
        now = col.clone()
        seg = self._segment((self.age + self.width).to(self.inv_hold.dtype), self.inv_hold)
        seg = seg.unsqueeze(0)
        torch.gather(self.v_table, 0, seg, out=col[0:1])  # the command due width steps ahead
        torch.gather(self.w_table, 0, seg, out=col[1:2])
        self.age.add_(1)
        self.tick += 1
        return self._steered(obs, now.T)

    def plan(self, obs: EvaderObs, n: int) -> Tensor:
        if n > self.width:
            raise ValueError(
                f"plan of {n} steps asked, but bound for plan_steps = {self.spec.plan_steps}"
            )
        cols = torch.arange(self.tick, self.tick + n, device=self.window.device) % self.width
        return self._steered_plan(obs, self.window.index_select(0, cols).permute(2, 0, 1))
