"""Level-set solver of the HJI equation in time-to-go tau >= 0:

    dV/dtau = H(x, grad V)            (reachable set at exactly tau)
    dV/dtau = min(0, H(x, grad V))    (reachable tube: within tau)

with one-sided derivatives (`hjreach.schemes`), the Lax-Friedrichs numerical Hamiltonian
(`hjreach.dissipation`) and TVD Runge-Kutta in time with CFL-limited steps
(`hjreach.time_integration`). The whole right-hand side is one pure function of the value
array, so XLA fuses the reconstructions, the Hamiltonian and the dissipation into a few passes
over memory.
"""

from __future__ import annotations

import functools
import json
import math
import time as _time
from dataclasses import asdict, dataclass

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from hjreach._version import __version__
from hjreach.dissipation import get_dissipation, lax_friedrichs
from hjreach.dynamics import ControlAffineGame
from hjreach.grid import Grid
from hjreach.reach_avoid import Constraints, make_project, static_shape
from hjreach.schemes import SCHEMES, Differences, get_scheme
from hjreach.shapes import shape_from_config, target_values
from hjreach.time_integration import make_advance

MODES = ("tube", "set")
# Named like hj_reachability's presets so runs can be set side by side.
ACCURACIES = {
    "low": ("first_order", 1),
    "medium": ("eno2", 2),
    "high": ("weno3", 3),
    "very_high": ("weno5", 3),
}
FORMAT_VERSION = 1


class SolverDivergedError(RuntimeError):
    pass


@dataclass(frozen=True)
class SolverSettings:
    scheme: str = "weno5"
    integrator: int = 3  # order of the TVD Runge-Kutta method: 1, 2 or 3
    dissipation: str = "global"
    cfl: float = 0.75
    mode: str = "tube"

    def __post_init__(self):
        get_scheme(self.scheme)
        if self.integrator not in (1, 2, 3):
            raise ValueError(f"integrator must be 1, 2 or 3 (TVD-RK order), got {self.integrator}")
        get_dissipation(self.dissipation)
        if not 0 < self.cfl <= 1:
            raise ValueError(f"cfl must be in (0, 1], got {self.cfl}")
        if self.mode not in MODES:
            raise ValueError(f"mode {self.mode!r} is not one of {MODES}")

    @classmethod
    def with_accuracy(cls, accuracy: str, **overrides) -> SolverSettings:
        if accuracy not in ACCURACIES:
            raise ValueError(f"unknown accuracy {accuracy!r}; known: {', '.join(ACCURACIES)}")
        scheme, integrator = ACCURACIES[accuracy]
        return cls(scheme=scheme, integrator=integrator, **overrides)


def check_grid(game: ControlAffineGame, grid: Grid, settings: SolverSettings) -> None:
    n = len(game.state_names)
    if grid.ndim != n:
        raise ValueError(f"grid has {grid.ndim} dimensions, system {game.name!r} has {n}")
    for dim in range(n):
        name = grid.names[dim]
        period = game.periodic.get(dim)
        if bool(grid.periodic[dim]) != (period is not None):
            raise ValueError(
                f"grid dimension {name!r}: periodic={grid.periodic[dim]} but the system's "
                f"{game.state_names[dim]!r} is {'periodic' if period else 'not periodic'}"
            )
        span = grid.hi[dim] - grid.lo[dim]
        if period is not None and abs(span - period) > 1e-6 * period:
            raise ValueError(
                f"periodic grid dimension {name!r} spans {span:.6g}, not its period {period:.6g}"
            )
    need = 2 * get_scheme(settings.scheme).width + 1
    for name, s in zip(grid.names, grid.shape, strict=True):
        if s < need:
            raise ValueError(
                f"grid dimension {name!r} has {s} points; "
                f"scheme {settings.scheme!r} needs >= {need}"
            )


#: fp32 lanes of the vectors XLA is asked for (COMPILER_OPTIONS: 512 bits)
VECTOR_LANES = 16


def storage_order(grid: Grid) -> tuple[int, ...]:
    """The axis order the values are stored and differenced in. XLA vectorises along the last
    axis, and its trailing partial vector wastes lanes, so the axis that fills its vectors best
    (n / (16 ceil(n / 16)); the longest, then the first, on ties) goes last, the others keep
    their order. Measured per point per step: the 3-D game on 121x121x9 ran medium at 38 ns
    with theta (9) last, 7.5 on 33x33x120; on 51x51x36 medium 6.1 -> 4.4 ns and very_high
    13.9 -> 13.0 with x last; 101x101x64 keeps theta (64) last, where x last was 3-10 %
    slower. The 5-D lagged game's w_p (7-9 points) gives way to p_x on 41x41x24x7x7 and to
    theta (16) on 21x21x16x9x9 (very_high 3.6 -> 2.0 s over 1 s)."""
    n = grid.shape

    def fill(i):  # the share of its vectors' lanes an axis fills, then its length
        return n[i] / (VECTOR_LANES * math.ceil(n[i] / VECTOR_LANES)), n[i]

    best = max(range(len(n)), key=lambda i: (fill(i), -i))
    if fill(best) == fill(len(n) - 1):
        return tuple(range(len(n)))
    return tuple(i for i in range(len(n)) if i != best) + (best,)


