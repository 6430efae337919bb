"""The holonomic game's exact tube V(x, tau) = |x| - r - (b - a) tau as an oracle."""

import numpy as np
import pytest

import hjreach

GAME = hjreach.HolonomicGame(pursuer_speed=1.0, evader_speed=0.5, capture_radius=0.5)
TAU = 1.0


def band_error(n, accuracy, dissipation="global"):
    grid = hjreach.HolonomicGame.default_grid((n, n))
    settings = hjreach.SolverSettings.with_accuracy(accuracy, dissipation=dissipation)
    sol = hjreach.solve(GAME, grid, [0.0, TAU], settings=settings, progress=False)
    exact = GAME.exact_value(grid.states(), TAU)
    band = np.abs(exact) <= 0.25
    return float(np.abs(sol["value"].values[-1] - exact)[band].max()), sol, grid


def zero_level_radius(sol, grid, angles):
    """Radius of the computed zero level set along rays, by bisection on the interpolant."""
    from hjreach.policy import GamePolicy

    policy = GamePolicy(sol)
    lo, hi = np.full(len(angles), 0.2), np.full(len(angles), 1.9)
    dirs = np.stack([np.cos(angles), np.sin(angles)], -1)
    for _ in range(40):
        mid = (lo + hi) / 2
        v = policy.value(dirs * mid[:, None], TAU)
        lo, hi = np.where(v < 0, mid, lo), np.where(v < 0, hi, mid)
    return (lo + hi) / 2


@pytest.mark.parametrize("accuracy,tol", [("low", 0.2), ("very_high", 0.005)])
def test_zero_level_set_matches_exact_radius(accuracy, tol):
    _, sol, grid = band_error(41, accuracy)
    angles = np.linspace(0, 2 * np.pi, 13)[:-1]
    radius = zero_level_radius(sol, grid, angles)
    exact = GAME.capture_radius + (GAME.pursuer_speed - GAME.evader_speed) * TAU
    assert np.abs(radius - exact).max() < tol


def test_convergence_rates_first_order_vs_weno5():
    e1 = [band_error(n, "low")[0] for n in (21, 41)]
    e5 = [band_error(n, "very_high")[0] for n in (21, 41)]
    rate1, rate5 = np.log2(e1[0] / e1[1]), np.log2(e5[0] / e5[1])
    assert 0.6 <= rate1 <= 1.6, e1
    assert rate5 >= 2.0, e5
    assert e5[1] < e1[1] / 20


def test_local_lax_friedrichs_is_less_dissipative():
    err_global = band_error(41, "very_high", "global")[0]
    err_llf = band_error(41, "very_high", "local_local")[0]
    assert err_llf < err_global / 2


def test_time_to_reach_matches_exact():
    grid = hjreach.HolonomicGame.default_grid((41, 41))
    sol = hjreach.solve(GAME, grid, np.linspace(0, 2, 21), progress=False)
    ttr = hjreach.time_to_reach(sol).values
    dist = np.linalg.norm(grid.states(), axis=-1)
    exact = np.maximum(dist - GAME.capture_radius, 0) / (GAME.pursuer_speed - GAME.evader_speed)
    inside = exact <= 1.8
    assert np.abs(ttr - exact)[inside].max() < 0.12
    assert np.all(np.isinf(ttr[exact > 2.1]))
