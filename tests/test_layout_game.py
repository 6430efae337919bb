"""The 5-D game in a fixed frame (hjreach.PlanarPursuitGame) and the game played around a named
layout's obstacles: the capture set, the open-field game against its 2-D reduction in the
pursuer's frame (a second implementation), the obstacles as sets, and the game agents and the
HJI oracle on the room, refusing the layouts with no solved game."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import hjreach
from core import value_tube as core_value_tube
from core.checks import ConfigError
from core.layouts import GAME_BOXES
from core.value_tube import GameSolveConfig, game_layout, game_policy, layout_sets
from hjreach.dynamics import ControlAffineGame
from hjreach.policy import GamePolicy
from hjreach.sets import Ball, Box
from hjreach.shape_spec import parse
from hjreach.shapes import Cylinder, Proximity, Rectangle, shape_from_config
from learning import agents
from learning.eval.evaluate import evaluate
from learning.world.env import PursuitEvasionEnv, WorldConfig

NAMES = hjreach.PlanarPursuitGame.state_names


def test_proximity_is_the_distance_between_two_points_less_the_radius():
    rng = np.random.default_rng(0)
    states = rng.uniform(-3, 3, (500, 5))
    shape = Proximity((0, 1), (3, 4), 0.8)
    want = np.hypot(states[:, 0] - states[:, 3], states[:, 1] - states[:, 4]) - 0.8
    np.testing.assert_allclose(shape.signed_distance(states), want, rtol=1e-12)
    assert shape.reads == (0, 1, 3, 4)
    assert parse("near(px=ex, py=ey, r=0.8)", NAMES) == shape
    assert parse(shape.spec(NAMES), NAMES) == shape
    assert shape_from_config(shape.to_config()) == shape
    with pytest.raises(ValueError, match="common dim"):
        Proximity((0, 1), (1, 3), 0.8)
    with pytest.raises(ValueError, match="must name another axis"):
        parse("near(px=1, py=ey, r=0.8)", NAMES)


@dataclasses.dataclass(frozen=True)
class RelativeHolonomicEvader(ControlAffineGame):
    """The open-field game in the pursuer's frame: with a holonomic evader its heading drops
    out and its disc of velocities is the same in every frame, so the state is the evader's
    position relative to the pursuer alone (a second implementation, 2-D):
        x' = -v + w y + d_x,  y' = -w x + d_y."""

    name = "test_relative_holonomic_evader"
    state_names = ("x", "y")
    periodic = {}
    control_mode = "min"
    player_names = ("pursuer", "evader")

    def control_matrix(self, x):
        return [[-1.0, x[1]], [0.0, -x[0]]]

    def disturbance_matrix(self, x):
        return [[1.0, 0.0], [0.0, 1.0]]

    @property
    def control_set(self):
        return Box((0.0, -2.0), (3.0, 2.0))

    @property
    def disturbance_set(self):
        return Ball((0.0, 0.0), 2.5)


def _near_starts(grid):
    """The 5-D grid's pursuer at the origin facing +x, its evader's nodes 1.2-2.4 m away."""
    axis = grid.axes[3]
    ex, ey = np.meshgrid(axis, axis, indexing="ij")
    near = (np.hypot(ex, ey) >= 1.2) & (np.hypot(ex, ey) <= 2.4)
    i0, k0 = len(axis) // 2, int(np.argmin(np.abs(grid.axes[2])))
    return (i0, i0, k0), ex[near], ey[near], near


def test_a_still_evader_is_caught_as_the_unicycle_drives_straight_to_it():
    game = hjreach.PlanarPursuitGame(evader_speed=0.0)
    grid = game.default_grid((21, 21, 16, 21, 21), (-4.0, -4.0), (4.0, 4.0))
    settings = hjreach.SolverSettings.with_accuracy("medium")
    ds = hjreach.solve(game, grid, np.linspace(0, 1.5, 7), settings=settings, progress=False)
    t = hjreach.time_to_reach(ds).values
    (i, j, k), ex, ey, near = _near_starts(grid)
    ahead = (np.abs(ey) < 1e-6) & (ex > 0)
    assert ahead.sum() >= 3
    np.testing.assert_allclose(t[i, j, k][near][ahead], (ex[ahead] - 0.8) / 3.0, atol=0.03)


def test_the_open_field_game_never_promises_more_than_its_2d_reduction():
    """The 5-D game in the world's frame over-estimates the time to capture (the module
    docstring of hjreach.systems.planar_pursuit says why), never under-estimates it: against
    its exact reduction to the pursuer's frame, on a fine 2-D grid."""
    game = hjreach.PlanarPursuitGame()
    times = np.linspace(0.0, 3.0, 7)
    settings = hjreach.SolverSettings.with_accuracy("medium")
    grid5 = game.default_grid((21, 21, 16, 21, 21), (-4.0, -4.0), (4.0, 4.0))
    t5 = hjreach.time_to_reach(hjreach.solve(game, grid5, times, settings=settings, progress=False))
    grid2 = hjreach.Grid((-4.0, -4.0), (4.0, 4.0), (161, 161), (False, False), ("x", "y"))
    circle = Cylinder((0.0, 0.0), 0.8, (0, 1))
    t2 = hjreach.time_to_reach(
        hjreach.solve(
            RelativeHolonomicEvader(),
            grid2,
            times,
            target=circle,
            settings=settings,
            progress=False,
        )  # fmt: skip
    ).values

    def reduced(x, y):  # the 5-D grid's nodes are nodes of the 2-D one
        return t2[np.rint((np.asarray(x) + 4) / 0.05).astype(int),
                  np.rint((np.asarray(y) + 4) / 0.05).astype(int)]  # fmt: skip

    (i, j, k), ex, ey, near = _near_starts(grid5)
    five, two = t5.values[i, j, k][near], reduced(ex, ey)
    assert np.isfinite(two).sum() >= 8, "some of these starts are caught within the horizon"
    assert np.all(five >= two - 0.05)  # inf >= anything; inf - 0.05 = inf
    # the reduction itself: an evader straight ahead flees straight, (d - r) / (3 - 2.5) s
    d = np.array([1.2, 1.6, 2.0])
    np.testing.assert_allclose(reduced(d, [0.0] * 3), (d - 0.8) / 0.5, atol=0.1)


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    """The room's game on a coarse grid (its agents' and oracle's solve parameters)."""
    return dict(
        layout_shape=(17, 17, 12, 17, 17),
        accuracy="medium",
        cache_dir=str(tmp_path_factory.mktemp("hj")),
        progress=False,
    )


