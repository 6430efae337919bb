"""An evader that knows the pursuer's camera field of view and keeps out of it.

Seen from the pursuer, the evader sits at bearing beta. Inside the cone (|beta| < fov/2 +
margin) it runs at `inside_angle` off the radial direction, towards the nearer cone edge, which
moves its bearing out of the cone fastest; outside it flees mostly radially, with a sideways bias
that shrinks to zero directly behind the pursuer so a turning pursuer does not sweep it back in.
People escaping the real robot did exactly this (paper, hardware experiments).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from core.checks import check_number
from core.unicycle import wrap_angle
from evaders.base import EvaderObs, ReactiveEvader


@dataclass(frozen=True)
class FovEvaderConfig:
    fov: float = 1.54  # the pursuer's full horizontal field of view [rad]
    margin: float = 0.2  # extra angle kept clear of the cone edge [rad]
    inside_angle: float = 1.2  # heading off radial while inside the cone [rad]
    outside_angle: float = 0.6  # sideways bias at the cone edge, fading to 0 behind [rad]

    def __post_init__(self) -> None:
        c = "FovEvaderConfig"
        check_number(c, "fov", self.fov, 0.0, 2 * math.pi, lo_open=True)
        check_number(c, "margin", self.margin, 0.0, math.pi)
        check_number(c, "inside_angle", self.inside_angle, 0.0, math.pi)
        check_number(c, "outside_angle", self.outside_angle, 0.0, math.pi)


class FovEvader(ReactiveEvader):
    def __init__(self, **params):
        self.config = FovEvaderConfig(**params)

    def policy(self, obs: EvaderObs) -> Tensor:
        cfg = self.config
        rel = obs.rel_evader  # the evader in the pursuer's frame
        beta = torch.atan2(rel[:, 1], rel[:, 0])
        side = torch.where(beta >= 0, 1.0, -1.0).to(rel.dtype)
        edge = min(0.5 * cfg.fov + cfg.margin, math.pi)
        inside = beta.abs() < edge
        fade = ((math.pi - beta.abs()) / max(math.pi - edge, 1e-6)).clamp(0.0, 1.0)
        offset = torch.where(inside, cfg.inside_angle, cfg.outside_angle * fade)
        desired = beta + side * offset  # heading in the pursuer's frame
        err = wrap_angle(desired - rel[:, 2])
        lim = self.spec.limits
        w = (err / obs.dt).clamp(lim.w[0], lim.w[1])
        return torch.stack((torch.full_like(w, lim.v_max), w), -1)
