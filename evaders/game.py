"""The zero-sum game evader (SPEC "game"): the HJI-optimal evader of hjreach's value tube.

The relative-unicycle game is built from the world's bounds and capture radius, solved over the
world's horizon T and cached on disk by hjreach (content-hashed; solved on first use, about a
minute for the default 101 x 101 x 64 grid on 2 cores), and kept in memory per process. At time
t the evader plays argmax_ue min_up grad V . f at its relative state (the pursuer's frame, the
game's state) with time-to-go T - t.

Lookups run in torch (TubeLookup): the same multilinear-in-space, linear-in-time interpolation
of the tube's gradient that hjreach.policy.GamePolicy does, on the gradient table GamePolicy
holds (shared through DLPack, no copy), then the game's closed-form bang-bang optimum with the
same tie rule. It keeps the world single-threaded and on its own device; a test checks it
against GamePolicy. GamePolicy stays the reference and answers time-to-capture queries.

Fallback off the grid: where |px| or |py| exceeds the grid's extent the tube says nothing
useful (hjreach projects onto the box), so the evader flees radially at full speed, which is
what the game prescribes far away. `in_grid` exposes the test.

The game evader is reactive; its privileged future is the documented rollout of this policy with
the pursuer held still.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import Tensor

from evaders.base import EvaderObs, ReactiveEvader, WorldSpec
from evaders.checks import ConfigError, check_choice, check_int, check_number
from evaders.unicycle import UnicycleLimits, wrap_angle

ACCURACIES = ("low", "medium", "high", "very_high")


@dataclass(frozen=True)
class GameSolveConfig:
    """How the value tube is solved; every field is part of the cache key."""

    shape: tuple[int, int, int] = (101, 101, 64)
    extent: float = 15.0  # [m] the grid spans [-extent, extent]^2 x [-pi, pi)
    save_every: float = 0.5  # [s] time-to-go spacing of stored slices
    accuracy: str = "very_high"
    dissipation: str = "global"
    cache_dir: str | None = None  # default: $HJREACH_CACHE, else ./cache/hjreach
    tie_tol: float = 1e-3

    def __post_init__(self) -> None:
        c = "GameSolveConfig"
        shape = tuple(self.shape)
        if len(shape) != 3:
            raise ConfigError(f"{c}.shape = {self.shape!r} must be three integers (px, py, theta)")
        for i, n in enumerate(shape):
            check_int(c, f"shape[{i}]", n, 5, 2001)
        object.__setattr__(self, "shape", shape)
        check_number(c, "extent", self.extent, 0.0, 1e4, lo_open=True)
        check_number(c, "save_every", self.save_every, 0.0, 1e4, lo_open=True)
        check_choice(c, "accuracy", self.accuracy, ACCURACIES)
        check_choice(c, "dissipation", self.dissipation, ("global", "local", "local_local"))
        check_number(c, "tie_tol", self.tie_tol, 0.0, 1.0)


def _symmetric_w(who: str, limits: UnicycleLimits) -> float:
    lo, hi = limits.w
    if not math.isclose(-lo, hi):
        raise ConfigError(f"the game needs symmetric turn-rate bounds; {who} w = ({lo:g}, {hi:g})")
    return hi


def make_game(pursuer: UnicycleLimits, evader: UnicycleLimits, capture_radius: float):
    from hjreach import RelativeUnicycleGame

    return RelativeUnicycleGame(
        pursuer_v_min=pursuer.v[0],
        pursuer_v_max=pursuer.v[1],
        pursuer_w_max=_symmetric_w("pursuer", pursuer),
        evader_v_min=evader.v[0],
        evader_v_max=evader.v[1],
        evader_w_max=_symmetric_w("evader", evader),
        capture_radius=capture_radius,
    )


_POLICIES: dict[tuple, object] = {}


def game_policy(
    pursuer: UnicycleLimits,
    evader: UnicycleLimits,
    capture_radius: float,
    horizon_s: float,
    config: GameSolveConfig | None = None,
    progress: bool = True,
):
    """(GamePolicy, cache key) for this game: from memory, else the disk cache, else solved."""
    config = config or GameSolveConfig()
    memo = (
        pursuer,
        evader,
        float(capture_radius),
        float(horizon_s),
        tuple(sorted(asdict(config).items())),
    )
    if memo not in _POLICIES:
        import hjreach
        from hjreach import store
        from hjreach.policy import GamePolicy

        game = make_game(pursuer, evader, capture_radius)
        e = config.extent
        grid = hjreach.Grid(
            (-e, -e, -math.pi),
            (e, e, math.pi),
            config.shape,
            (False, False, True),
            game.state_names,
        )
        n = max(1, round(horizon_s / config.save_every))
        times = np.linspace(0.0, horizon_s, n + 1)
        settings = hjreach.SolverSettings.with_accuracy(
            config.accuracy, dissipation=config.dissipation
        )
        ds, key, _ = store.cached_solve(
            game, grid, times, settings=settings, directory=config.cache_dir, progress=progress
        )
        _POLICIES[memo] = (GamePolicy(ds, tie_tol=config.tie_tol), key, ds)
    policy, key, _ = _POLICIES[memo]
    return policy, key


def game_solution(pursuer, evader, capture_radius, horizon_s, config=None):
    """The solved value tube (xarray Dataset) behind game_policy."""
    game_policy(pursuer, evader, capture_radius, horizon_s, config)
    config = config or GameSolveConfig()
    memo = (
        pursuer,
        evader,
        float(capture_radius),
        float(horizon_s),
        tuple(sorted(asdict(config).items())),
    )
    return _POLICIES[memo][2]


class TubeLookup:
    """Game-optimal controls of the relative-unicycle game from a GamePolicy's gradient table."""

    def __init__(self, policy, device="cpu"):
        grads = torch.from_dlpack(policy.gradients)  # (T, nx, ny, ntheta, 3), shared memory
        self.shape = tuple(grads.shape[1:4])
        self.n_times = grads.shape[0]
        self.table = grads.reshape(-1, 3).to(device)
        self.times = torch.from_dlpack(policy.times).to(device)
        grid = policy.grid
        self.lo = [float(v) for v in grid.lo]
        self.spacing = [float(v) for v in grid.spacings]
        self.periodic = [bool(p) for p in grid.periodic]
        nx, ny, nt = self.shape
        self.strides = (nx * ny * nt, ny * nt, nt, 1)
        self.tie_tol = float(policy.tie_tol)
        g = policy.game
        self.pursuer_v = (g.pursuer_v_min, g.pursuer_v_max)
        self.pursuer_w = g.pursuer_w_max
        self.evader_v = (g.evader_v_min, g.evader_v_max)
        self.evader_w = g.evader_w_max

    def costate(self, x: Tensor, tau: Tensor) -> Tensor:
        """grad V at states x (N, 3) and times-to-go tau (N,), as GamePolicy interpolates it."""
        n, dtype = x.shape[0], self.table.dtype
        x, tau = x.to(dtype), tau.to(dtype).clamp(0.0, float(self.times[-1]))
        i1 = torch.searchsorted(self.times, tau, side="left").clamp_(1, self.n_times - 1)
        i0 = i1 - 1
        t0, t1 = self.times[i0], self.times[i1]
        w = (tau - t0) / (t1 - t0)
        index = torch.stack((i0, i1), -1) * self.strides[0]  # (n, 2), then grows per dim
        weight = torch.stack((1.0 - w, w), -1)
        for d in range(3):
            size = self.shape[d]
            pos = (x[:, d] - self.lo[d]) / self.spacing[d]
            pos = torch.remainder(pos, size) if self.periodic[d] else pos.clamp(0.0, size - 1.0)
            a = pos.floor().clamp_(0, size - 1)
            wd = pos - a
            a = a.long()
            b = torch.remainder(a + 1, size) if self.periodic[d] else (a + 1).clamp_(max=size - 1)
            corner = torch.stack((a, b), -1) * self.strides[d + 1]
            index = (index.unsqueeze(-1) + corner.unsqueeze(1)).reshape(n, -1)
            weight = weight.unsqueeze(-1) * torch.stack((1.0 - wd, wd), -1).unsqueeze(1)
            weight = weight.reshape(n, -1)
        rows = self.table.index_select(0, index.reshape(-1)).reshape(n, -1, 3)
        return (rows * weight.unsqueeze(-1)).sum(1)

    @staticmethod
    def _bang(q, tol, low, high, maximise):
        rest = min(max(0.0, low), high)  # the tie rule: the value nearest zero
        up, down = (high, low) if maximise else (low, high)
        return torch.where(q > tol, up, torch.where(q < -tol, down, rest))

    def evader(self, x: Tensor, tau: Tensor) -> Tensor:
        """argmax_ue min_up grad V . f: (N, 2) [v, w]."""
        p = self.costate(x, tau)
        tol = self.tie_tol * p.norm(dim=1)
        th = x[:, 2].to(p.dtype)
        q_v = p[:, 0] * torch.cos(th) + p[:, 1] * torch.sin(th)
        v = self._bang(q_v, tol, *self.evader_v, True)
        w = self._bang(p[:, 2], tol, -self.evader_w, self.evader_w, True)
        return torch.stack((v, w), -1).to(x.dtype)

    def pursuer(self, x: Tensor, tau: Tensor) -> Tensor:
        """argmin_up max_ue grad V . f: (N, 2) [v, w]."""
        p = self.costate(x, tau)
        tol = self.tie_tol * p.norm(dim=1)
        px, py = x[:, 0].to(p.dtype), x[:, 1].to(p.dtype)
        v = self._bang(-p[:, 0], tol, *self.pursuer_v, False)
        q_w = p[:, 0] * py - p[:, 1] * px - p[:, 2]
        w = self._bang(q_w, tol, -self.pursuer_w, self.pursuer_w, False)
        return torch.stack((v, w), -1).to(x.dtype)


