"""The batched pursuit-evasion world (SPEC "World").

N environments step together: a pursuer and an evader unicycle with the SPEC bounds, commands
held for dt = 0.2 s and integrated exactly along their arcs, 100-step episodes, capture when the
distance after a step is below capture_radius, and the pursuer reward -0.2 d^2 per step +20 on
capture (a learning evader's, WorldConfig.evader_reward: +0.4 d^2 per step, -16 on capture).
Training mode resets finished environments automatically; evaluation mode (auto_reset=False)
starts from given initial conditions and freezes each environment once it is done.

The global frame of an episode is the pursuer's initial frame: the pursuer spawns at the origin
facing +x and the evader at range r ~ U[2, 6] and bearing ~ U[-pi, pi], facing away from it.

Observations are views into buffers the next step overwrites: clone what you keep.
Internally poses are (3, 2, N) = ([x, y, theta], [pursuer, evader], env) so every kinematic
operation is one contiguous elementwise kernel for both agents.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

import evaders as evaders_pkg
from core.checks import ConfigError, check_choice, check_int, check_interval, check_number
from core.lag import LAG_MODELS, Lag, lag_of
from core.unicycle import (
    EVADER_LIMITS,
    PURSUER_LIMITS,
    UnicycleLimits,
    wrap_angle,
    wrap_angle_,
)
from evaders.base import Evader, EvaderObs, SamplePool, WorldSpec, as_indices
from learning.world.obstacles import (
    DEPTH_REACH,
    OBSTACLE_DIM,
    ObstacleConfig,
    Obstacles,
    cut_chords,
    kernels,
)
from learning.world.sensing import Detector, DetectorConfig, KalmanFilter, SensingConfig

DTYPES = {"float32": torch.float32, "float64": torch.float64}


def _limits(owner: str, field_name: str, value) -> UnicycleLimits:
    if isinstance(value, UnicycleLimits):
        return value
    if isinstance(value, dict):
        return UnicycleLimits(**value)
    raise ConfigError(f"{owner}.{field_name} = {value!r} must be UnicycleLimits or a dict")


@dataclass(frozen=True)
class WorldConfig:
    num_envs: int = 4096
    dt: float = 0.2  # [s] one high-level step
    episode_steps: int = 100
    capture_radius: float = 0.8  # [m] captured when distance < capture_radius
    pursuer: UnicycleLimits = field(default_factory=lambda: PURSUER_LIMITS)
    evader: UnicycleLimits = field(default_factory=lambda: EVADER_LIMITS)
    spawn_radius: tuple[float, float] = (2.0, 6.0)  # [m]
    spawn_bearing: tuple[float, float] = (-math.pi, math.pi)  # [rad] in the pursuer's frame
    distance_penalty: float = 0.2  # the pursuer's reward: -distance_penalty * d^2 per step,
    capture_bonus: float = 20.0  # +capture_bonus on capture
    # the evader's reward (evader_reward): +evader_distance_reward * d^2 per step and
    # -evader_capture_penalty on capture (SPEC, R's scaling of the paper's +2 d^2 / -80)
    evader_distance_reward: float = 0.4
    evader_capture_penalty: float = 16.0
    future_steps: int = 8  # privileged future length; 0 turns it off (faster)
    future_stride: int = 1  # steps between privileged future samples
    # how the pursuer's velocity follows its commands (core.lag): "first_order" with lag_tau,
    # or "bounded_accel" with lag_accel; lag_delay steps between a command and its effect
    lag_model: str = "first_order"
    lag_tau: float = 0.0  # [s] legged-like first-order lag on pursuer commands; 0 = ideal
    lag_accel: tuple[float, float] = (0.0, 0.0)  # [m/s^2, rad/s^2] bounded_accel's rate limits
    lag_delay: int = 0  # [steps] transport delay of the pursuer's commands, on top of either
    lag_substeps: int = 4  # arcs per step while the lagged velocity moves
    auto_reset: bool = True  # False: evaluation, each env stops once done
    stagger_start: bool = False  # spread the first episode's clocks so resets are not in lockstep
    # static obstacles that block motion and (occlusion) sight: a layout name, a dict of
    # ObstacleConfig fields or an ObstacleConfig (learning.world.obstacles); None: open field
    obstacles: ObstacleConfig | None = None
    seed: int = 0
    device: str = "cpu"
    dtype: str = "float32"

    def __post_init__(self) -> None:
        c = "WorldConfig"
        check_int(c, "num_envs", self.num_envs, 1)
        check_number(c, "dt", self.dt, 0.0, 10.0, lo_open=True)
        check_int(c, "episode_steps", self.episode_steps, 1)
        check_number(c, "capture_radius", self.capture_radius, 0.0, math.inf, lo_open=True)
        object.__setattr__(self, "pursuer", _limits(c, "pursuer", self.pursuer))
        object.__setattr__(self, "evader", _limits(c, "evader", self.evader))
        r = check_interval(c, "spawn_radius", self.spawn_radius, 0.0, 1e6)
        object.__setattr__(self, "spawn_radius", r)
        if r[0] < self.capture_radius:
            raise ConfigError(
                f"{c}.spawn_radius = {r} starts inside capture_radius = {self.capture_radius:g}; "
                f"the low end must be >= capture_radius"
            )
        b = check_interval(c, "spawn_bearing", self.spawn_bearing, -math.pi, math.pi)
        object.__setattr__(self, "spawn_bearing", b)
        check_number(c, "distance_penalty", self.distance_penalty, 0.0, math.inf)
        check_number(c, "capture_bonus", self.capture_bonus, -math.inf, math.inf)
        check_number(c, "evader_distance_reward", self.evader_distance_reward, 0.0, 1e6)
        check_number(c, "evader_capture_penalty", self.evader_capture_penalty, 0.0, 1e6)
        check_int(c, "future_steps", self.future_steps, 0, 10_000)
        check_int(c, "future_stride", self.future_stride, 1, 10_000)
        check_choice(c, "lag_model", self.lag_model, LAG_MODELS)
        check_number(c, "lag_tau", self.lag_tau, 0.0, math.inf)
        accel = tuple(self.lag_accel)
        if len(accel) != 2:
            raise ConfigError(f"{c}.lag_accel = {self.lag_accel!r} must be [a_max, alpha_max]")
        for i, a in enumerate(accel):
            check_number(c, f"lag_accel[{i}]", a, 0.0, 1e6)
        object.__setattr__(self, "lag_accel", tuple(float(a) for a in accel))
        if self.lag_model == "bounded_accel" and (min(accel) <= 0 or self.lag_tau > 0):
            raise ConfigError(
                f"{c}: lag_model = 'bounded_accel' needs lag_accel > 0 in both (got "
                f"{accel}) and no lag_tau (got {self.lag_tau:g})"
            )
        if self.lag_model == "first_order" and max(accel) > 0:
            raise ConfigError(
                f"{c}.lag_accel = {accel} is bounded_accel's: set lag_model = 'bounded_accel'"
            )
        check_int(c, "lag_delay", self.lag_delay, 0, 1000)
        check_int(c, "lag_substeps", self.lag_substeps, 1, 1000)
        object.__setattr__(self, "obstacles", ObstacleConfig.of(self.obstacles, f"{c}.obstacles"))
        check_choice(c, "dtype", self.dtype, tuple(DTYPES))
        check_int(c, "seed", self.seed, 0)
        try:
            device = torch.device(self.device)
        except (RuntimeError, TypeError):
            raise ConfigError(f"{c}.device = {self.device!r} is not a torch device") from None
        if device.type == "cuda" and not torch.cuda.is_available():
            raise ConfigError(f"{c}.device = {self.device!r} but no CUDA device is available")

    @property
    def horizon_s(self) -> float:
        return self.dt * self.episode_steps

    @property
    def lag(self) -> Lag | None:
        """The pursuer's lag model (core.lag), None where its velocity is its command."""
        return lag_of(self)

    def evader_reward(self, distance2, captured):
        """The evader's reward of one step (a learning evader's: learning.training.marl, the
        PettingZoo evader), from the squared distance after it and the capture flag, as
        tensors or floats: +evader_distance_reward * d^2, -evader_capture_penalty on capture.
        The pursuer's is the world's own (step())."""
        return self.evader_distance_reward * distance2 - self.evader_capture_penalty * captured


