"""Pursuit among fixed obstacles: a unicycle pursuer against a holonomic evader, 5-D.

Obstacles are fixed in the world, so a game played around them leaves the pursuer's frame
(RelativeUnicycleGame): the state is both agents in the world's frame,
x = (px, py, theta, ex, ey). The pursuer (control, minimiser) commands its speed v in
[v_min, v_max] and turn rate w in [-w_max, w_max]; the evader (disturbance, maximiser) moves at
up to `evader_speed` in any direction (holonomic: an upper bound on what a unicycle evader of
that speed can do):
    px' = v cos(theta),  py' = v sin(theta),  theta' = w,  ex' = d_x,  ey' = d_y.
The target is capture, |(px, py) - (ex, ey)| <= capture_radius (`Proximity`). Obstacles enter
as sets (`hjreach.reach_avoid`): the pursuer's (over px, py) as the avoid set, the evader's
(over ex, ey) as part of the target (an evader that drives into one has lost: the usual way a
state constraint of the maximiser enters a reach-avoid game). In this frame both agents'
obstacles lie along the grid's axes, exact at any resolution.

What this frame costs (measured, tests/test_layout_game.py): the capture race, a closing speed
of 0.5 m/s between speeds of 3 and 2.5, is played across the axes of both agents, and the
value has a kink in theta (facing the evader or not) whose numerical dissipation slows the
capture front on a 2-core-sized heading axis: on 0.4 m cells and 16 headings an evader 1.2 m
ahead is caught in 2.1-2.2 s where the exact race takes 0.8 s. The time to capture is an over-
estimate, not an under-estimate. The frame that resolves the race (the evader in the pursuer's
body frame, where the open-field game is its 2-D reduction) puts the evader's obstacles at
a rotation by theta, which 16 headings resolve to 2.4 m at 6 m: its walls leak, and the
game's policies there were worse than pure pursuit (the note of 2026-12-17).
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from hjreach.dynamics import ControlAffineGame
from hjreach.grid import Grid
from hjreach.registry import system
from hjreach.sets import Ball, Box
from hjreach.shapes import Proximity


@system
class PlanarPursuitGame(ControlAffineGame):
    pursuer_v_min: float = 0.0
    pursuer_v_max: float = 3.0
    pursuer_w_max: float = 2.0
    evader_speed: float = 2.5
    capture_radius: float = 0.8

    name = "planar_pursuit"
    state_names = ("px", "py", "theta", "ex", "ey")
    periodic = {2: 2 * math.pi}
    control_mode = "min"
    player_names = ("pursuer", "evader")

    def __post_init__(self):
        c = "PlanarPursuitGame"
        if not 0 <= self.pursuer_v_min <= self.pursuer_v_max:
            raise ValueError(f"{c}: needs 0 <= pursuer_v_min <= pursuer_v_max")
        for f in ("pursuer_w_max", "evader_speed"):
            if not getattr(self, f) >= 0:
                raise ValueError(f"{c}: {f} must be >= 0, got {getattr(self, f)}")
        if not self.capture_radius > 0:
            raise ValueError(f"{c}: capture_radius must be > 0, got {self.capture_radius}")

    def control_matrix(self, x):
        c, s = jnp.cos(x[2]), jnp.sin(x[2])
        return [[c, 0.0], [s, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]]

    def disturbance_matrix(self, x):
        return [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]

    @property
    def control_set(self):
        lo, hi = (self.pursuer_v_min, -self.pursuer_w_max), (self.pursuer_v_max, self.pursuer_w_max)
        return Box(lo, hi)

    @property
    def disturbance_set(self):
        return Ball((0.0, 0.0), self.evader_speed)

    def default_target(self):
        return Proximity((0, 1), (3, 4), self.capture_radius)

    @staticmethod
    def default_grid(shape=(25, 25, 16, 25, 25), lo=(-6.0, -6.0), hi=(6.0, 6.0)) -> Grid:
        """Both agents' positions in the box lo..hi, headings in [-pi, pi). Where the box's
        edges are walls (a room) its boundary condition is never read; elsewhere an agent
        past an edge is treated as not caught (extrapolation away from zero)."""
        return Grid(
            (lo[0], lo[1], -math.pi, lo[0], lo[1]),
            (hi[0], hi[1], math.pi, hi[0], hi[1]),
            shape,
            (False, False, True, False, False),
            PlanarPursuitGame.state_names,
        )
