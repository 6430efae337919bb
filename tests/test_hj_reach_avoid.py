"""Reach-avoid solves: the exact time around a disk, agreement with hj_reachability's value
postprocessor (static and moving obstacles) at every accuracy level, rollouts of the extracted
policies that never enter the avoid set, the fused and JAX backends on a reach-avoid tube, and
the sets in the cache key."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import hjreach
from benchmarks.hj_reference import reference_solve
from hjreach import Cylinder, DubinsCar, Grid, HolonomicGame, Moving, SolverSettings, store
from hjreach.policy import GamePolicy
from hjreach.shapes import HalfPlane

POINT = HolonomicGame(pursuer_speed=1.0, evader_speed=0.0)  # a point of speed 1, alone
TARGET = Cylinder((1.2, 0.0), 0.3, (0, 1))
OBSTACLE = Cylinder((0.0, 0.0), 0.5, (0, 1))
HORIZON = 3.5


def around_the_disk(p, goal, centre, radius):
    """Length of the shortest path from points p (..., 2) to the point `goal` that stays out
    of the open disk: straight where the segment clears it, else the two tangent segments and
    the arc between their feet."""
    p, goal, centre = (np.asarray(a, np.float64) for a in (p, goal, centre))
    d = goal - p
    t = np.clip(np.sum((centre - p) * d, -1) / np.sum(d * d, -1), 0, 1)
    clear = np.linalg.norm(p + t[..., None] * d - centre, axis=-1) >= radius
    a, b = p - centre, goal - centre
    ra, rb = np.linalg.norm(a, axis=-1), np.linalg.norm(b)
    with warnings.catch_warnings():  # points inside the disk: masked out by the caller
        warnings.simplefilter("ignore")
        angle = np.arccos(np.clip(np.sum(a * b, -1) / (ra * rb), -1, 1))
        arc = angle - np.arccos(np.clip(radius / ra, -1, 1)) - np.arccos(radius / rb)
        wrapped = np.sqrt(ra**2 - radius**2) + np.sqrt(rb**2 - radius**2) + radius * arc
    return np.where(clear, np.linalg.norm(d, axis=-1), wrapped)


def point_solve(n: int, accuracy: str, avoid=OBSTACLE):
    grid = Grid((-2, -2), (2, 2), (n, n), (False, False), ("x", "y"))
    times = np.linspace(0, HORIZON, 71)
    settings = SolverSettings.with_accuracy(accuracy)
    return hjreach.solve(POINT, grid, times, TARGET, settings, progress=False, avoid=avoid)


def time_error(solution) -> tuple[float, float]:
    """(mean, max) |T - T_exact| over the free states where the exact time is smooth: 0.2 m
    clear of the obstacle, off its shadow's cut locus (|y| < 0.5 behind it, where the paths
    around either side meet), inside the horizon and away from the grid's edge."""
    x, y = np.meshgrid(solution["x"].values, solution["y"].values, indexing="ij")
    states = np.stack([x, y], -1)
    exact = around_the_disk(states, TARGET.center, OBSTACLE.center, OBSTACLE.radius)
    exact -= TARGET.radius
    smooth = (
        (OBSTACLE.signed_distance(states) > 0.2)
        & ~((x < 0) & (np.abs(y) < 0.5))
        & (TARGET.signed_distance(states) > 0)
        & (exact < HORIZON - 0.3)
        & (np.maximum(np.abs(x), np.abs(y)) < 1.8)
    )
    error = np.abs(hjreach.time_to_reach(solution).values - exact)[smooth]
    return float(error.mean()), float(error.max())


# (mean, max) error bounds on the 161 x 161 grid; measured on the Zen 2 EPYC at
# 0.038 / 0.13 (low), 0.0042 / 0.033, 0.0032 / 0.028, 0.0018 / 0.018 (very_high)
BOUNDS = {"low": (0.05, 0.16), "medium": (0.006, 0.045), "high": (0.005, 0.04),
          "very_high": (0.003, 0.03)}  # fmt: skip