def child_seeds(seed: int, n: int) -> list[int]:
    """Independent seeds for the world's random streams (spawn, evader, sensing, obstacles)."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


def spawn(config: WorldConfig, k: int, generator: torch.Generator) -> Tensor:
    """k SPEC spawns (k, 3) float64: the evader's state in the pursuer's frame, r ~ U[spawn_radius],
    bearing ~ U[spawn_bearing], facing away from the pursuer (heading = bearing)."""
    u = torch.rand(2, k, generator=generator, device=generator.device, dtype=torch.float64)
    r = config.spawn_radius[0] + (config.spawn_radius[1] - config.spawn_radius[0]) * u[0]
    b = config.spawn_bearing[0] + (config.spawn_bearing[1] - config.spawn_bearing[0]) * u[1]
    return torch.stack((r * torch.cos(b), r * torch.sin(b), wrap_angle(b)), -1)


class Observation:
    """What the pursuer side gets each step (all (N, ...) views into env buffers).

    rel: true evader state in the pursuer's frame (px, py, theta_rel); step: int steps so far;
    time_to_go: T - t [s]; future: (N, K, 3) the evader's next K planned states in the pursuer's
    current frame (pursuer held still), or None; estimate / var / detected: the Kalman mean
    (N, 3), the covariance diagonal (N, 3) and this step's detection flags, or None without
    sensing; velocity: the pursuer's own current [v, w] (N, 2) (its lagged velocity where the
    world has a lag); pose: the pursuer's own pose [x, y, theta] (N, 3) in the episode frame
    (its odometry: where it started is the origin, facing +x), which a game played around
    fixed obstacles reads; pending: where commands are delayed (lag_delay = d), the d commands
    given and not yet acting (d, N, 2), oldest first, else None; cov: the full (N, 3, 3)
    covariance, built on access. near_obstacles(k) and depth(rays), what a learned pursuer
    reads of the obstacles (privileged, and as a depth camera would see them), are computed by
    the world on first access in a step.
    """

    __slots__ = ("rel", "step", "time_to_go", "future", "estimate", "var", "detected", "velocity",
                 "pose", "pending", "world")  # fmt: skip

    def __init__(self, rel, step, time_to_go, future=None, estimate=None, var=None, detected=None,
                 velocity=None, pose=None, pending=None, world=None):  # fmt: skip
        self.world = world
        self.pending = pending
        self.pose = pose
        self.velocity = velocity
        self.rel = rel
        self.step = step
        self.time_to_go = time_to_go
        self.future = future
        self.estimate = estimate
        self.var = var
        self.detected = detected

    @property
    def cov(self) -> Tensor | None:
        return None if self.var is None else torch.diag_embed(self.var)

    def near_obstacles(self, k: int) -> Tensor:
        """(N, k, 6) the k obstacles nearest the pursuer, in its frame (Obstacles.nearest):
        [qx, qy, cx, cy, size, present], all zeros in the open field."""
        return self._world("near_obstacles").obstacle_features(k)

    def depth(self, rays: int) -> Tensor:
        """(N, rays) the depth image's row: along `rays` rays spread evenly across the
        camera's field of view, the fraction of DEPTH_REACH clear of obstacles (1: nothing)."""
        return self._world("depth").depth_rays(rays)

    def _world(self, what: str):
        if self.world is None:
            raise ValueError(f"Observation.{what}: this observation has no world to read it "
                             "from (a subset of its rows: read the whole batch's)")  # fmt: skip
        return self.world


