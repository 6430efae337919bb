"""The zero-sum pursuit-evasion game of two unicycles, in the pursuer's body frame.

State x = (px, py, theta): the evader's position in the pursuer frame and the relative heading
theta_e - theta_p. The pursuer (control, minimiser) commands (v_p, w_p); the evader
(disturbance, maximiser) commands (v_e, w_e):
    px' = -v_p + v_e cos(theta) + w_p py,  py' = v_e sin(theta) - w_p px,  theta' = w_e - w_p.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from hjreach.dynamics import ControlAffineGame
from hjreach.grid import Grid
from hjreach.registry import system
from hjreach.sets import Box
from hjreach.shapes import Cylinder, HalfPlane


@system
class RelativeUnicycleGame(ControlAffineGame):
    pursuer_v_min: float = 0.0
    pursuer_v_max: float = 3.0
    pursuer_w_max: float = 2.0
    evader_v_min: float = 0.0
    evader_v_max: float = 2.5
    evader_w_max: float = 2.0
    capture_radius: float = 0.8

    name = "relative_unicycle"
    state_names = ("px", "py", "theta")
    periodic = {2: 2 * math.pi}
    control_mode = "min"
    player_names = ("pursuer", "evader")

    def __post_init__(self):
        for lo, hi in (("pursuer_v_min", "pursuer_v_max"), ("evader_v_min", "evader_v_max")):
            if not getattr(self, lo) <= getattr(self, hi):
                raise ValueError(
                    f"RelativeUnicycleGame: {lo}={getattr(self, lo)} must be <= "
                    f"{hi}={getattr(self, hi)}"
                )
        for f in ("pursuer_w_max", "evader_w_max"):
            if not getattr(self, f) >= 0:
                raise ValueError(f"RelativeUnicycleGame: {f} must be >= 0, got {getattr(self, f)}")
        if not self.capture_radius > 0:
            raise ValueError(
                f"RelativeUnicycleGame: capture_radius must be > 0, got {self.capture_radius}"
            )

    def control_matrix(self, x):
        px, py, _ = x
        return [[-1.0, py], [0.0, -px], [0.0, -1.0]]

    def disturbance_matrix(self, x):
        theta = x[2]
        return [[jnp.cos(theta), 0.0], [jnp.sin(theta), 0.0], [0.0, 1.0]]

    @property
    def control_set(self):
        w = self.pursuer_w_max
        return Box((self.pursuer_v_min, -w), (self.pursuer_v_max, w))

    @property
    def disturbance_set(self):
        w = self.evader_w_max
        return Box((self.evader_v_min, -w), (self.evader_v_max, w))

    def default_target(self):
        return Cylinder(center=(0.0, 0.0), radius=self.capture_radius, dims=(0, 1))

    @staticmethod
    def default_grid(shape=(101, 101, 64), extent=15.0) -> Grid:
        """[-extent, extent]^2 x [-pi, pi): an evader that turns and flees from up to about
        14.8 m stays free for 20 s, so 15 m holds every state the 20 s game can decide."""
        return Grid(
            (-extent, -extent, -math.pi),
            (extent, extent, math.pi),
            shape,
            (False, False, True),
            RelativeUnicycleGame.state_names,
        )


def keep_out_ring(inner: float = 1.8, outer: float = 2.4):
    """A reach-avoid worked example on the relative state alone (no world coordinates): the
    evader may never be between `inner` and `outer` metres straight ahead of the pursuer (the
    half-ring px >= 0), so the pursuer cannot close in head-on through that band and must come
    round it or turn in late. `python -m hjreach solve --avoid` takes the same set as
    "circle(px=0, py=0, r=2.4) & ~circle(px=0, py=0, r=1.8) & halfplane(px=-1, le=0)"."""
    ring = Cylinder((0.0, 0.0), outer, (0, 1)) & ~Cylinder((0.0, 0.0), inner, (0, 1))
    return ring & HalfPlane((-1.0,), 0.0, (0,))
