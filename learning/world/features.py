"""Observation features (the networks' inputs) and the action scaling of the learned agents.

Angles enter networks as (sin, cos) so the wrap at +-pi is no discontinuity; positions are
divided by POS_SCALE so every input is O(1) before any running normalisation. Actions live in
the box [-1, 1]^2 inside the networks and are mapped affinely onto the pursuer's [v, w] bounds.

A relative state's features are defined once, by `rel_terms`, a formula that runs on torch
tensors and on scalars alike. It has two backends: rel_features applies it to tensors (torch
vectorises it), and numba_backend() compiles the same function for scalars inside numba loops
over numpy arrays (where its sin and cos are a polynomial that numba vectorises, in place of
torch's), for code that reads the world's buffers directly (the Gymnasium adapter's fast path).
tests/test_adapter_features.py checks that the two agree to float32 round-off.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor

from core.unicycle import UnicycleLimits

POS_SCALE = 5.0  # [m] spawns are 2-6 m away
REL_DIM = 4  # px, py, sin, cos
VAR_DIM = 3


#: the angle a network reads: the relative heading theta_e - theta_p (the game's state), or
#: the bearing atan2(py, px) of the evader, as the authors' release feeds its policies
ANGLES = ("heading", "bearing")


# the elementary functions rel_terms calls, on tensors; numba_backend() gives each its scalar
# implementation inside numba (_sincos_poly, math.hypot, max)
def _sincos(a):
    return torch.sin(a), torch.cos(a)


def _hypot(x, y):
    return torch.hypot(x, y)


def _at_least(x, lo):
    return x.clamp(min=lo)


def rel_terms(px, py, theta, bearing: bool):
    """The features of the relative state (px, py, theta): px / s, py / s, sin a, cos a, the
    angle a the relative heading theta, or with `bearing` the evader's bearing atan2(py, px)
    (its sin and cos without the atan2). The one definition: tensors in, it is rel_features;
    compiled by numba_backend(), scalars in, the numba backend."""
    if bearing:
        r = _at_least(_hypot(px, py), 1e-9)
        s, c = py / r, px / r
    else:
        s, c = _sincos(theta)
    return px / POS_SCALE, py / POS_SCALE, s, c


def rel_features(rel: Tensor, angle: str = "heading") -> Tensor:
    """(..., 3) relative states -> (..., 4) [px / s, py / s, sin a, cos a], a the angle."""
    return torch.stack(rel_terms(rel[..., 0], rel[..., 1], rel[..., 2], angle == "bearing"), -1)


def future_features(future: Tensor, angle: str = "heading") -> Tensor:
    """(N, K, 3) privileged future -> (N, 4 K)."""
    return rel_features(future, angle).flatten(1)


def obstacle_features(obs, k: int) -> Tensor:
    """The k nearest obstacles (Observation.near_obstacles) -> (N, 6 k), lengths / POS_SCALE
    and the presence flag as it is (the teacher's privileged view of the layout)."""
    near = obs.near_obstacles(k)
    return torch.cat((near[..., :5] / POS_SCALE, near[..., 5:]), -1).flatten(1)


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


def student_obs(mode: str, obs, angle: str = "heading", rays: int = 0) -> Tensor:
    """The student's per-step input: true relative state ("full"), or the Kalman mean, its
    log-variance and the detection flag ("partial"); then, with rays, the row of a depth
    image across the camera's field of view (Observation.depth), what an RGB-D camera shows
    of the obstacles."""
    if mode == "full":
        x = rel_features(obs.rel, angle)
    else:
        x = torch.cat(
            (
                rel_features(obs.estimate, angle),
                var_features(obs.var),
                obs.detected.to(obs.estimate.dtype).unsqueeze(-1),
            ),
            -1,
        )
    if rays:
        x = torch.cat((x, obs.depth(rays).to(x.dtype)), -1)
    return x.float()


class TeacherObs:
    """The actor and critic inputs of a teacher architecture from the world's Observation;
    with obstacles = k, the k nearest obstacles' features follow the relative state in both
    (privileged, as the future is)."""

    def __init__(self, arch: str, horizon_s: float, angle: str = "heading", obstacles: int = 0):
        self.arch, self.horizon_s, self.angle = arch, horizon_s, angle
        self.obstacles = obstacles

    def _now(self, obs) -> Tensor:
        rel = rel_features(obs.rel, self.angle)
        if not self.obstacles:
            return rel
        return torch.cat((rel, obstacle_features(obs, self.obstacles).to(rel.dtype)), -1)

    def actor(self, obs, prev_action: Tensor | None = None) -> Tensor:
        now = self._now(obs)
        if self.arch == "lookahead":
            return torch.cat((now, future_features(obs.future, self.angle)), -1)
        if self.arch == "lookback":
            return torch.cat((now, prev_action), -1)
        return now

    def critic(self, obs, prev_action: Tensor | None = None) -> Tensor:
        ttg = (obs.time_to_go / self.horizon_s).unsqueeze(-1).to(obs.rel.dtype)
        return torch.cat((self._now(obs), future_features(obs.future, self.angle), ttg), -1)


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


# ---------------------------------------------------------------- the numba backend
# Taylor coefficients of sin(r)/r and cos(r) in r^2 on |r| <= pi/4, highest first, in float64:
# truncation below 3e-14, far under float32's round-off, so the backend's trig equals np.sin /
# np.cos to float32
_SIN = tuple(float((-1) ** i / math.factorial(2 * i + 1)) for i in range(6, -1, -1))
_COS = tuple(float((-1) ** i / math.factorial(2 * i)) for i in range(7, -1, -1))


def _poly(coefs, x):
    p = 0.0
    for a in coefs:
        p = p * x + a
    return p


def _sincos_poly(a):
    """sin(a), cos(a) of an angle, by quadrant reduction and polynomials in float64 (numba's
    _sincos): straight-line code the compiler vectorises, where a call to libm would not."""
    k = np.floor(a * (2.0 / np.pi) + 0.5)
    r = a - k * (np.pi / 2.0)
    r2 = r * r
    s, c = r * _poly(_SIN, r2), _poly(_COS, r2)
    q = np.int64(k) & 3
    sn, cs = (c, s) if q & 1 else (s, c)
    return (-sn if q & 2 else sn), (-cs if (q + 1) & 2 else cs)


def _hypot_scalar(x, y):
    return math.hypot(x, y)


def _at_least_scalar(x, lo):
    return max(x, lo)


def _rel_rows(rel, bearing, out):
    """out[j] = rel_terms of the relative state rel[j] ((n, 3) -> (n, 4))."""
    for j in range(rel.shape[0]):
        px, py, theta = rel[j, 0], rel[j, 1], np.float64(rel[j, 2])
        out[j, 0], out[j, 1], out[j, 2], out[j, 3] = rel_terms(px, py, theta, bearing)


def _pose_rows(pose, steps, rate):
    """(n, 5): per environment rel_terms of its relative state, from the world's poses (3, 2, n)
    ([x, y, theta], [pursuer, evader], env), and its time to go as a fraction of the horizon,
    1 - steps * rate (rate = dt / horizon). The relative state is the world's (the evader in the
    pursuer's frame, learning.world.env); its angle needs no wrap, as only its sin and cos are
    read. The pursuer's sin and cos run in their own loop over contiguous headings, which
    vectorises."""
    n = steps.size
    trig = np.empty((2, n), np.float32)
    for j in range(n):
        trig[0, j], trig[1, j] = _sincos(np.float64(pose[2, 0, j]))
    out = np.empty((n, 5), np.float32)
    for j in range(n):
        s, c = trig[0, j], trig[1, j]
        dx, dy = pose[0, 1, j] - pose[0, 0, j], pose[1, 1, j] - pose[1, 0, j]
        theta = np.float64(pose[2, 1, j]) - np.float64(pose[2, 0, j])
        f = rel_terms(c * dx + s * dy, c * dy - s * dx, theta, False)
        out[j, 0], out[j, 1], out[j, 2], out[j, 3] = f
        out[j, 4] = 1.0 - steps[j] * rate
    return out


class NumbaFeatures(NamedTuple):
    """The compiled kernels of the numba backend (numpy arrays in and out)."""

    rel_rows: object  # (rel (n, 3), bearing: bool, out (n, 4) float32) -> None
    pose_rows: object  # (pose (3, 2, n) float32, steps (n,) int, rate: float) -> (n, 5) float32

    def rel_features(self, rel: np.ndarray, angle: str = "heading") -> np.ndarray:
        """rel_features on numpy: (..., 3) relative states -> (..., 4) float32."""
        rel = np.asarray(rel)
        flat = np.ascontiguousarray(rel.reshape(-1, 3))
        out = np.empty((flat.shape[0], 4), np.float32)
        self.rel_rows(flat, angle == "bearing", out)
        return out.reshape(*rel.shape[:-1], 4)


@functools.cache
def numba_backend() -> NumbaFeatures:
    """rel_terms compiled by numba, inside the kernels above (numba is imported here, on first
    use, not by every importer of this module). The kernels are cached on disk beside this
    file, so an edit of it, the definition included, recompiles them."""
    import numba
    from numba.extending import overload, register_jitable

    fast = {"fastmath": True}
    for fn in (_poly, _sincos_poly, _hypot_scalar, _at_least_scalar, rel_terms):
        register_jitable(**fast)(fn)
    overload(_sincos, jit_options=fast)(lambda a: _sincos_poly)
    overload(_hypot, jit_options=fast)(lambda x, y: _hypot_scalar)
    overload(_at_least, jit_options=fast)(lambda x, lo: _at_least_scalar)
    jit = numba.njit(cache=True, **fast)
    return NumbaFeatures(jit(_rel_rows), jit(_pose_rows))