def test_the_room_s_obstacles_are_the_pursuers_avoid_set_and_the_evaders_loss(room):
    world = WorldConfig(obstacles="room", episode_steps=25)
    config = GameSolveConfig(**{k: v for k, v in room.items() if k != "progress"})
    policy, _ = game_policy(world.pursuer, world.evader, world.capture_radius, world.horizon_s,
                            config, progress=False, layout="room")  # fmt: skip
    grid = policy.grid
    _, avoid = layout_sets(policy.game, "room")
    states = grid.states().reshape(-1, 5)
    ttc = policy.time_to_capture(states)
    pursuer_in = avoid.signed_distance(states) < -1e-6
    wall = Rectangle((2.7, -2.5), (3.3, 0.5), (3, 4))  # an interior wall, against the evader
    evader_in = wall.signed_distance(states) < -1e-6
    assert pursuer_in.any() and evader_in.any()
    # a pursuer inside an obstacle never captures; an evader inside one is lost from the start
    assert np.all(np.isinf(ttc[pursuer_in]))
    assert np.all(ttc[evader_in & ~pursuer_in] < 1e-4)
    # the walls are the grid's edges: the pursuer's box is the room's inside
    (x0, y0), (x1, y1) = GAME_BOXES["room"]
    assert (grid.lo[0], grid.lo[1], grid.hi[0], grid.hi[1]) == (x0, y0, x1, y1)


def test_a_policy_on_fewer_slices_keeps_the_time_to_capture_and_their_values(room):
    world = WorldConfig(obstacles="room", episode_steps=25)
    config = GameSolveConfig(**{k: v for k, v in room.items() if k != "progress"})
    full = game_policy(world.pursuer, world.evader, world.capture_radius, world.horizon_s,
                       config, progress=False, layout="room")[0]  # fmt: skip
    ds = core_value_tube._SOLVED[next(k for k in core_value_tube._SOLVED if "room" in k)][2]
    last = ds.sizes["time_to_go"] - 1
    thin = GamePolicy(ds, slices=[0, 4, last], backend="jax")
    states = full.grid.states().reshape(-1, 5)[::97]
    np.testing.assert_array_equal(thin.time_to_capture(states), full.time_to_capture(states))
    for i in (0, 4, last):
        tau = np.full(len(states), float(ds.time_to_go[i]))
        np.testing.assert_allclose(thin.value(states, tau), full.value(states, tau), atol=1e-6)
    with pytest.raises(ValueError, match="must include the first"):
        GamePolicy(ds, slices=[1, last])


def test_game_agents_and_oracle_play_the_room_and_capture(room):
    world = WorldConfig(obstacles="room", episode_steps=50)
    ds = evaluate(["game", "pure-pursuit"], ["game", "random"], n_ic=40, world=world,
                  params={"game": room}, sensing=None, hji=True)  # fmt: skip
    assert ds.hji_in_grid.values.all()
    assert np.isfinite(ds.hji_time.values).mean() > 0.15
    t = ds.time_to_capture
    game = np.isfinite(t.sel(pursuer="game", evader="game").values).mean()
    # the game pursuer catches the game evader more often than pure pursuit does, and the game
    # evader escapes pure pursuit more often than the random evader does (measured on this
    # 17 x 17 x 12 x 17 x 17 grid: 0.75, 0.575 and 0.95)
    pure = np.isfinite(t.sel(pursuer="pure-pursuit", evader="game").values).mean()
    random = np.isfinite(t.sel(pursuer="pure-pursuit", evader="random").values).mean()
    assert game > pure and pure < random and game > 0.5, (game, pure, random)


@pytest.mark.parametrize("layout", ["pillars", "corridor", "random"])
def test_layouts_with_no_solved_game_say_so(layout, room):
    assert game_layout(None, "x") is None and game_layout("room", "x") == "room"
    world = WorldConfig(obstacles=layout, num_envs=4)
    with pytest.raises(ConfigError, match=f"no game is solved around the obstacles of the "
                                          f"'{layout}' layout"):  # fmt: skip
        PursuitEvasionEnv(world, "game", **room)
    with pytest.raises(ConfigError, match="no game is solved"):
        agents.make("game", **room).bind(world)
    with pytest.raises(ConfigError, match="no game is solved"):
        evaluate(["pure-pursuit"], ["random"], n_ic=4, world=world, sensing=None, hji=True,
                 params={"game": room})  # fmt: skip


def test_a_lagged_world_has_no_game_among_obstacles(room):
    world = WorldConfig(obstacles="room", lag_tau=0.3, num_envs=4)
    with pytest.raises(ConfigError, match="no game among obstacles"):
        agents.make("game", **room).bind(world)
