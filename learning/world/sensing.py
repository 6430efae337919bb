"""The pursuer's camera (a field-of-view detector) and its Kalman filter (SPEC "Sensing").

Detector: the evader is seen when its bearing from the pursuer is within +-fov/2 and, when set,
closer than max_range; a seen evader is dropped with probability `dropout`. A detection is the
true relative state (px, py, theta_rel) plus N(0, diag(noise_var)).

Kalman filter (paper appendix): x' = A x + B u + w, y = H x + v with A = H = I3,
B = dt * diag(-1, -1, 1) on u = [vx, vy, w] (vy = 0), Q = 0.01 I3, R = diag(0.2, 0.2, 0.1),
P0 = I3 (the release sets P0_theta = 0.1). The prediction ignores the evader's motion on purpose.
It predicts every step and updates only where there is a detection.

With A = H = I and diagonal Q, R and P0 (all SPEC gives), the covariance starts diagonal and
every step keeps it so (P + Q, then P - P (P + R)^-1 P are diagonal when P, Q, R are), so the
filter is exactly three scalar filters, one per component, all sharing the detection flag. That
is how it is computed here: a handful of elementwise kernels instead of batched 3x3 products and
inverses, which cost ~50x more on a CPU. `cov` still gives the full (N, 3, 3) matrix; a
test checks the filter against a general-matrix numpy implementation.

Note on signs: for theta_rel = theta_e - theta_p the true drift is d(theta_rel)/dt = -w_p, so the
physically consistent B is dt * diag(-1, -1, -1); SPEC/paper/release use +dt on the angle, kept as
the default and reachable through KalmanConfig.control_gain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from core.checks import ConfigError, check_choice, check_number
from core.unicycle import wrap_angle_


def _check_triple(owner: str, field: str, value, lo: float, lo_open: bool) -> tuple:
    try:
        vals = tuple(float(v) for v in value)
    except TypeError:
        raise ConfigError(f"{owner}.{field} = {value!r} must be three numbers") from None
    if len(vals) != 3:
        raise ConfigError(f"{owner}.{field} = {value!r} must be three numbers (px, py, theta)")
    for i, v in enumerate(vals):
        check_number(owner, f"{field}[{i}]", v, lo, math.inf, lo_open=lo_open)
    return vals


@dataclass(frozen=True)
class DetectorConfig:
    fov: float = 1.54  # full horizontal field of view [rad]; ZED 2 at HD1080 (release)
    max_range: float = math.inf  # [m]; the ZED 2 sees 0.3-20 m
    dropout: float = 0.0  # probability of missing an in-view evader
    noise_var: tuple[float, float, float] = (0.2, 0.2, 0.1)  # detection noise N(0, diag(.))

    def __post_init__(self) -> None:
        c = "DetectorConfig"
        check_number(c, "fov", self.fov, 0.0, 2 * math.pi, lo_open=True)
        check_number(c, "max_range", self.max_range, 0.0, math.inf, lo_open=True)
        check_number(c, "dropout", self.dropout, 0.0, 1.0)
        object.__setattr__(
            self, "noise_var", _check_triple(c, "noise_var", self.noise_var, 0, False)
        )


@dataclass(frozen=True)
class KalmanConfig:
    process_var: tuple[float, float, float] = (0.01, 0.01, 0.01)  # Q = diag(.)
    measurement_var: tuple[float, float, float] = (0.2, 0.2, 0.1)  # R = diag(.)
    initial_var: tuple[float, float, float] = (1.0, 1.0, 1.0)  # P0 = diag(.); release: theta 0.1
    control_gain: tuple[float, float, float] = (-1.0, -1.0, 1.0)  # B = dt * diag(.)
    init_mean: str = "truth"  # "truth": the true initial relative state; "zero"
    wrap: bool = True  # wrap the angle innovation and mean (a linear KF on an angle otherwise
    #                    jumps by 2 pi at the seam)

    def __post_init__(self) -> None:
        c = "KalmanConfig"
        object.__setattr__(
            self, "process_var", _check_triple(c, "process_var", self.process_var, 0, False)
        )
        object.__setattr__(
            self,
            "measurement_var",
            _check_triple(c, "measurement_var", self.measurement_var, 0, True),
        )
        object.__setattr__(
            self, "initial_var", _check_triple(c, "initial_var", self.initial_var, 0, False)
        )
        object.__setattr__(
            self,
            "control_gain",
            _check_triple(c, "control_gain", self.control_gain, -math.inf, False),
        )
        check_choice(c, "init_mean", self.init_mean, ("truth", "zero"))


@dataclass(frozen=True)
class SensingConfig:
    detector: DetectorConfig = DetectorConfig()
    kalman: KalmanConfig = KalmanConfig()


class Detector:
    """Planar layout: rel and measurements are (3, N) = ([px, py, theta], env)."""

    def __init__(
        self,
        config: DetectorConfig,
        num_envs: int,
        *,
        device="cpu",
        dtype=torch.float32,
        generator: torch.Generator | None = None,
    ):
        self.config = config
        self.generator = generator
        self.half_fov = 0.5 * config.fov
        self.std = torch.tensor(config.noise_var, device=device, dtype=dtype).sqrt().view(3, 1)
        self.measurement_t = torch.zeros(3, num_envs, device=device, dtype=dtype)
        self.visible = torch.zeros(num_envs, dtype=torch.bool, device=device)

    @property
    def measurement(self) -> Tensor:
        """(N, 3) latest noisy detection (meaningful only where `visible`)."""
        return self.measurement_t.T

    def in_view(self, rel_t: Tensor) -> Tensor:
        """Geometric visibility of (3, N) relative states: inside the cone and the range."""
        seen = torch.atan2(rel_t[1], rel_t[0]).abs_() <= self.half_fov
        if math.isfinite(self.config.max_range):
            seen &= rel_t[0] * rel_t[0] + rel_t[1] * rel_t[1] <= self.config.max_range**2
        return seen

    def __call__(self, rel_t: Tensor, blocked: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """(measurement (3, N), detected (N,)) for true relative states (3, N); `blocked`
        (N,) marks lines of sight an obstacle cuts (learning.world.obstacles)."""
        seen = self.in_view(rel_t)
        if blocked is not None:
            seen &= ~blocked
        if self.config.dropout > 0:
            keep = torch.rand(seen.shape, device=seen.device, generator=self.generator)
            seen &= keep >= self.config.dropout
        y = self.measurement_t
        torch.randn(y.shape, out=y, generator=self.generator, dtype=y.dtype, device=y.device)
        y.mul_(self.std).add_(rel_t)
        if self.config.noise_var[2] > 0:
            wrap_angle_(y[2])
        self.visible.copy_(seen)
        return y, self.visible


class KalmanFilter:
    """Batched KF on the relative state.

    Live buffers in planar layout: mean_t (3, N) and var_t (3, N), the diagonal of the
    covariance; `mean` (N, 3) and `var` (N, 3) are views, `cov` builds the (N, 3, 3) matrix.
    """

    def __init__(
        self, config: KalmanConfig, num_envs: int, dt: float, *, device="cpu", dtype=torch.float32
    ):
        self.config = config
        kw = dict(device=device, dtype=dtype)
        col = lambda v: torch.tensor(v, **kw).view(3, 1)  # noqa: E731
        self.b = dt * col(config.control_gain)
        self.q = col(config.process_var)
        self.r = col(config.measurement_var)
        self.p0 = col(config.initial_var)
        self.mean_t = torch.zeros(3, num_envs, **kw)
        self.var_t = self.p0.expand(3, num_envs).clone()
        self._gain = torch.zeros(3, num_envs, **kw)
        self._innov = torch.zeros(3, num_envs, **kw)

    @property
    def mean(self) -> Tensor:
        return self.mean_t.T

    @property
    def var(self) -> Tensor:
        return self.var_t.T

    @property
    def cov(self) -> Tensor:
        return torch.diag_embed(self.var_t.T)

    def reset(self, ids: Tensor, truth: Tensor | None = None) -> None:
        """Restart the filters `ids`; `truth` (k, 3) is the true initial relative state."""
        if self.config.init_mean == "truth" and truth is not None:
            self.mean_t[:, ids] = truth.T.to(self.mean_t.dtype)
        else:
            self.mean_t[:, ids] = 0.0
        self.var_t[:, ids] = self.p0

    def predict(self, u_t: Tensor) -> None:
        """u_t: (3, N) pursuer command [vx, vy, w] per env."""
        self.mean_t.addcmul_(u_t, self.b)
        if self.config.wrap:
            wrap_angle_(self.mean_t[2])
        self.var_t.add_(self.q)

    def update(self, y_t: Tensor, detected: Tensor) -> None:
        """Measurement update (y_t (3, N)) where `detected` (N,) is True; elsewhere the
        prediction stands."""
        gain, innov = self._gain, self._innov
        torch.add(self.var_t, self.r, out=gain)
        torch.div(self.var_t, gain, out=gain).mul_(detected)  # K = P (P + R)^-1, 0 if unseen
        torch.sub(y_t, self.mean_t, out=innov)
        if self.config.wrap:
            wrap_angle_(innov[2])
        self.mean_t.addcmul_(gain, innov)
        if self.config.wrap:
            wrap_angle_(self.mean_t[2])
        self.var_t.addcmul_(gain, self.var_t, value=-1.0)  # P <- (I - K) P

    def step(self, u_t: Tensor, y_t: Tensor, detected: Tensor) -> None:
        self.predict(u_t)
        self.update(y_t, detected)


def camera(fov: float | None = None, init_mean: str = "truth", **kalman) -> SensingConfig:
    """The SPEC camera and filter with another field of view [rad] (None: the SPEC's), initial
    filter mean and any other KalmanConfig fields."""
    kf = KalmanConfig(**{"init_mean": init_mean, **kalman})
    detector = DetectorConfig() if fov is None else DetectorConfig(fov=fov)
    return SensingConfig(detector=detector, kalman=kf)
