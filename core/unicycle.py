"""Unicycle kinematics shared by the world and by evaders that roll their own plans out.

States are [x, y, theta] in the last dimension; controls are [v, w]. Every function is batched
over leading dimensions and works on any device/dtype.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from core.checks import check_interval

PI = math.pi
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class UnicycleLimits:
    """Control bounds of one unicycle: forward speed v [m/s] and turn rate w [rad/s]."""

    v: tuple[float, float] = (0.0, 2.5)
    w: tuple[float, float] = (-2.0, 2.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "v", check_interval("UnicycleLimits", "v", self.v, 0.0, 100.0))
        object.__setattr__(self, "w", check_interval("UnicycleLimits", "w", self.w, -100.0, 100.0))

    @property
    def v_max(self) -> float:
        return self.v[1]

    @property
    def w_max(self) -> float:
        return max(abs(self.w[0]), abs(self.w[1]))

    def low(self, **kw) -> Tensor:
        return torch.tensor([self.v[0], self.w[0]], **kw)

    def high(self, **kw) -> Tensor:
        return torch.tensor([self.v[1], self.w[1]], **kw)

    def clamp(self, u: Tensor) -> Tensor:
        lo = u.new_tensor([self.v[0], self.w[0]])
        hi = u.new_tensor([self.v[1], self.w[1]])
        return torch.clamp(u, lo, hi)


PURSUER_LIMITS = UnicycleLimits(v=(0.0, 3.0), w=(-2.0, 2.0))
EVADER_LIMITS = UnicycleLimits(v=(0.0, 2.5), w=(-2.0, 2.0))


_BELOW_PI = {
    dt: torch.nextafter(torch.tensor(PI, dtype=dt), torch.tensor(0.0, dtype=dt)).item()
    for dt in (torch.float16, torch.bfloat16, torch.float32, torch.float64)
}


def wrap_angle(a: Tensor) -> Tensor:
    """Wrap to [-pi, pi). The clamp only catches rounding that lands exactly on +pi."""
    r = a - TWO_PI * torch.floor((a + PI) * (1.0 / TWO_PI))
    return r.clamp_(-PI, _BELOW_PI[r.dtype])


def wrap_angle_(a: Tensor) -> Tensor:
    """In-place wrap_angle (floor beats remainder() by ~2x on a CPU)."""
    k = torch.add(a, PI).mul_(1.0 / TWO_PI).floor_()
    return a.sub_(k, alpha=TWO_PI).clamp_(-PI, _BELOW_PI[a.dtype])


def sinc_half(h: Tensor) -> Tensor:
    """sin(h)/h with the h -> 0 limit; 0/0 is the only NaN source, so it maps to 1."""
    return torch.nan_to_num(torch.sin(h) / h, nan=1.0)


def arc_step(state: Tensor, u: Tensor, dt: float) -> Tensor:
    """Exact unicycle step under constant (v, w) for dt seconds.

    The chord of the arc is v*dt*sinc(w*dt/2) along the mid-heading theta + w*dt/2, which equals
    (v/w)(sin(theta + w dt) - sin theta, cos theta - cos(theta + w dt)) and stays finite at w = 0.
    """
    x, y, th = state.unbind(-1)
    v, w = u.unbind(-1)
    h = 0.5 * dt * w
    chord = v * dt * sinc_half(h)
    mid = th + h
    return torch.stack(
        (x + chord * torch.cos(mid), y + chord * torch.sin(mid), wrap_angle(th + 2.0 * h)), -1
    )


def rollout(state: Tensor, controls: Tensor, dt: float) -> Tensor:
    """States after each of the n commands in controls (..., n, 2): returns (..., n, 3).

    Vectorised over the horizon: headings are a cumulative sum and positions a cumulative sum of
    exact chords, so no Python loop over steps is needed.
    """
    v, w = controls.unbind(-1)
    h = 0.5 * dt * w
    th0 = state[..., 2:3]
    th_end = th0 + torch.cumsum(2.0 * h, dim=-1)
    mid = th_end - h
    chord = v * dt * sinc_half(h)
    x = state[..., 0:1] + torch.cumsum(chord * torch.cos(mid), dim=-1)
    y = state[..., 1:2] + torch.cumsum(chord * torch.sin(mid), dim=-1)
    return torch.stack((x, y, wrap_angle(th_end)), -1)


def relative_state(frame: Tensor, other: Tensor) -> Tensor:
    """`other` expressed in the body frame of `frame` (both (..., 3) global states).

    theta_rel = theta_other - theta_frame; [px, py] = Rot(-theta_frame) (p_other - p_frame).
    """
    dx = other[..., 0] - frame[..., 0]
    dy = other[..., 1] - frame[..., 1]
    c = torch.cos(frame[..., 2])
    s = torch.sin(frame[..., 2])
    return torch.stack(
        (c * dx + s * dy, c * dy - s * dx, wrap_angle(other[..., 2] - frame[..., 2])), -1
    )


def to_global(frame: Tensor, rel: Tensor) -> Tensor:
    """Inverse of relative_state: a body-frame state of `frame` back to global coordinates."""
    c = torch.cos(frame[..., 2])
    s = torch.sin(frame[..., 2])
    px, py = rel[..., 0], rel[..., 1]
    return torch.stack(
        (
            frame[..., 0] + c * px - s * py,
            frame[..., 1] + s * px + c * py,
            wrap_angle(frame[..., 2] + rel[..., 2]),
        ),
        -1,
    )


def track_velocity(d: Tensor, theta: Tensor, limits: UnicycleLimits, dt: float) -> Tensor:
    """The unicycle command that follows a planar velocity d (N, 2) from heading theta: turn
    toward d's direction (reached within the step where the turn-rate bound allows), at d's
    speed times the cosine of the arc's mid-heading error (the chord's progress along d), never
    backwards. At rest (d = 0) it holds its heading."""
    speed = torch.linalg.vector_norm(d, dim=-1)
    moving = speed > 1e-6
    err = wrap_angle(torch.atan2(d[:, 1], d[:, 0]) - theta)
    w = torch.where(moving, err / dt, 0.0).clamp(limits.w[0], limits.w[1])
    v = speed * torch.cos(err - 0.5 * dt * w).clamp(min=0.0)
    return torch.stack((v.clamp(limits.v[0], limits.v[1]), w), -1)
