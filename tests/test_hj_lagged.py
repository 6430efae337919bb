"""The 5-D lagged game (hjreach.LaggedUnicycleGame): as the lag goes to zero its
time-to-capture approaches the 3-D game's from every initial pursuer velocity."""

from __future__ import annotations

import numpy as np
import pytest

import hjreach

HORIZON = 2.0
TIMES = np.linspace(0.0, HORIZON, 9)
SETTINGS = hjreach.SolverSettings.with_accuracy("medium")


def lagged_ttc(tau: float) -> np.ndarray:
    game = hjreach.LaggedUnicycleGame(tau=tau)
    grid = game.default_grid((17, 17, 12, 7, 7), extent=5.0)
    sol = hjreach.solve(game, grid, TIMES, settings=SETTINGS, progress=False)
    return np.minimum(hjreach.time_to_reach(sol).values, HORIZON)


@pytest.fixture(scope="module")
def ideal_ttc() -> np.ndarray:
    g = hjreach.LaggedUnicycleGame.default_grid((17, 17, 12, 7, 7), extent=5.0)
    grid = hjreach.Grid(g.lo[:3], g.hi[:3], g.shape[:3], g.periodic[:3], g.names[:3])
    sol = hjreach.solve(hjreach.RelativeUnicycleGame(), grid, TIMES, settings=SETTINGS,
                        progress=False)  # fmt: skip
    return np.minimum(hjreach.time_to_reach(sol).values, HORIZON)[..., None, None]


def test_the_lagged_time_to_capture_tends_to_the_ideal_one(ideal_ttc):
    err = {tau: np.abs(lagged_ttc(tau) - ideal_ttc) for tau in (0.2, 0.05)}
    slow, fast = (err[t].mean(axis=(0, 1, 2, 4)) for t in (0.2, 0.05))  # per initial v_p
    assert np.all(fast < 0.5 * slow), (slow, fast)
    assert fast.max() < 0.02, fast
    # per initial (v_p, w_p): 99 % of the states within 0.3 s at tau = 0.05
    p99 = np.quantile(err[0.05], 0.99, axis=(0, 1, 2))
    assert p99.max() < 0.3, p99
    # and a lag only ever slows the pursuer down (to round-off)
    assert (lagged_ttc(0.2) - ideal_ttc).mean() > 0


def test_a_lag_delays_capture_most_from_standstill():
    ttc = lagged_ttc(0.3)
    by_v = ttc.mean(axis=(0, 1, 2, 4))  # v_p = 0 ... 3
    assert by_v[0] > by_v[-1], by_v


def test_the_storage_order_does_not_change_the_numbers(monkeypatch):
    """A short last axis is stored last-but-longest (hjreach.solver.storage_order); the values
    come back in the grid's order and equal those of the grid's own layout."""
    from hjreach import solver

    game = hjreach.LaggedUnicycleGame(tau=0.3)
    grid = game.default_grid((15, 15, 8, 7, 7), extent=4.0)
    assert solver.storage_order(grid) == (1, 2, 3, 4, 0)
    times = [0.0, 0.3]
    permuted = hjreach.solve(game, grid, times, settings=SETTINGS, progress=False)
    solver.compiled_advance.cache_clear()
    monkeypatch.setattr(solver, "storage_order", lambda g: tuple(range(g.ndim)))
    own = hjreach.solve(game, grid, times, settings=SETTINGS, progress=False)
    solver.compiled_advance.cache_clear()
    assert permuted["value"].dims == own["value"].dims
    np.testing.assert_allclose(permuted["value"].values, own["value"].values, atol=1e-6)
    assert np.abs(permuted["value"].values[-1] - permuted["value"].values[0]).max() > 0.1


def test_the_axis_that_fills_its_vectors_best_is_stored_last():
    from hjreach import solver

    def order(shape):
        return solver.storage_order(hjreach.RelativeUnicycleGame.default_grid(shape, 10.0))

    assert order((51, 51, 36)) == (1, 2, 0)  # 51 fills 51/64 of its vectors, 36 only 36/48
    assert order((101, 101, 64)) == (0, 1, 2)  # 64 fills them all
    assert order((121, 121, 9)) == (1, 2, 0)
    assert order((33, 33, 120)) == (0, 1, 2)
    assert order((48, 48, 48)) == (0, 1, 2)  # a tie keeps the grid's order