class _LagWeights:
    """Interpolation weights of the first-order lag over a substep h = dt / K and a step dt:
    from v0 under a held command u, v(t) = u + (v0 - u) e^(-t / tau), so v(h) = lerp(v0, u,
    1 - e^(-h / tau)) and its mean over [0, h] = lerp(v0, u, 1 - tau (1 - e^(-h / tau)) / h)."""

    def __init__(self, cfg: WorldConfig):
        tau, self.substeps = cfg.lag_tau, cfg.lag_substeps
        self.h = cfg.dt / self.substeps
        self.end_sub = -math.expm1(-self.h / tau)
        self.mean_sub = 1.0 - tau * self.end_sub / self.h
        self.mean_step = 1.0 + tau * math.expm1(-cfg.dt / tau) / cfg.dt


class PursuitEvasionEnv:
    def __init__(
        self,
        config: WorldConfig | None = None,
        evader: Evader | str = "random",
        sensing: SensingConfig | None = None,
        **evader_params,
    ):
        self.config = cfg = config or WorldConfig()
        self.n = n = cfg.num_envs
        self.device = torch.device(cfg.device)
        self.dtype = DTYPES[cfg.dtype]
        kw = dict(device=self.device, dtype=self.dtype)
        # a fourth stream for the layouts leaves the first three as they were without it
        spawn_seed, evader_seed, sensing_seed, obstacle_seed = child_seeds(cfg.seed, 4)
        self.generator = torch.Generator(device=self.device).manual_seed(spawn_seed)

        self.obstacles = None
        if cfg.obstacles is not None:  # before the evader, which may steer around them
            g = torch.Generator(device=self.device).manual_seed(obstacle_seed)
            self.obstacles = Obstacles(cfg.obstacles, n, generator=g, **kw)
        self.evader = (
            evaders_pkg.make(evader, **evader_params) if isinstance(evader, str) else evader
        )
        self.future_horizon = cfg.future_steps * cfg.future_stride
        self.evader.bind(
            WorldSpec(
                num_envs=n,
                dt=cfg.dt,
                episode_steps=cfg.episode_steps,
                plan_steps=self.future_horizon,
                limits=cfg.evader,
                pursuer_limits=cfg.pursuer,
                device=self.device,
                dtype=self.dtype,
                seed=evader_seed,
                capture_radius=cfg.capture_radius,
                lag=cfg.lag,
                obstacles=self.obstacles,
            )
        )

        self.sensing = sensing
        if sensing is not None:
            g = torch.Generator(device=self.device).manual_seed(sensing_seed)
            self.detector = Detector(sensing.detector, n, generator=g, **kw)
            self.kf = KalmanFilter(sensing.kalman, n, cfg.dt, **kw)
            self._kf_u = torch.zeros(3, n, **kw)  # [vx, vy = 0, w]

        # state, and scratch reused every step; the views are taken once since every slice
        # costs a dispatch and the buffers are never reallocated
        self.pose = torch.zeros(3, 2, n, **kw)  # ([x, y, theta], [pursuer, evader], env)
        self.u = torch.zeros(2, 2, n, **kw)  # ([v, w], [pursuer, evader], env)
        self.step_count = torch.zeros(n, dtype=torch.long, device=self.device)
        bounds = [[cfg.pursuer.v, cfg.evader.v], [cfg.pursuer.w, cfg.evader.w]]
        b = torch.tensor(bounds, **kw)
        self._lo, self._hi = b[..., :1].contiguous(), b[..., 1:].contiguous()
        self._vel = torch.zeros(2, n, **kw)  # lagged pursuer [v, w]
        self._model = cfg.lag  # None: the velocity is the command
        first_order = self._model is not None and self._model.model == "first_order"
        self._lag = _LagWeights(cfg) if first_order else None
        # the commands given and not yet acting, oldest at _qi (lag_delay > 0)
        self._queue = torch.zeros(cfg.lag_delay, 2, n, **kw) if cfg.lag_delay else None
        self._qi = 0
        self._vsum = torch.zeros(2, n, **kw)  # a ramped step's summed substep velocities
        self._cmd, self._vel0 = torch.zeros(2, n, **kw), torch.zeros(2, n, **kw)
        self._scratch = torch.zeros(4, 2, n, **kw)
        self._dxy = torch.zeros(2, n, **kw)
        self.distance2 = torch.zeros(n, **kw)
        self.reward = torch.zeros(n, **kw)
        self.captured = torch.zeros(n, dtype=torch.bool, device=self.device)
        self.truncated = torch.zeros_like(self.captured)
        self.done = torch.zeros_like(self.captured)
        self._rel_t = torch.zeros(3, n, **kw)
        self._trig = torch.zeros(2, n, **kw)  # cos, sin of the pursuer heading
        self._ttg = torch.zeros(n, **kw)
        k = cfg.future_steps
        self._future_t = torch.zeros(3, k, n, **kw) if k else None  # ([x, y, th], step, env)
        self._fut_scratch = torch.zeros(4, self.future_horizon, n, **kw) if k else None
        self._fut_xy = torch.zeros(self.future_horizon, 2, n, **kw) if k else None
        self._started = False
        # what observations compute on access (obstacle features, depth), once per state
        self._tick, self._per_step = 0, {}
        # called with the ids of finished environments just before an automatic reset
        # replaces their state (the Gymnasium adapter reads their final observation there)
        self.before_reset = None
        if cfg.obstacles is not None:
            self._xy0 = torch.zeros(2, 2, n, **kw)  # the poses' (x, y) before a step's motion
            self.collided = torch.zeros(2, n, dtype=torch.bool, device=self.device)
            self.collisions = torch.zeros(2, n, dtype=torch.long, device=self.device)
            self._sight = sensing is not None and cfg.obstacles.occlusion
            self._blocked = torch.zeros(n, dtype=torch.bool, device=self.device)
            # the fused step on the CPU (numpy views of the buffers, never reallocated)
            self._fused = None
            self._kept = torch.ones(2, n, **kw)  # the fraction of each chord travelled
            if self.device.type == "cpu" and kernels() is not None:
                ob = self.obstacles
                bufs = (self.pose, self._xy0, ob.circles, ob.boxes, self.collided, self._kept)
                self._fused = (*(b.numpy() for b in bufs), self._sight, self._blocked.numpy())
        self._spawns = SamplePool(self._draw_spawns, max(64, n // 8))
        self._views()

    def _views(self) -> None:
        p, u = self.pose, self.u
        self._x, self._y, self._th = p[0], p[1], p[2]
        self._xp, self._xe, self._yp, self._ye = p[0, 0], p[0, 1], p[1, 0], p[1, 1]
        self._thp, self._the = p[2, 0], p[2, 1]
        self._up, self._ue, self._v, self._w = u[:, 0], u[:, 1], u[0], u[1]
        self._dx, self._dy = self._dxy[0], self._dxy[1]
        self._c, self._s = self._trig[0], self._trig[1]
        self._px, self._py, self._pth = self._rel_t[0], self._rel_t[1], self._rel_t[2]
        self._pursuer_velocity = (self._vel if self._model is not None else self._up).T

    # ------------------------------------------------------------------ views
    @property
    def pursuer_state(self) -> Tensor:
        """(N, 3) global [x, y, theta] of the pursuers (a view)."""
        return self.pose[:, 0].T

    @property
    def evader_state(self) -> Tensor:
        return self.pose[:, 1].T

    @property
    def pursuer_velocity(self) -> Tensor:
        """(N, 2) the pursuer's current [v, w]: the lagged velocity at the end of the last step
        where the world has a lag model, else the last command applied (a view)."""
        return self._pursuer_velocity

    @property
    def pending(self) -> Tensor | None:
        """(d, N, 2) the commands given and not yet acting (lag_delay = d), oldest first: the
        one the next step applies first (a copy); None without a delay."""
        if self._queue is None:
            return None
        q = self._queue
        return torch.cat((q[self._qi :], q[: self._qi])).transpose(1, 2)

    @property
    def rel(self) -> Tensor:
        """(N, 3) true evader state in the pursuer's frame (a view)."""
        return self._rel_t.T

    @property
    def future(self) -> Tensor | None:
        """(N, K, 3) privileged future (a view), or None when future_steps = 0."""
        return None if self._future_t is None else self._future_t.permute(2, 1, 0)

    def evader_obs(self) -> EvaderObs:
        return EvaderObs(
            self.pose[:, 0].T,
            self.pose[:, 1].T,
            self.step_count,
            self.config.dt,
            self.config.horizon_s,
            self.pursuer_velocity,
        )

    def observation(self) -> Observation:
        if self.sensing is None:
            return Observation(
                self.rel, self.step_count, self._ttg, self.future,
                velocity=self.pursuer_velocity, pose=self.pursuer_state, pending=self.pending,
                world=self,
            )  # fmt: skip
        return Observation(
            self.rel,
            self.step_count,
            self._ttg,
            self.future,
            self.kf.mean,
            self.kf.var,
            self.detector.visible,
            self.pursuer_velocity,
            self.pursuer_state,
            self.pending,
            self,
        )

    def obstacle_features(self, k: int) -> Tensor:
        """Observation.near_obstacles of the present state, computed once a step."""
        return self._once(("near", k), lambda: self._near_obstacles(k))

    def depth_rays(self, rays: int) -> Tensor:
        """Observation.depth of the present state, computed once a step."""
        return self._once(("depth", rays), lambda: self._depth(rays))

    def _once(self, what, compute) -> Tensor:
        got = self._per_step.get(what)
        if got is None or got[0] != self._tick:
            got = self._per_step[what] = (self._tick, compute())
        return got[1]

    def _near_obstacles(self, k: int) -> Tensor:
        if self.obstacles is None:
            return torch.zeros(self.n, k, OBSTACLE_DIM, device=self.device, dtype=self.dtype)
        return self.obstacles.nearest(self._xp, self._yp, self._thp, k)

    def _depth(self, rays: int) -> Tensor:
        if self.obstacles is None:
            return torch.ones(self.n, rays, device=self.device, dtype=self.dtype)
        detector = self.sensing.detector if self.sensing is not None else DetectorConfig()
        half = detector.fov / 2 if rays > 1 else 0.0  # one ray looks along the axis
        offsets = torch.linspace(-half, half, rays, device=self.device, dtype=self.dtype)
        heading = self._thp + offsets.unsqueeze(1)  # (rays, N)
        clear = self.obstacles.fan(self._xp, self._yp, heading, DEPTH_REACH).T
        # a camera of shorter range sees nothing beyond it: the same units, cut there
        return clear.clamp(max=min(detector.max_range / DEPTH_REACH, 1.0)).contiguous()

    # ------------------------------------------------------------------ reset
    def _draw_spawns(self, k: int) -> tuple[Tensor, ...]:
        """k spawns (3, k), with a random layout clear of each where there is one (drawn
        together, many at a time: a layout costs a few dozen kernels to place)."""
        obstacles = self.obstacles
        if obstacles is None:
            return (self.sample_initial(k).T,)
        if not obstacles.random:
            return (obstacles.resample_spawns(lambda m: self.sample_initial(m).T, k),)
        rel0 = self.sample_initial(k).T
        return (rel0, *obstacles.sample(rel0[:2]))

    def sample_initial(self, k: int) -> Tensor:
        """k SPEC spawns as evader states in the pursuer's frame (k, 3), facing away."""
        return spawn(self.config, k, self.generator).to(self.dtype)

    def reset(self, ids: Tensor | None = None, initial: Tensor | None = None) -> Observation:
        """Start new episodes in `ids` (all when None; an index tensor or a boolean mask) from
        `initial` (k, 3) relative evader states, or from fresh SPEC spawns. Returns the
        observation of the whole batch."""
        idx = as_indices(ids, self.n, self.device)
        self._reset_ids(idx, initial)
        if ids is None and self.config.stagger_start and not self._started:
            self.step_count.copy_(
                torch.randint(
                    0,
                    self.config.episode_steps,
                    (self.n,),
                    generator=self.generator,
                    device=self.device,
                )
            )
        self._started = True
        self.done[idx] = False
        self._relative(recompute_offsets=True)
        self._observe_extras()
        return self.observation()

    def _reset_ids(self, idx: Tensor, initial: Tensor | None = None) -> None:
        self._tick += 1  # what a before_reset hook read of the old state is stale now
        k = idx.numel()
        layout = None
        if initial is None:
            rel0, *layout = self._spawns.draw(k)
        else:
            rel0 = torch.as_tensor(initial, device=self.device, dtype=self.dtype).reshape(k, 3).T
            if self.obstacles is not None and not self.obstacles.random:
                inside = self.obstacles.clearance(rel0[0], rel0[1], envs=slice(0, 1)) <= 0
                if bool(inside.any()):
                    raise ValueError(
                        f"{int(inside.sum())} of {k} initial states put the evader inside an "
                        f"obstacle of the {self.obstacles.config.layout!r} layout"
                    )
            if self.obstacles is not None and self.obstacles.random:
                layout = self.obstacles.sample(rel0[:2])
        # the pursuer restarts at the origin facing +x, so the evader's global state is rel0
        self.pose[:, 0, idx] = 0.0
        self.pose[:, 1, idx] = rel0
        self.step_count[idx] = 0
        if self._model is not None:
            self._vel[:, idx] = 0.0
        if self._queue is not None:
            self._queue[:, :, idx] = 0.0
        if self.obstacles is not None:
            self.obstacles.reset(idx, layout)
            self.collisions[:, idx] = 0
        self.evader.reset(idx)
        if self.sensing is not None:
            self.kf.reset(idx, rel0.T)
            self.detector.visible[idx] = False

    # ------------------------------------------------------------------ step
    def step(self, action: Tensor):
        """Advance every environment by one step.

        action: (N, 2) pursuer commands [v, w], clamped to the pursuer's bounds.
        Returns (obs, reward, done, info); info holds 'captured', 'truncated' (the terminal flags
        of the episode that just ended, before any automatic reset) and 'distance2'.
        """
        self.advance(action)
        self._observe_extras()
        info = {"captured": self.captured, "truncated": self.truncated, "distance2": self.distance2}
        if self.obstacles is not None:
            info["collided"] = self.collided  # (2, N): pursuer, evader; env.collisions counts
        return self.observation(), self.reward, self.done, info

    def advance(self, action: Tensor, relative: bool = True) -> None:
        """step() without its returns or the observation's extras (time to go, privileged
        future), which stay stale: for a caller that reads the state, rewards and flags from
        the buffers itself (the Gymnasium adapter's fast path). relative=False also leaves
        rel stale (without sensing), for a caller that computes it from the poses."""
        self._tick += 1
        cfg = self.config
        u = self.u
        self._up.copy_(action.T)
        self._ue.copy_(self.evader.act(self.evader_obs()).T)
        torch.clamp(u, self._lo, self._hi, out=u)
        if self._queue is not None:  # the command given lag_delay steps ago acts now
            given = self._queue[self._qi]
            acting = given.clone()
            given.copy_(self._up)
            self._up.copy_(acting)
            self._qi = (self._qi + 1) % cfg.lag_delay
        live = None if cfg.auto_reset else ~self.done  # finished episodes stand still
        if self.obstacles is not None:
            self._xy0.copy_(self.pose[:2])
        if self._lag is not None:
            self._lagged_motion(live)
        elif self._model is not None:
            self._ramped_motion(live)
        else:
            if live is not None:
                u.mul_(live)
            self._integrate(cfg.dt)
        if self.obstacles is not None:
            self._obstruct()

        dx, dy, d2 = self._dx, self._dy, self.distance2
        torch.sub(self._xe, self._xp, out=dx)
        torch.sub(self._ye, self._yp, out=dy)
        torch.mul(dx, dx, out=d2).addcmul_(dy, dy)
        torch.lt(d2, cfg.capture_radius**2, out=self.captured)
        torch.mul(d2, -cfg.distance_penalty, out=self.reward)
        if cfg.auto_reset:
            self.step_count.add_(1)
            self.reward.add_(self.captured, alpha=cfg.capture_bonus)
            torch.ge(self.step_count, cfg.episode_steps, out=self.truncated)
            torch.logical_or(self.captured, self.truncated, out=self.done)
        else:
            active = ~self.done
            self.step_count.add_(active)
            self.captured.logical_and_(active)
            self.reward.add_(self.captured, alpha=cfg.capture_bonus).mul_(active)
            torch.ge(self.step_count, cfg.episode_steps, out=self.truncated)
            self.truncated.logical_and_(active)
            self.done.logical_or_(self.captured).logical_or_(self.truncated)

        # the camera sees the state the step ended in, before any reset replaces it
        if self.sensing is not None:
            self._relative(recompute_offsets=False)
            self._sense()
        reset = cfg.auto_reset and bool(self.done.any())
        if reset:
            ids = self.done.nonzero().squeeze(1)
            if self.before_reset is not None:
                self.before_reset(ids)
            self._reset_ids(ids)
        if relative and (reset or self.sensing is None):
            self._relative(recompute_offsets=reset)

    def _lagged_motion(self, live: Tensor | None) -> None:
        """The step under the pursuer's first-order lag v' = (u - v) / tau, as the lagged game
        (hjreach.LaggedUnicycleGame) has it: in lag_substeps arcs, each driven by the exact
        mean of the lagged velocity over its span; then u holds the step's mean velocity (what
        the filter and the views see as applied) and _vel the velocity at its end."""
        lag, vel, cmd, up = self._lag, self._vel, self._cmd, self._up
        cmd.copy_(up)
        self._vel0.copy_(vel)
        if live is not None:
            self._ue.mul_(live)
        for _ in range(lag.substeps):
            torch.lerp(vel, cmd, lag.mean_sub, out=up)
            vel.lerp_(cmd, lag.end_sub)
            if live is not None:
                up.mul_(live)
            self._integrate(lag.h)
        torch.lerp(self._vel0, cmd, lag.mean_step, out=up)
        if live is not None:
            up.mul_(live)

    def _ramped_motion(self, live: Tensor | None) -> None:
        """The step under the pursuer's bounded-acceleration tracker (core.lag.Lag.track), as
        the rate game (hjreach.RateLimitedUnicycleGame) has it: in lag_substeps arcs, each
        driven by the exact mean velocity over its span; then u holds the step's mean velocity
        and _vel the velocity at its end."""
        vel, cmd, up = self._vel, self._cmd, self._up
        cmd.copy_(up)
        if live is not None:
            self._ue.mul_(live)
        k = self.config.lag_substeps
        h = self.config.dt / k
        total = self._vsum.zero_()
        for _ in range(k):
            mean, end = self._model.track(vel.T, cmd.T, h)
            up.copy_(mean.T)
            vel.copy_(end.T)
            total.add_(up)
            if live is not None:
                up.mul_(live)
            self._integrate(h)
        torch.div(total, k, out=up)
        if live is not None:
            up.mul_(live)

    def _integrate(self, dt: float) -> None:
        """Exact arc step of dt for both agents in place (see core.unicycle.arc_step)."""
        h, chord, mid, trig = self._scratch
        torch.mul(self._w, 0.5 * dt, out=h)
        torch.sin(h, out=chord).div_(h).nan_to_num_(nan=1.0)  # sinc; 0/0 only at w = 0
        chord.mul_(self._v).mul_(dt)
        torch.add(self._th, h, out=mid)
        self._x.addcmul_(chord, torch.cos(mid, out=trig))
        self._y.addcmul_(chord, torch.sin(mid, out=trig))
        wrap_angle_(self._th.add_(h, alpha=2.0))

    def _obstruct(self) -> None:
        """Cut each agent's motion of this step where its chord first enters an obstacle, just
        short of it (obstacles.cut_chords; the heading turns as commanded), count the
        collision, and scale the step's velocities by the fraction travelled, so the filter
        and the lagged velocity see the motion that happened. The substeps of a lagged step
        are cut on the step's chord only: their arcs may clip a corner by their sagitta."""
        if self._fused is not None:
            kernels()[0](*self._fused)
        else:
            x0, y0 = self._xy0
            x, y, kept = cut_chords(self.obstacles, x0, y0, self.pose[0], self.pose[1])
            self.pose[0], self.pose[1] = x, y
            self._kept.copy_(kept)
            torch.lt(kept, 1.0, out=self.collided)
        self.collisions.add_(self.collided)
        self._v.mul_(self._kept)
        if self._model is not None:
            self._vel[0].mul_(self._kept[0])

    def _relative(self, recompute_offsets: bool) -> None:
        """The evader in the pursuer's frame, into _rel_t (and the offsets and trig reused by
        the privileged future)."""
        dx, dy, c, s = self._dx, self._dy, self._c, self._s
        if recompute_offsets:
            torch.sub(self._xe, self._xp, out=dx)
            torch.sub(self._ye, self._yp, out=dy)
        torch.cos(self._thp, out=c)
        torch.sin(self._thp, out=s)
        torch.mul(c, dx, out=self._px).addcmul_(s, dy)
        torch.mul(c, dy, out=self._py).addcmul_(s, dx, value=-1.0)
        wrap_angle_(torch.sub(self._the, self._thp, out=self._pth))

    def _sense(self) -> None:
        # the filter is driven by the velocities actually applied (vy = 0 for a unicycle)
        self._kf_u[0].copy_(self._v[0])
        self._kf_u[2].copy_(self._w[0])
        blocked = None
        if self.obstacles is not None and self._sight:
            if self._fused is None:
                torch.lt(
                    self.obstacles.first_hit(self._xp, self._yp, self._xe, self._ye), 1.0,
                    out=self._blocked,
                )  # fmt: skip
            blocked = self._blocked  # the fused step computed it with the cut
        y, seen = self.detector(self._rel_t, blocked)
        self.kf.step(self._kf_u, y, seen)

    def _observe_extras(self) -> None:
        cfg = self.config
        torch.mul(self.step_count, -cfg.dt, out=self._ttg).add_(cfg.horizon_s)
        if self._future_t is not None:
            self._privileged_future()

    def _privileged_future(self) -> None:
        """The evader's planned states in the pursuer's current frame (pursuer held still).

        The same exact-arc chords as the step, summed over the horizon in (horizon, env)
        layout; the running sums are explicit adds, which beat cumsum over a short outer dim.
        """
        cfg = self.config
        dt, stride, n_h = cfg.dt, cfg.future_stride, self.future_horizon
        plan = self.evader.plan(self.evader_obs(), n_h).permute(1, 2, 0)  # (horizon, 2, N)
        v, w = plan[:, 0], plan[:, 1]
        h, chord, th, trig = self._fut_scratch
        xy = self._fut_xy  # (horizon, 2, N) position offsets
        torch.mul(w, 0.5 * dt, out=h)
        torch.sin(h, out=chord).div_(h).nan_to_num_(nan=1.0).mul_(v).mul_(dt)
        torch.mul(h, 2.0, out=th)
        th[0].add_(self._the)
        for k in range(1, n_h):
            th[k].add_(th[k - 1])  # heading after step k
        torch.sub(th, h, out=trig)  # mid-step heading
        torch.mul(torch.cos(trig), chord, out=xy[:, 0])
        torch.mul(torch.sin(trig), chord, out=xy[:, 1])
        xy[0].add_(self._dxy)  # start from the evader's offset to the pursuer
        for k in range(1, n_h):
            xy[k].add_(xy[k - 1])
        sel = slice(stride - 1, None, stride)
        x, y, th = xy[sel, 0], xy[sel, 1], th[sel]
        fx, fy, fth = self._future_t
        torch.mul(x, self._c, out=fx).addcmul_(y, self._s)
        torch.mul(y, self._c, out=fy).addcmul_(x, self._s, value=-1.0)
        wrap_angle_(torch.sub(th, self._thp, out=fth))
