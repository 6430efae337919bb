"""Agreement with hj_reachability 0.7.0 on the relative unicycle game, every accuracy level."""

import numpy as np
import pytest

import hjreach
from benchmarks.hj_reference import reference_solve

GAME = hjreach.RelativeUnicycleGame()
GRID = hjreach.RelativeUnicycleGame.default_grid((31, 31, 24), extent=8.0)


@pytest.mark.parametrize("accuracy", list(hjreach.ACCURACIES))
def test_values_agree_to_float32_roundoff(accuracy):
    times = [0.0, 0.5, 1.0]
    settings = hjreach.SolverSettings.with_accuracy(accuracy)
    ours = hjreach.solve(GAME, GRID, times, settings=settings, progress=False)["value"].values
    ref = reference_solve(GAME, GRID, times, accuracy)
    band = np.abs(ref) < 1
    assert band[-1].sum() > 100
    assert np.abs(ours - ref)[band].max() < 1e-3
    # The tube only grows, and the first slice is the target itself.
    assert np.all(np.diff(ours, axis=0) <= 1e-6)


LAGGED = hjreach.LaggedUnicycleGame(tau=0.3)
LAGGED_GRID = hjreach.LaggedUnicycleGame.default_grid((17, 17, 12, 7, 7), extent=5.0)


@pytest.mark.parametrize("accuracy", ["low", "very_high"])
def test_the_5d_lagged_game_agrees_with_the_reference(accuracy):
    times = [0.0, 0.25, 0.5]
    settings = hjreach.SolverSettings.with_accuracy(accuracy)
    ours = hjreach.solve(LAGGED, LAGGED_GRID, times, settings=settings, progress=False)
    ref = reference_solve(LAGGED, LAGGED_GRID, times, accuracy)
    v = ours["value"].values
    band = np.abs(ref) < 1
    assert band[-1].sum() > 1000
    assert np.abs(v - ref)[band].max() < 1e-3
    assert np.abs(v[-1] - v[0]).max() > 0.3  # the tube moved: the comparison is not trivial
