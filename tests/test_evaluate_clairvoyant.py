"""The clairvoyant intercept bound (CasADi), checked against closed forms and re-simulation."""

import numpy as np
import pytest
import torch

from core.unicycle import arc_step
from learning.eval.clairvoyant import ClairvoyantSolver, evader_path
from learning.eval.evaluate import evaluate


def straight_path(d0, steps=100, v=2.5, dt=0.2):
    states = np.zeros((steps + 1, 3))
    states[:, 0] = d0 + v * dt * np.arange(steps + 1)
    return states, np.tile([v, 0.0], (steps, 1))


@pytest.mark.parametrize("d0", [2.5, 4.0, 6.0])
def test_fleeing_straight_ahead_is_caught_at_the_closed_form_time(d0):
    states, commands = straight_path(d0)
    got = ClairvoyantSolver().solve(states, commands)
    # the best is to drive straight at 3 m/s: the gap closes at 0.5 m/s down to r - margin
    expected = (d0 - (0.8 - 1e-3)) / 0.5
    assert got.time == pytest.approx(expected, abs=1e-4)


def resimulated_gap(got, states, commands):
    """Distance at the bound's time, re-simulating its controls with the torch integrator."""
    k = got.controls.shape[0]
    s = torch.zeros(3, dtype=torch.float64)
    for u in torch.tensor(got.controls):
        s = arc_step(s, u, got.time / k)
    t, xy = evader_path(states, commands, 0.2, 0.001)
    e = np.array([np.interp(got.time, t, xy[:, i]) for i in range(2)])
    return float(np.linalg.norm(s[:2].numpy() - e))


@pytest.fixture(scope="module")
def with_bound():
    return evaluate(
        ["pure-pursuit", "pure-pursuit-kf"],
        ["dubins", "random", "straight"],
        n_ic=10,
        clairvoyant=True,
        trajectories=True,
    )


def test_bound_never_above_pure_pursuit_and_below_it_on_most(with_bound):
    ds = with_bound.sel(pursuer="pure-pursuit")
    t_pp = ds.time_to_capture.values
    bound = ds.clairvoyant_time.values
    assert np.isfinite(bound).all()
    captured = np.isfinite(t_pp)
    assert captured.mean() > 0.9
    assert (bound[captured] <= t_pp[captured] + 1e-9).all()
    assert (bound[captured] < t_pp[captured] - 0.1).mean() >= 0.6


def test_bound_never_above_any_pursuer(with_bound):
    t = with_bound.time_to_capture.values  # (pursuer, evader, ic)
    bound = with_bound.clairvoyant_time.values[None]
    caught = np.isfinite(t)
    assert caught[1].any()  # the Kalman-filter pursuer catches some
    assert (bound.repeat(2, 0)[caught] <= t[caught] + 1e-9).all()
    ratio = with_bound.ratio_to_clairvoyant.values[caught]
    assert (ratio >= 1.0 - 1e-9).all()


def test_bound_is_physically_possible(with_bound):
    # a true intercept: its controls really reach the evader, and no faster than a straight
    # dash at top speed to where the evader is at that time could
    solver = ClairvoyantSolver()
    ds = with_bound.sel(pursuer="pure-pursuit")
    for e in ds.evader.values:
        for i in range(0, 10, 4):
            states = ds.evader_state.sel(evader=e).values[i].astype(float)
            commands = ds.evader_control.sel(evader=e).values[i, :-1].astype(float)
            got = solver.solve(states, commands)
            assert got.time == pytest.approx(float(ds.clairvoyant_time.sel(evader=e)[i]), abs=0.05)
            assert resimulated_gap(got, states, commands) < 0.8
            t, xy = evader_path(states, commands, 0.2, 0.001)
            e_at = np.array([np.interp(got.time, t, xy[:, j]) for j in range(2)])
            assert got.time >= (np.linalg.norm(e_at) - 0.8) / 3.0 - 1e-6


def test_reactive_evaders_get_no_bound():
    ds = evaluate(["pure-pursuit"], ["fov-evader"], n_ic=3, clairvoyant=True, sensing=None)
    assert np.isnan(ds.clairvoyant_time.values).all()


def test_one_arc_on_floats_is_the_batched_arc_to_the_bit():
    """arc's path for one state (plain floats, numpy's sin and cos on one number) is the
    batched path's arithmetic on a batch of one, so the bound is the number it was."""
    from learning.eval.clairvoyant import arc

    rng = np.random.default_rng(3)
    states = rng.normal(size=(3000, 3)) * 5
    u = np.c_[rng.uniform(0.0, 3.0, 3000), rng.uniform(-3.0, 3.0, 3000)]
    u[::5, 1] = 0.0  # straight: sinc(0) = 1
    u[1::7, 1] = 1e-13  # below the sinc guard
    pairs = list(zip(states, u, strict=True))
    batched = np.stack([arc(s[None], v[None], 0.07)[0] for s, v in pairs])
    one = np.stack([arc(s, v, 0.07) for s, v in pairs])
    np.testing.assert_array_equal(one, batched)
    assert not np.array_equal(one, states)
