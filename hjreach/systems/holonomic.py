"""Simple-motion pursuit on the plane: the worked example with an exact solution.

State x: the evader's position relative to the pursuer. The pursuer moves at speed <= b, the
evader at <= a (discs), so x' = d - u. For a < b the capture tube of radius r is exactly
V(x, tau) = |x| - r - (b - a) tau, which the tests use as an oracle.
"""

from __future__ import annotations

from hjreach.dynamics import ControlAffineGame
from hjreach.grid import Grid
from hjreach.registry import system
from hjreach.sets import Ball
from hjreach.shapes import Cylinder


@system
class HolonomicGame(ControlAffineGame):
    pursuer_speed: float = 1.0
    evader_speed: float = 0.5
    capture_radius: float = 0.5

    name = "holonomic"
    state_names = ("x", "y")
    periodic = {}
    control_mode = "min"
    player_names = ("pursuer", "evader")

    def __post_init__(self):
        for f in ("pursuer_speed", "evader_speed", "capture_radius"):
            if not getattr(self, f) >= 0:
                raise ValueError(f"HolonomicGame: {f} must be >= 0, got {getattr(self, f)}")

    def control_matrix(self, x):
        return [[-1.0, 0.0], [0.0, -1.0]]

    def disturbance_matrix(self, x):
        return [[1.0, 0.0], [0.0, 1.0]]

    @property
    def control_set(self):
        return Ball((0.0, 0.0), self.pursuer_speed)

    @property
    def disturbance_set(self):
        return Ball((0.0, 0.0), self.evader_speed)

    def default_target(self):
        return Cylinder(center=(0.0, 0.0), radius=self.capture_radius, dims=(0, 1))

    def exact_value(self, states, time_to_go):
        import numpy as np

        dist = np.linalg.norm(np.asarray(states)[..., :2], axis=-1)
        return dist - self.capture_radius - (self.pursuer_speed - self.evader_speed) * time_to_go

    @staticmethod
    def default_grid(shape=(51, 51), extent=2.0) -> Grid:
        return Grid((-extent, -extent), (extent, extent), shape, (False, False), ("x", "y"))