def make_rate(game: ControlAffineGame, grid: Grid, settings: SolverSettings):
    """rate(V) -> (dV/dtau, max_x sum_i alpha_i / h_i); the second term sets the CFL step.
    V is stored in storage_order(grid); the game sees its states and costates in its own."""
    scheme = get_scheme(settings.scheme)
    dissipation = get_dissipation(settings.dissipation)
    order = storage_order(grid)
    where = [order.index(i) for i in range(grid.ndim)]  # storage axis of each game dimension
    grid = grid.permuted(order)
    stored = grid.broadcast_axes()
    x = [stored[where[i]] for i in range(grid.ndim)]
    h = [grid.spacings[where[i]] for i in range(grid.ndim)]
    k = scheme.width
    coefficients = dissipation.coefficients(game, x)
    if dissipation.fixed:  # alpha needs no derivatives: one CFL speed for the whole solve
        fixed_speed = jnp.max(jnp.broadcast_to(_speed(coefficients(None, None), h), grid.shape))

    def derivatives(values, axis):
        return scheme.derivatives(Differences(grid.padded_differences(values, axis, k), axis, k))

    def rate(values):
        sides = [derivatives(values, a) for a in range(grid.ndim)]
        left, right = zip(*(sides[where[i]] for i in range(grid.ndim)), strict=True)
        ham, alpha = lax_friedrichs(game, x, left, right, coefficients)
        if settings.mode == "tube":
            ham = jnp.minimum(ham, 0.0)
        if dissipation.fixed:
            return ham, fixed_speed
        return ham, jnp.max(jnp.broadcast_to(_speed(alpha, h), values.shape))

    return rate


def _speed(alpha, spacings):
    """sum_i alpha_i / h_i, the rate the CFL condition bounds."""
    return sum(a / h for a, h in zip(alpha, spacings, strict=True))


# Wider vectors pay off on AVX-512 machines; XLA ignores the hint where the ISA lacks them.
COMPILER_OPTIONS = {"xla_cpu_prefer_vector_width": "512"}


@functools.lru_cache(maxsize=8)
def compiled_advance(
    game: ControlAffineGame, grid: Grid, settings: SolverSettings, constraints: tuple | None = None
):
    """make_advance compiled once per (game, grid, settings, reach-avoid kind), with the CPU
    options above. `constraints` is `Constraints.kind` (None: no sets to hold the value to)."""
    project, aux = None, ()
    stored = grid.permuted(storage_order(grid))
    spec = jax.ShapeDtypeStruct(stored.shape, jnp.float32)
    if constraints is not None:
        order = storage_order(grid)
        axes = stored.broadcast_axes()
        project = make_project(constraints, [axes[order.index(i)] for i in range(grid.ndim)])
        aux = tuple(
            jax.ShapeDtypeStruct(static_shape(reads, stored.shape, order), jnp.float32)
            for reads in constraints[4]
        )
    rate = make_rate(game, grid, settings)
    advance = make_advance(rate, settings.integrator, settings.cfl, project)
    scalar = jax.ShapeDtypeStruct((), jnp.float32)
    lowered = advance.lower(spec, scalar, scalar, *aux)
    options = COMPILER_OPTIONS if jax.default_backend() == "cpu" else None
    return lowered.compile(compiler_options=options)


def solve(
    game: ControlAffineGame,
    grid: Grid,
    times,
    target=None,
    settings: SolverSettings = SolverSettings(),
    progress: bool = True,
    avoid=None,
) -> xr.Dataset:
    """The value at each time-to-go in `times` (starting at 0), as a labelled Dataset.

    `target` (default: the game's own) is the set to reach; `avoid`, a set the state must
    never enter. With an avoid set or a moving target the value is the reach-avoid tube
    (`hjreach.reach_avoid`); without, the solve is the plain one, bit for bit."""
    times = np.asarray(times, dtype=np.float64)
    if times.ndim != 1 or times.size < 2 or times[0] != 0:
        raise ValueError("times must be a 1-d sequence of time-to-go starting at 0")
    if times[-1] <= 0:
        raise ValueError(f"horizon must be > 0, got {times[-1]}")
    if np.any(np.diff(times) <= 0):
        raise ValueError("times must be strictly increasing")
    check_grid(game, grid, settings)
    target = game.default_target() if target is None else target
    order = storage_order(grid)
    constraints, aux = None, ()
    if avoid is not None or getattr(target, "moving", False):
        constraints = Constraints(target, avoid, tube=settings.mode == "tube")
        if constraints.moving and settings.mode == "tube":
            raise ValueError(
                "a moving target or avoid set needs mode 'set': the tube mode's min(0, H) "
                "holds only for sets that do not move (the projection makes the value a "
                "tube; hjreach.reach_avoid)"
            )
        values0 = constraints.initial(grid)
        aux = constraints.static_arrays(grid, order)
    else:
        values0 = target_values(target, grid)

    if constraints is None:  # the plain solve's own cache entry (benchmarks compile it first)
        advance = compiled_advance(game, grid, settings)
    else:
        advance = compiled_advance(game, grid, settings, constraints.kind)
    back = tuple(order.index(i) for i in range(grid.ndim))
    values = jnp.asarray(np.transpose(values0, order))
    out, steps = [values0], [0]
    bar = _progress(progress, times[-1])
    start = _time.perf_counter()
    for t0, t1 in zip(times[:-1], times[1:], strict=True):
        values, reached, n = advance(values, jnp.float32(t0), jnp.float32(t1), *aux)
        if float(reached) < np.float32(t1) or not bool(jnp.all(jnp.isfinite(values))):
            raise SolverDivergedError(
                f"values or step sizes became non-finite before time-to-go {t1:g} s: the CFL "
                f"number ({settings.cfl}) may be too large for the {settings.scheme} scheme, "
                "or the "
                "dynamics' partial bounds are unbounded or wrong on this grid"
            )
        out.append(np.transpose(np.asarray(values), back))
        steps.append(int(n))
        if bar is not None:
            bar.update(t1 - t0)
    elapsed = _time.perf_counter() - start
    if bar is not None:
        bar.close()
    return to_dataset(
        game, grid, target, times, settings, np.stack(out), steps, elapsed, avoid=avoid
    )