@pytest.mark.parametrize("accuracy", list(hjreach.ACCURACIES))
def test_time_around_a_disk_matches_the_shortest_path_and_converges(accuracy):
    errors = [time_error(point_solve(n, accuracy)) for n in (41, 81, 161)]
    means = [e[0] for e in errors]
    # the obstacle's edge makes every scheme first order near it: the mean error at least
    # halves with each halving of the spacing
    assert means[0] >= 2 * means[1] and means[1] >= 2 * means[2], means
    mean_bound, max_bound = BOUNDS[accuracy]
    assert means[2] <= mean_bound and errors[2][1] <= max_bound, errors[2]
    # the obstacle matters: without it the states behind the disk arrive much earlier
    with_disk = hjreach.time_to_reach(point_solve(81, accuracy)).values
    without = hjreach.time_to_reach(point_solve(81, accuracy, avoid=None)).values
    both = np.isfinite(with_disk) & np.isfinite(without)
    assert (with_disk[both] - without[both]).max() > 0.3


DUBINS = DubinsCar()
DUBINS_GRID = DubinsCar.default_grid((31, 31, 24), extent=4.0)
STATIC = Cylinder((1.2, 0.0), 0.6, (0, 1))
# the same disk, crossing the car's plane upward: at (1.2, -1.5) at time-to-go 0, (1.2, 1.5)
# at 3 s
MOVING = Moving(Cylinder((1.2, -1.5), 0.6, (0, 1)), (0.0, 3.0), ((0.0, 0.0), (0.0, 3.0)), (0, 1))


@pytest.mark.parametrize("accuracy", list(hjreach.ACCURACIES))
@pytest.mark.parametrize(
    "avoid, mode", [(STATIC, "tube"), (MOVING, "set")], ids=["static", "moving"]
)
def test_dubins_reach_avoid_agrees_with_hj_reachability(accuracy, avoid, mode):
    times = [0.0, 1.0, 2.0, 3.0]
    settings = SolverSettings.with_accuracy(accuracy, mode=mode)
    ours = hjreach.solve(DUBINS, DUBINS_GRID, times, settings=settings, progress=False, avoid=avoid)
    ref = reference_solve(DUBINS, DUBINS_GRID, times, accuracy, mode=mode, avoid=avoid)
    v = ours["value"].values
    band = np.abs(ref) < 1
    assert band[-1].sum() > 2000
    assert np.abs(v - ref)[band].max() < 1e-3
    plain = hjreach.solve(DUBINS, DUBINS_GRID, times, settings=settings, progress=False)
    assert np.abs(v - plain["value"].values)[band].max() > 0.5  # the avoid set was felt


def test_a_moving_set_needs_set_mode_and_the_target_must_stay_reachable():
    with pytest.raises(ValueError, match="mode 'set'"):
        hjreach.solve(DUBINS, DUBINS_GRID, [0.0, 1.0], progress=False, avoid=MOVING)
    with pytest.raises(ValueError, match="inside the avoid set"):
        hjreach.solve(
            DUBINS, DUBINS_GRID, [0.0, 1.0], progress=False, avoid=Cylinder((0, 0), 1.0, (0, 1))
        )
    with pytest.raises(ValueError, match="whole grid"):
        hjreach.solve(
            DUBINS, DUBINS_GRID, [0.0, 1.0], progress=False, avoid=Cylinder((0, 0), 9.0, (0, 1))
        )


def roll_out(policy, player, states, step, inside_target, horizon, dt):
    """Closed loop from each state: the policy's input held over each step of `dt`; the
    running minimum of `watch` (a signed distance) and the time each state reached the target."""
    s = states.copy()
    done = np.zeros(len(s), bool)
    reached = np.full(len(s), np.inf)
    path = [s]
    t = 0.0
    while t < horizon and not done.all():
        u = np.asarray(policy.act(player, s, np.full(len(s), policy.horizon, np.float32)))
        s = np.where(done[:, None], s, step(s, u, dt)).astype(np.float32)
        t += dt
        path.append(np.where(done[:, None], np.nan, s))
        now = inside_target(s) & ~done
        reached[now] = t
        done |= now
    return np.stack(path), reached


