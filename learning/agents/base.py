"""The pursuer interface: bound to a world config, reset for a subset of environments, and
mapping the world's Observation to commands (N, 2) = [v, w]."""

from __future__ import annotations

from abc import ABC, abstractmethod

from torch import Tensor


class Pursuer(ABC):
    #: "truth" acts on the true relative state, "estimate" on the Kalman filter's mean
    source: str = "truth"
    #: the camera and filter (learning.world.sensing.SensingConfig) this pursuer was trained
    #: with, which evaluation then runs it with; None: whatever the evaluation's world has
    sensing = None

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