def _progress(enabled, total):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=float(total), unit="s", desc="hjreach solve", leave=False)


def solve_config(game, grid, target, times, settings, avoid=None) -> dict:
    """Every input that changes the numbers (the cache key is a hash of this). An avoid set
    adds its own entry, so the configs of plain solves, and their keys, are as they were."""
    config = {
        "format_version": FORMAT_VERSION,
        "game": game.to_config(),
        "grid": grid.to_config(),
        "target": target.to_config(),
        "times": [float(t) for t in times],
        "settings": asdict(settings),
    }
    if avoid is not None:
        config["avoid"] = avoid.to_config()
    return config


def sets_of(solution: xr.Dataset):
    """(target, avoid set or None) a solution was solved with, rebuilt from its config."""
    config = json.loads(solution.attrs["config"])
    avoid = config.get("avoid")
    return shape_from_config(config["target"]), avoid and shape_from_config(avoid)


def to_dataset(
    game, grid, target, times, settings, values, steps, elapsed, avoid=None
) -> xr.Dataset:
    dims = ("time_to_go",) + tuple(grid.names)
    coords = {"time_to_go": ("time_to_go", np.asarray(times, np.float32), {"units": "s"})}
    for name, ax in zip(grid.names, grid.axes, strict=True):
        coords[name] = (name, ax, {"units": "rad" if name == "theta" else "m"})
    config = solve_config(game, grid, target, times, settings, avoid)
    attrs = {
        "config": json.dumps(config, sort_keys=True),
        "system": game.name,
        "scheme": settings.scheme,
        "integrator": f"TVD-RK{settings.integrator}",
        "dissipation": settings.dissipation,
        "cfl": settings.cfl,
        "mode": settings.mode,
        "horizon": float(times[-1]),
        "solve_seconds": float(elapsed),
        "versions": json.dumps(_versions()),
    }
    return xr.Dataset(
        {
            "value": (dims, values.astype(np.float32)),
            "steps": ("time_to_go", np.asarray(steps, np.int32)),
        },
        coords=coords,
        attrs=attrs,
    )


def _versions() -> dict:
    return {"hjreach": __version__, "jax": jax.__version__, "numpy": np.__version__}


def time_to_reach(solution: xr.Dataset) -> xr.DataArray:
    """Earliest time-to-go at which each state is inside the set (V <= 0), interpolating V
    linearly between saved times; +inf where never within the horizon."""
    v = solution["value"].values.astype(np.float64)
    tau = solution["time_to_go"].values.astype(np.float64)
    inside = v <= 0
    ever = inside.any(0)
    k = np.argmax(inside, axis=0)
    km1 = np.maximum(k - 1, 0)
    v_prev = np.take_along_axis(v, km1[None], 0)[0]
    v_k = np.take_along_axis(v, k[None], 0)[0]
    denom = np.where(v_prev - v_k > 0, v_prev - v_k, 1.0)
    frac = np.clip(np.where(v_prev - v_k > 0, v_prev / denom, 1.0), 0.0, 1.0)
    t = tau[km1] + (tau[k] - tau[km1]) * frac
    t = np.where(k == 0, tau[0], t)
    t = np.where(ever, t, math.inf)
    space = solution["value"].dims[1:]
    return xr.DataArray(
        t.astype(np.float32),
        dims=space,
        coords={d: solution[d] for d in space},
        name="time_to_reach",
        attrs={"units": "s"},
    )


__all__ = ["ACCURACIES", "SCHEMES", "SolverSettings", "solve", "time_to_reach"]
