"""Observation features and the action scaling shared by teachers and students.

Angles enter networks as (sin, cos) so the wrap at +-pi is no discontinuity; positions are
divided by POS_SCALE so every input is O(1) before any running normalisation. Actions live in
the box [-1, 1]^2 inside the networks and are mapped affinely onto the pursuer's [v, w] bounds.
"""

from __future__ import annotations

import torch
from torch import Tensor

from evaders.unicycle import UnicycleLimits

POS_SCALE = 5.0  # [m] spawns are 2-6 m away
REL_DIM = 4  # px, py, sin, cos
VAR_DIM = 3


def rel_features(rel: Tensor) -> Tensor:
    """(..., 3) relative states -> (..., 4) [px / s, py / s, sin th, cos th]."""
    th = rel[..., 2]
    return torch.stack(
        (rel[..., 0] / POS_SCALE, rel[..., 1] / POS_SCALE, torch.sin(th), torch.cos(th)), -1
    )


def future_features(future: Tensor) -> Tensor:
    """(N, K, 3) privileged future -> (N, 4 K)."""
    return rel_features(future).flatten(1)


def var_features(var: Tensor) -> Tensor:
    """Kalman covariance diagonal (N, 3) -> log-variance, which spans decades as a track ages."""
    return torch.log(var.clamp(min=1e-6))


class ActionScale:
    """Maps network actions a in [-1, 1]^2 to pursuer commands u = centre + half * a."""

    def __init__(self, limits: UnicycleLimits, device="cpu", dtype=torch.float32):
        lo = torch.tensor([limits.v[0], limits.w[0]], device=device, dtype=dtype)
        hi = torch.tensor([limits.v[1], limits.w[1]], device=device, dtype=dtype)
        self.centre = (hi + lo) / 2
        self.half = (hi - lo) / 2

    def to_command(self, a: Tensor) -> Tensor:
        return self.centre + self.half * a.clamp(-1.0, 1.0)

    def to_action(self, u: Tensor) -> Tensor:
        return ((u - self.centre) / self.half).clamp(-1.0, 1.0)
