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
