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

from evaders.checks import check_choice, check_number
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


def register(name: str, factory, *, overwrite: bool = False) -> None:
    PURSUERS.register(name, factory, overwrite=overwrite)


def make(name: str, **params: Any) -> Pursuer:
    return PURSUERS.make(name, **params)


def names() -> list[str]:
    return PURSUERS.names()


register("pure-pursuit", PurePursuit)
register("pure-pursuit-kf", lambda **kw: PurePursuit(source="estimate", **kw))
