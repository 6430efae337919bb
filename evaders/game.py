"""The zero-sum game evader (SPEC "game"): the HJI-optimal evader of hjreach's value tube.

The relative-unicycle game is built from the world's bounds and capture radius, solved over the
world's horizon T and cached on disk by hjreach (content-hashed; solved on first use, one to two
minutes for the default 101 x 101 x 64 grid on 2 cores), and kept in memory per process. At time
t the evader plays argmax_ue min_up grad V . f at its relative state (the pursuer's frame, the
game's state) with time-to-go T - t.

Controls come from hjreach.policy.GamePolicy. With its fused backend (numba) one compiled loop
over the batch both looks up the tube and applies the fallback below, so states off the grid
cost no table reads; with the JAX backend the fallback is applied in torch afterwards (the
reference, tests/test_world_game.py compares the two). A torch port of the lookup was tried
and was 2-4x slower on this CPU than JAX: torch materialises (N, 16, 3) temporaries.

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
    """How the value tube is solved (the disk cache key hashes these) and read (the last four)."""

    shape: tuple[int, int, int] = (101, 101, 64)
    extent: float = 15.0  # [m] the grid spans [-extent, extent]^2 x [-pi, pi)
    save_every: float = 0.5  # [s] time-to-go spacing of stored slices
    accuracy: str = "very_high"
    dissipation: str = "global"
    cache_dir: str | None = None  # default: $HJREACH_CACHE, else ./cache/hjreach
    tie_tol: float = 1e-3
    time_optimal: bool = True  # GamePolicy's costate at T(x) inside the tube (see hjreach.policy)
    hold: float = 0.2  # [s] inputs held this long land on switching surfaces; 0 = pure bang-bang
    # GamePolicy's kernel: "fused" (numba, ~3x faster) or "jax"; they agree to round-off only,
    # so trained agents differ; the studies' presets name it, which puts it in their stage keys
    backend: str = "fused"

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
        check_number(c, "hold", self.hold, 0.0, 1e3)
        check_choice(c, "backend", self.backend, ("fused", "jax"))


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


_SOLVED: dict[tuple, tuple] = {}  # in-process memo: (GamePolicy, cache key, solution)


def _solved(pursuer, evader, capture_radius, horizon_s, config, progress) -> tuple:
    memo = (
        pursuer,
        evader,
        float(capture_radius),
        float(horizon_s),
        tuple(sorted(asdict(config).items())),
    )
    if memo not in _SOLVED:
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
        times = np.linspace(0.0, horizon_s, max(1, round(horizon_s / config.save_every)) + 1)
        settings = hjreach.SolverSettings.with_accuracy(
            config.accuracy, dissipation=config.dissipation
        )
        ds, key, _ = store.cached_solve(
            game, grid, times, settings=settings, directory=config.cache_dir, progress=progress
        )
        policy = GamePolicy(
            ds,
            tie_tol=config.tie_tol,
            time_optimal=config.time_optimal,
            hold=config.hold or None,
            backend=config.backend,
        )
        _SOLVED[memo] = (policy, key, ds)
    return _SOLVED[memo]


def game_policy(
    pursuer: UnicycleLimits,
    evader: UnicycleLimits,
    capture_radius: float,
    horizon_s: float,
    config: GameSolveConfig | None = None,
    progress: bool = True,
):
    """(GamePolicy, cache key) for this game: from memory, else the disk cache, else solved."""
    policy, key, _ = _solved(
        pursuer, evader, capture_radius, horizon_s, config or GameSolveConfig(), progress
    )
    return policy, key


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
        self.hj, self.key = game_policy(
            spec.pursuer_limits,
            spec.limits,
            spec.capture_radius,
            spec.horizon_s,
            self.solve_config,
            self.progress,
        )

    def policy_fn(self, rel: Tensor, time_to_go: Tensor, dt: float) -> Tensor:
        if self.hj.fused is not None and rel.device.type == "cpu":
            lim = self.spec.limits
            x = rel.detach().to(torch.float32).contiguous().numpy()
            tau = time_to_go.detach().to(torch.float32).expand(rel.shape[0]).contiguous().numpy()
            out = self.hj.fused.evader_or_flee(
                x, tau, self.solve_config.extent, lim.v_max, lim.w, dt
            )
            return torch.from_numpy(out).to(rel.dtype)
        u = self.hj.evader(rel, time_to_go.clamp(min=0.0)).to(rel.dtype)
        inside = in_grid(rel, self.solve_config.extent).unsqueeze(-1)
        return torch.where(inside, u, flee_radially(rel, self.spec.limits, dt))

    def policy(self, obs: EvaderObs) -> Tensor:
        return self.policy_fn(obs.rel_evader, obs.time_to_go, obs.dt)
