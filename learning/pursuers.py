"""Pursuers that need no training, behind a registry that mirrors the evaders' one.

    from learning import pursuers
    p = pursuers.make("pure-pursuit")            # perfect state
    p = pursuers.make("pure-pursuit", source="estimate")   # = "pure-pursuit-kf"

A pursuer is bound to a world config, may be reset for a subset of environments and maps the
world's Observation to commands (N, 2) = [v, w].
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import torch
from torch import Tensor

from evaders.checks import check_choice, check_int, check_number
from evaders.registry import Registry

PURSUERS = Registry("pursuer")


class Pursuer(ABC):
    #: "truth" acts on the true relative state, "estimate" on the Kalman filter's mean
    source: str = "truth"

    @property
    def needs_sensing(self) -> bool:
        return self.source == "estimate"

    def bind(self, config) -> None:
        """config: the world's WorldConfig (dt, bounds, horizon)."""
        self.world = config

    def reset(self, ids: Tensor | None = None) -> None:  # noqa: B027 - stateless by default
        """Forget per-environment memory for `ids`; scripted pursuers keep none."""

    def state(self, obs) -> Tensor:
        if self.source == "estimate":
            if obs.estimate is None:
                raise ValueError(
                    f"{type(self).__name__} acts on the Kalman estimate but the world has no "
                    "sensing; build it with sensing=SensingConfig()"
                )
            return obs.estimate
        return obs.rel

    @abstractmethod
    def act(self, obs) -> Tensor: ...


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


class GamePursuer(Pursuer):
    """The HJI-optimal pursuer, argmin_up max_ue grad V . f, of the same cached value tube as
    the game evader (evaders.game), with time-to-go T - t. Off the grid it falls back to pure
    pursuit. On the estimate it plays the game as if the Kalman mean were the truth."""

    def __init__(self, source: str = "truth", progress: bool = True, **solve_params):
        from evaders.game import GameSolveConfig

        self.source = check_choice("GamePursuer", "source", source, ("truth", "estimate"))
        self.solve_config = GameSolveConfig(**solve_params)
        self.progress = progress
        self._fallback = PurePursuit(source)

    def bind(self, config) -> None:
        from evaders.game import game_policy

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
        from evaders.game import in_grid

        rel = self.state(obs)
        u = self.hj.pursuer(rel, obs.time_to_go.clamp(min=0.0)).to(rel.dtype)
        inside = in_grid(rel, self.solve_config.extent).unsqueeze(-1)
        return torch.where(inside, u, self._fallback.act(obs))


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


def _direct_ppo(**params):
    from learning.direct_ppo import DirectPPOPursuer

    return DirectPPOPursuer.load(**params)


def register(name: str, factory, *, overwrite: bool = False) -> None:
    PURSUERS.register(name, factory, overwrite=overwrite)


def make(name: str, **params: Any) -> Pursuer:
    return PURSUERS.make(name, **params)


def names() -> list[str]:
    return PURSUERS.names()


register("pure-pursuit", PurePursuit)
register("pure-pursuit-kf", lambda **kw: PurePursuit(source="estimate", **kw))
register("game", GamePursuer)
register("game-kf", lambda **kw: GamePursuer(source="estimate", **kw))
register("random-action", RandomAction)
register("direct-ppo", _direct_ppo)  # params: checkpoint=<learning.direct_ppo checkpoint.pt>
