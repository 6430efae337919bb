"""Bad input gets a clear error; a diverging solve stops with a message that names the cause."""

import math
from dataclasses import dataclass

import pytest

import hjreach
from hjreach.dynamics import ControlAffineGame
from hjreach.registry import system_from_config

GAME = hjreach.RelativeUnicycleGame()


def test_grid_errors():
    with pytest.raises(ValueError, match="lo < hi"):
        hjreach.Grid((1.0,), (0.0,), (10,), (False,))
    with pytest.raises(ValueError, match="at least 3 points"):
        hjreach.Grid((0.0,), (1.0,), (2,), (False,))


def test_periodic_axis_must_span_its_period():
    grid = hjreach.Grid((-5, -5, 0), (5, 5, 3), (11, 11, 12), (False, False, True))
    with pytest.raises(ValueError, match="period"):
        hjreach.solve(GAME, grid, [0, 1], progress=False)


def test_too_few_points_for_the_scheme():
    grid = hjreach.RelativeUnicycleGame.default_grid((11, 11, 5))
    with pytest.raises(ValueError, match="needs >= 7"):
        hjreach.solve(GAME, grid, [0, 1], progress=False)
    hjreach.solve(
        GAME, grid, [0, 0.1], settings=hjreach.SolverSettings.with_accuracy("low"), progress=False
    )


@pytest.mark.parametrize("times", [[0, 0], [0, -1], [1, 2], [0, 2, 1]])
def test_bad_times(times):
    grid = hjreach.RelativeUnicycleGame.default_grid((11, 11, 8))
    with pytest.raises(ValueError):
        hjreach.solve(GAME, grid, times, progress=False)


@pytest.mark.parametrize(
    "target",
    [hjreach.Cylinder((0.3, 0.3), 0.05, (0, 1)), hjreach.Cylinder((100.0, 0.0), 1.0, (0, 1))],
)
def test_empty_or_outside_target(target):
    grid = hjreach.RelativeUnicycleGame.default_grid((11, 11, 8))
    with pytest.raises(ValueError, match="contains no grid point"):
        hjreach.solve(GAME, grid, [0, 1], target=target, progress=False)


def test_unknown_system_and_parameter():
    with pytest.raises(ValueError, match="unknown system 'nope'.*relative_unicycle"):
        system_from_config({"system": "nope"})
    with pytest.raises(ValueError, match="unknown parameter.*speed"):
        system_from_config({"system": "relative_unicycle", "params": {"speed": 1}})
    with pytest.raises(ValueError, match="pursuer_v_min"):
        hjreach.RelativeUnicycleGame(pursuer_v_min=4.0)


def test_settings_errors():
    with pytest.raises(ValueError, match="cfl"):
        hjreach.SolverSettings(cfl=1.5)
    with pytest.raises(ValueError, match="unknown accuracy"):
        hjreach.SolverSettings.with_accuracy("ultra")
    with pytest.raises(ValueError, match="dissipation"):
        hjreach.SolverSettings(dissipation="none")


@hjreach.register_system
@dataclass(frozen=True)
class Race(ControlAffineGame):
    """The README's example of a user system in twenty lines: a 1-d race where the pursuer is
    faster."""

    name = "race_test"
    state_names = ("gap",)

    def control_matrix(self, x):
        return [[-1.0]]

    def disturbance_matrix(self, x):
        return [[1.0]]

    @property
    def control_set(self):
        return hjreach.Box((0.0,), (2.0,))

    @property
    def disturbance_set(self):
        return hjreach.Box((0.0,), (1.0,))

    def default_target(self):
        return hjreach.Rectangle((-0.5,), (0.5,), (0,))


@hjreach.register_system
@dataclass(frozen=True)
class SingularDrift(Race):
    """The race with x' = 1/x added: infinite speed at the grid's centre node."""

    name = "singular_drift_test"

    def drift(self, x):
        return [1.0 / x[0]]


def test_non_finite_values_stop_the_solve_with_the_cause():
    grid = hjreach.Grid((-2.0,), (2.0,), (41,), (False,), ("x",))
    with pytest.raises(hjreach.SolverDivergedError, match="CFL"):
        hjreach.solve(SingularDrift(), grid, [0, 1], progress=False)


def test_a_user_system_in_twenty_lines_solves():
    """Race, the README's example, solves."""
    grid = hjreach.Grid((-4.0,), (4.0,), (81,), (False,), ("gap",))
    sol = hjreach.solve(Race(), grid, [0, 1, 2], progress=False)
    ttr = hjreach.time_to_reach(sol)
    # Closing speed 1: a gap of 2 m closes to the 0.5 m target in 1.5 s.
    assert abs(float(ttr.sel(gap=2.0)) - 1.5) < 0.1
    assert math.isinf(float(ttr.sel(gap=3.0)))
