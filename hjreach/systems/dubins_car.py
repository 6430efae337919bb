"""A Dubins car: constant speed, bounded turn rate, and optionally a bounded wind.

State x = (x, y, theta). The car (control, minimiser) turns at w in [-w_max, w_max]; the
wind (disturbance, maximiser) pushes at up to `disturbance` m/s in any direction:
    x' = v cos(theta) + d_x,  y' = v sin(theta) + d_y,  theta' = w.
The car cannot stop or slow down, so an avoid set is a real constraint on it: a car heading
at an obstacle from too close cannot turn away in time, and the reach-avoid tube says so.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from hjreach.dynamics import ControlAffineGame
from hjreach.grid import Grid
from hjreach.registry import system
from hjreach.sets import Ball, Box
from hjreach.shapes import Cylinder


@system
class DubinsCar(ControlAffineGame):
    speed: float = 1.0
    w_max: float = 1.0
    disturbance: float = 0.0
    target_radius: float = 0.5

    name = "dubins_car"
    state_names = ("x", "y", "theta")
    periodic = {2: 2 * math.pi}
    control_mode = "min"
    player_names = ("car", "wind")

    def __post_init__(self):
        for f in ("speed", "w_max", "disturbance"):
            if not getattr(self, f) >= 0:
                raise ValueError(f"DubinsCar: {f} must be >= 0, got {getattr(self, f)}")
        if not self.target_radius > 0:
            raise ValueError(f"DubinsCar: target_radius must be > 0, got {self.target_radius}")

    def drift(self, x):
        theta = x[2]
        return [self.speed * jnp.cos(theta), self.speed * jnp.sin(theta), 0.0]

    def control_matrix(self, x):
        return [[0.0], [0.0], [1.0]]

    def disturbance_matrix(self, x):
        return [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]

    @property
    def control_set(self):
        return Box((-self.w_max,), (self.w_max,))

    @property
    def disturbance_set(self):
        return Ball((0.0, 0.0), self.disturbance)

    def default_target(self):
        return Cylinder(center=(0.0, 0.0), radius=self.target_radius, dims=(0, 1))

    @staticmethod
    def default_grid(shape=(51, 51, 36), extent=5.0) -> Grid:
        return Grid(
            (-extent, -extent, -math.pi),
            (extent, extent, math.pi),
            shape,
            (False, False, True),
            DubinsCar.state_names,
        )
