"""Observation features (the networks' inputs) and the action scaling of the learned agents.

Angles enter networks as (sin, cos) so the wrap at +-pi is no discontinuity; positions are
divided by POS_SCALE so every input is O(1) before any running normalisation. Actions live in
the box [-1, 1]^2 inside the networks and are mapped affinely onto the pursuer's [v, w] bounds.
"""

from __future__ import annotations

import torch
from torch import Tensor

from core.unicycle import UnicycleLimits

POS_SCALE = 5.0  # [m] spawns are 2-6 m away
REL_DIM = 4  # px, py, sin, cos
VAR_DIM = 3


#: the angle a network reads: the relative heading theta_e - theta_p (the game's state), or
#: the bearing atan2(py, px) of the evader, as the authors' release feeds its policies
ANGLES = ("heading", "bearing")


def rel_features(rel: Tensor, angle: str = "heading") -> Tensor:
    """(..., 3) relative states -> (..., 4) [px / s, py / s, sin a, cos a], a the angle."""
    px, py = rel[..., 0], rel[..., 1]
    if angle == "bearing":  # sin, cos of atan2(py, px) without the atan2
        r = torch.hypot(px, py).clamp(min=1e-9)
        s, c = py / r, px / r
    else:
        s, c = torch.sin(rel[..., 2]), torch.cos(rel[..., 2])
    return torch.stack((px / POS_SCALE, py / POS_SCALE, s, c), -1)


def future_features(future: Tensor, angle: str = "heading") -> Tensor:
    """(N, K, 3) privileged future -> (N, 4 K)."""
    return rel_features(future, angle).flatten(1)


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


def student_obs(mode: str, obs, angle: str = "heading") -> Tensor:
    """The student's per-step input: true relative state ("full"), or the Kalman mean, its
    log-variance and the detection flag ("partial")."""
    if mode == "full":
        return rel_features(obs.rel, angle).float()
    return torch.cat(
        (
            rel_features(obs.estimate, angle),
            var_features(obs.var),
            obs.detected.to(obs.estimate.dtype).unsqueeze(-1),
        ),
        -1,
    ).float()


class TeacherObs:
    """The actor and critic inputs of a teacher architecture from the world's Observation."""

    def __init__(self, arch: str, horizon_s: float, angle: str = "heading"):
        self.arch, self.horizon_s, self.angle = arch, horizon_s, angle

    def actor(self, obs, prev_action: Tensor | None = None) -> Tensor:
        rel = rel_features(obs.rel, self.angle)
        if self.arch == "lookahead":
            return torch.cat((rel, future_features(obs.future, self.angle)), -1)
        if self.arch == "lookback":
            return torch.cat((rel, prev_action), -1)
        return rel

    def critic(self, obs, prev_action: Tensor | None = None) -> Tensor:
        ttg = (obs.time_to_go / self.horizon_s).unsqueeze(-1).to(obs.rel.dtype)
        a = self.angle
        return torch.cat((rel_features(obs.rel, a), future_features(obs.future, a), ttg), -1)


class PartialObs:
    """Direct PPO's actor and critic inputs: the partial observation and the previous action
    (a recurrent actor gets nothing more: the previous action is part of its input)."""

    def __init__(self, arch: str, angle: str = "heading"):
        self.arch, self.angle = arch, angle

    def actor(self, obs, prev_action: Tensor) -> Tensor:
        x = student_obs("partial", obs, self.angle)
        return torch.cat((x, prev_action.to(obs.estimate.dtype)), -1)

    def critic(self, obs, prev_action: Tensor) -> Tensor:
        return self.actor(obs, prev_action)