_LOOKUPS: dict[tuple, TubeLookup] = {}


def game_lookup(
    pursuer, evader, capture_radius, horizon_s, config=None, progress=True, device="cpu"
) -> tuple[TubeLookup, str]:
    """(TubeLookup on `device`, cache key) for this game; solved and cached as game_policy."""
    policy, key = game_policy(pursuer, evader, capture_radius, horizon_s, config, progress)
    memo = (key, str(device))
    if memo not in _LOOKUPS:
        _LOOKUPS[memo] = TubeLookup(policy, device)
    return _LOOKUPS[memo], key


def in_grid(rel: Tensor, extent: float) -> Tensor:
    return (rel[:, 0].abs() <= extent) & (rel[:, 1].abs() <= extent)


def flee_radially(rel: Tensor, limits: UnicycleLimits, dt: float) -> Tensor:
    """Full speed, turning to head straight away from the pursuer (rel: evader in its frame)."""
    bearing = torch.atan2(rel[:, 1], rel[:, 0])
    w = (wrap_angle(bearing - rel[:, 2]) / dt).clamp(limits.w[0], limits.w[1])
    return torch.stack((torch.full_like(w, limits.v_max), w), -1)


class GameEvader(ReactiveEvader):
    def __init__(self, progress: bool = True, **solve_params):
        self.solve_config = GameSolveConfig(**solve_params)
        self.progress = progress

    def bind(self, spec: WorldSpec) -> None:
        super().bind(spec)
        self.hj, self.key = game_lookup(
            spec.pursuer_limits,
            spec.limits,
            spec.capture_radius,
            spec.horizon_s,
            self.solve_config,
            self.progress,
            spec.device,
        )

    def policy_fn(self, rel: Tensor, time_to_go: Tensor, dt: float) -> Tensor:
        u = self.hj.evader(rel, time_to_go)
        inside = in_grid(rel, self.solve_config.extent).unsqueeze(-1)
        return torch.where(inside, u, flee_radially(rel, self.spec.limits, dt))

    def policy(self, obs: EvaderObs) -> Tensor:
        return self.policy_fn(obs.rel_evader, obs.time_to_go, obs.dt)