def test_the_point_never_enters_the_disk_and_arrives_when_the_value_says():
    solution = point_solve(81, "very_high")
    policy = GamePolicy(solution, backend="jax")
    states = np.random.default_rng(0).uniform(-1.8, 1.8, (2000, 2)).astype(np.float32)
    value_time = np.asarray(policy.time_to_capture(states))
    starts = (OBSTACLE.signed_distance(states) > 0) & (TARGET.signed_distance(states) > 0)
    starts &= value_time < HORIZON - 0.5
    assert starts.sum() > 1000
    path, reached = roll_out(
        policy, "pursuer", states[starts], lambda s, u, dt: s - dt * u,  # x' = -u
        lambda s: TARGET.signed_distance(s) <= 0, HORIZON, dt=0.02,
    )  # fmt: skip
    clearance = np.nanmin(OBSTACLE.signed_distance(path), axis=0)
    assert clearance.min() > 0  # never inside the disk
    assert np.all(np.isfinite(reached))
    late = reached - value_time[starts]
    assert late.max() < 0.1 and np.abs(late).mean() < 0.02


def car_step(s, w, dt):
    th = s[:, 2]
    new = s + dt * np.stack([np.cos(th), np.sin(th), w[:, 0]], 1)
    new[:, 2] = (new[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return new


def test_the_car_never_enters_the_disk_and_reaches_the_target():
    """A car cannot stop, and its time-optimal paths graze both sets: solved with the avoid
    set grown and the target shrunk by one grid cell (Grown), the policy read from the tube
    keeps every car out of the real disk and brings every one the value says can reach
    into the real target."""
    grid = DubinsCar.default_grid((61, 61, 48), extent=3.0)
    cell = grid.spacings[0]
    disk = Cylinder((1.0, 0.0), 0.5, (0, 1))
    target = DUBINS.default_target()
    solution = hjreach.solve(
        DUBINS, grid, np.linspace(0, 6.0, 61), target.grown(-cell), progress=False,
        avoid=disk.grown(cell),
    )  # fmt: skip
    policy = GamePolicy(solution, backend="jax")
    rng = np.random.default_rng(0)
    states = np.concatenate(
        [rng.uniform(-2.7, 2.7, (3000, 2)), rng.uniform(-np.pi, np.pi, (3000, 1))], 1
    ).astype(np.float32)
    value_time = np.asarray(policy.time_to_capture(states))
    starts = np.isfinite(value_time) & (disk.grown(cell).signed_distance(states) > 0)
    starts &= target.signed_distance(states) > 0
    assert starts.sum() > 2000
    path, reached = roll_out(
        policy, "car", states[starts], car_step, lambda s: target.signed_distance(s) <= 0,
        18.0, dt=0.05,
    )  # fmt: skip
    assert np.nanmin(disk.signed_distance(path)) > 0
    assert np.all(np.isfinite(reached))
    late = reached - value_time[starts]
    assert np.quantile(late, 0.99) < 1.0


RING = (
    Cylinder((0.0, 0.0), 2.4, (0, 1))
    & ~Cylinder((0.0, 0.0), 1.8, (0, 1))
    & HalfPlane((-1.0, 0.0), 0.0, (0, 1))  # px >= 0: the half of the ring ahead of the pursuer
)


@pytest.fixture(scope="module")
def ring_solution():
    game = hjreach.RelativeUnicycleGame()
    grid = hjreach.RelativeUnicycleGame.default_grid((41, 41, 32), extent=10.0)
    return hjreach.solve(game, grid, np.linspace(0, 4.0, 9), progress=False, avoid=RING)


def test_fused_and_jax_policies_agree_on_a_reach_avoid_tube(ring_solution):
    """The keep-out half-ring on the relative state (no world coordinates needed): both
    backends read the same reach-avoid tube, and give the same controls."""
    fused = GamePolicy(ring_solution, backend="fused")
    ref = GamePolicy(ring_solution, backend="jax")
    rng = np.random.default_rng(5)
    n = 20_000
    x = np.stack([rng.uniform(-9, 9, n), rng.uniform(-9, 9, n), rng.uniform(-4, 4, n)], -1)
    x = x.astype(np.float32)
    tau = rng.uniform(0, 4.0, n).astype(np.float32)
    u_ref, d_ref = ref.controls(x, tau)
    u, d = fused.controls(x, tau)
    agree = np.all(np.abs(u - u_ref) <= 1e-6, -1) & np.all(np.abs(d - d_ref) <= 1e-6, -1)
    assert agree.mean() > 0.998  # the rest within round-off of a tie threshold
    # the ring changed the tube, and so the pursuer's choices, near it
    game = hjreach.RelativeUnicycleGame()
    grid = hjreach.RelativeUnicycleGame.default_grid((41, 41, 32), extent=10.0)
    plain = GamePolicy(
        hjreach.solve(game, grid, np.linspace(0, 4.0, 9), progress=False), backend="jax"
    )
    near = np.abs(RING.signed_distance(x)) < 1.0
    changed = np.any(np.abs(plain.controls(x, tau)[0] - u_ref) > 1e-3, -1)
    assert changed[near].mean() > 0.05


def test_the_sets_are_in_the_cache_key_and_plain_keys_are_unchanged(tmp_path):
    game, grid, times = DUBINS, DUBINS_GRID, [0.0, 0.5]
    plain, key0, _ = store.cached_solve(game, grid, times, directory=tmp_path, progress=False)
    assert "avoid" not in json.loads(plain.attrs["config"])
    _, key1, hit1 = store.cached_solve(
        game, grid, times, directory=tmp_path, progress=False, avoid=STATIC
    )
    _, key2, hit2 = store.cached_solve(
        game, grid, times, directory=tmp_path, progress=False, avoid=STATIC
    )
    _, key3, _ = store.cached_solve(
        game, grid, times, directory=tmp_path, progress=False, avoid=STATIC.grown(0.1)
    )
    assert len({key0, key1, key3}) == 3 and key2 == key1 and (hit1, hit2) == (False, True)
    ds = store.load(key1, tmp_path)
    target, avoid = hjreach.solver.sets_of(ds)
    assert (target, avoid) == (game.default_target(), STATIC)


def test_static_sets_are_stored_on_the_dims_they_read():
    """A set in (px, py) of a 3-D game is one plane broadcast over the headings: equal to the
    full grid's distances (so the projection, and the solve, are the same)."""
    game = hjreach.RelativeUnicycleGame()
    grid = hjreach.RelativeUnicycleGame.default_grid((21, 19, 12), 6.0)
    order = hjreach.solver.storage_order(grid)
    avoid = RING
    constraints = hjreach.reach_avoid.Constraints(game.default_target(), avoid, tube=False)
    target_arr, floor = constraints.static_arrays(grid, order)
    stored = grid.permuted(order).shape
    assert floor.shape == tuple(1 if order[j] == 2 else n for j, n in enumerate(stored))
    full = -np.transpose(hjreach.shapes.avoid_values(avoid, grid), order)
    assert np.array_equal(np.broadcast_to(np.asarray(floor), stored), full)
    assert np.array_equal(
        np.broadcast_to(np.asarray(target_arr), stored),
        np.transpose(hjreach.shapes.target_values(game.default_target(), grid), order),
    )
    # a moving set reads its shape's dims and its path's: both are checked against the grid
    moving = Moving(Cylinder((0.0, 0.0), 0.5, (0, 1)), (0.0, 1.0), ((0.0,), (1.0,)), (2,))
    assert moving.reads == (0, 1, 2) and (moving | avoid).reads == (0, 1, 2)
    with pytest.raises(ValueError, match="dim 2"):
        hjreach.shapes.check_dims(moving, 2)
