"""Game-optimal policies extracted from the value tube."""

import math

import numpy as np
import pytest
import torch

import hjreach
from hjreach.policy import GamePolicy

GAME = hjreach.RelativeUnicycleGame()
HORIZON = 5.0


@pytest.fixture(scope="module")
def solution():
    grid = hjreach.RelativeUnicycleGame.default_grid((41, 41, 32), extent=10.0)
    return hjreach.solve(GAME, grid, np.linspace(0, HORIZON, 11), progress=False)


@pytest.fixture(scope="module", params=["jax", "fused"])
def policy(solution, request):
    return GamePolicy(solution, backend=request.param)


def rel_rate(x, u, d):
    px, py, th = x
    vp, wp = u
    ve, we = d
    return np.array([-vp + ve * math.cos(th) + wp * py, ve * math.sin(th) - wp * px, we - wp])


def play(policy, x0, duration, dt=0.02):
    """Both players game-optimal, RK4 on the relative dynamics, controls held over each step."""
    x, t, dist = np.array(x0, float), 0.0, []
    while t < duration - 1e-9:
        tau = max(duration - t, 0.0)
        u = policy.pursuer(x[None], tau)[0].astype(float)
        d = policy.evader(x[None], tau)[0].astype(float)
        k1 = rel_rate(x, u, d)
        k2 = rel_rate(x + dt / 2 * k1, u, d)
        k3 = rel_rate(x + dt / 2 * k2, u, d)
        k4 = rel_rate(x + dt * k3, u, d)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[2] = (x[2] + math.pi) % (2 * math.pi) - math.pi
        t += dt
        dist.append(math.hypot(x[0], x[1]))
    return np.array(dist)


def test_pursuer_drives_straight_at_an_evader_dead_ahead(policy):
    for theta in (0.0, -math.pi):
        u = policy.pursuer(np.array([[4.0, 0.0, theta]]), HORIZON)[0]
        np.testing.assert_allclose(u, [GAME.pursuer_v_max, 0.0])


def test_pursuer_turns_toward_an_evader_on_its_left(policy):
    u = policy.pursuer(np.array([[1.0, 3.0, 0.0], [1.0, -3.0, 0.0]]), HORIZON)
    assert u[0, 1] == GAME.pursuer_w_max and u[1, 1] == -GAME.pursuer_w_max


def test_evader_outside_the_tube_stays_free(policy):
    x0 = [6.0, 1.0, 0.3]
    assert policy.value(np.array([x0]), HORIZON)[0] > 0.5
    dist = play(policy, x0, HORIZON)
    assert dist.min() > GAME.capture_radius


def test_evader_inside_the_tube_is_caught_near_its_time_to_capture(policy):
    x0 = np.array([[2.0, 1.0, 0.5]])
    ttc = float(policy.time_to_capture(x0)[0])
    assert 0.5 < ttc < HORIZON - 1
    dist = play(policy, x0[0], ttc + 0.6)
    caught = np.nonzero(dist < GAME.capture_radius + 0.05)[0]
    assert caught.size and abs((caught[0] + 1) * 0.02 - ttc) < 0.6


def test_numpy_and_torch_give_the_same_controls_without_recompiling(solution):
    policy = GamePolicy(solution, backend="jax")
    rng = np.random.default_rng(1)
    x = rng.uniform([-8, -8, -math.pi], [8, 8, math.pi], size=(256, 3)).astype(np.float32)
    tau = rng.uniform(0, HORIZON, size=256).astype(np.float32)
    u_np = policy.pursuer(x, tau)
    values_before = policy.values
    u_t = policy.pursuer(torch.from_numpy(x), torch.from_numpy(tau))
    assert isinstance(u_t, torch.Tensor) and u_t.shape == (256, 2)
    np.testing.assert_array_equal(u_np, u_t.numpy())
    d_t = policy.evader(torch.from_numpy(x), 2.0)
    assert d_t.shape == (256, 2)
    compiled = policy._controls._cache_size()
    for _ in range(3):  # no compilation and no copy of the tube per call
        policy.pursuer(x, tau)
        policy.pursuer(torch.from_numpy(x), torch.from_numpy(tau))
        policy.evader(torch.from_numpy(x), 2.0)
    assert policy._controls._cache_size() == compiled
    assert policy.values is values_before


def test_controls_respect_the_bounds(policy):
    rng = np.random.default_rng(2)
    x = rng.uniform([-12, -12, -4], [12, 12, 4], size=(500, 3))
    u, d = policy.controls(x, 3.0)
    assert np.all((u[:, 0] >= 0) & (u[:, 0] <= 3) & (np.abs(u[:, 1]) <= 2))
    assert np.all((d[:, 0] >= 0) & (d[:, 0] <= 2.5) & (np.abs(d[:, 1]) <= 2))
    inside = policy.contains(x)
    assert inside.dtype == bool and (~inside).any() and inside.any()


def test_held_inputs_land_on_the_switching_surface_instead_of_crossing_it(solution, policy):
    """An evader slightly left of dead ahead: bang-bang turns at full rate and overshoots
    within a 0.2 s hold; the held policy turns just enough."""
    held = GamePolicy(solution, hold=0.2, backend=policy.backend)
    x = np.array([[4.0, 0.1, 0.0]])
    assert policy.pursuer(x, HORIZON)[0, 1] == GAME.pursuer_w_max
    w = held.pursuer(x, HORIZON)[0, 1]
    assert 0 < w < GAME.pursuer_w_max
    bearing = math.atan2(0.1, 4.0)
    assert abs(w * 0.2 - bearing) < 0.6 * bearing  # about the turn that points at the evader
    far = np.array([[1.0, 3.0, 0.0]])  # far off the surface: still bang-bang
    np.testing.assert_array_equal(held.pursuer(far, HORIZON), policy.pursuer(far, HORIZON))
    with pytest.raises(ValueError, match="hold"):
        GamePolicy(solution, hold=0.0)


def test_fast_held_check_gives_the_reference_controls(solution):
    """The default held path (one gather for every component's moved state) against the
    per-component reference, for both players and both entry points, on random states that
    cover the tube, its edge and the grid's boundary (many near a switching surface)."""
    fast = GamePolicy(solution, hold=0.2, backend="jax")
    ref = GamePolicy(solution, hold=0.2, fast=False, backend="jax")
    assert fast.fast and not ref.fast
    rng = np.random.default_rng(7)
    n = 20_000
    x = np.stack(
        [rng.uniform(-11, 11, n), rng.uniform(-11, 11, n), rng.uniform(-math.pi, math.pi, n)], -1
    ).astype(np.float32)
    tau = rng.uniform(0.0, HORIZON, n).astype(np.float32)
    held = 0
    for player in ("pursuer", "evader"):
        a, b = fast.act(player, x, tau), ref.act(player, x, tau)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-5)
        bang = GamePolicy(solution, hold=None, backend="jax").act(player, x, tau)
        held += int((np.abs(b - bang) > 1e-3).any(-1).sum())
    assert held > 100  # the check mattered on many of these states
    for a, b in zip(fast.controls(x, tau), ref.controls(x, tau), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-5)


def _near_tie(policy, x, tau):
    """Where a switching function of either player lies within float32 round-off of the tie
    threshold tie_tol * |p| (there the two backends may round to different sides)."""
    import jax.numpy as jnp

    xj = jnp.asarray(x)
    tau = np.broadcast_to(np.asarray(tau, np.float32), x.shape[:1])
    if policy.time_optimal:
        tau = np.minimum(tau, np.asarray(policy.time_to_capture(x)))
    p = np.asarray(policy._interp_in_time(policy.gradients, policy.times, xj, jnp.asarray(tau)))
    px, py, th = x[:, 0], x[:, 1], x[:, 2]
    qs = [
        -p[:, 0],
        py * p[:, 0] - px * p[:, 1] - p[:, 2],
        np.cos(th) * p[:, 0] + np.sin(th) * p[:, 1],
        p[:, 2],
    ]
    norm = np.linalg.norm(p, axis=-1)
    scale = [1.0, 1 + np.abs(px) + np.abs(py), 1.0, 1.0]  # the terms each q sums
    return np.any(
        [
            np.abs(np.abs(q) - policy.tie_tol * norm) < 1e-6 * s * norm
            for q, s in zip(qs, scale, strict=True)
        ],
        axis=0,
    )


@pytest.mark.parametrize(
    "kw", [dict(hold=None), dict(hold=0.2), dict(hold=0.2, time_optimal=False)], ids=str
)
def test_fused_backend_gives_the_jax_controls(solution, kw):
    """hjreach.fused against the JAX path, both players and both entry points, on states that
    cover the tube, its edge and beyond the grid: the same bang-bang choices except within
    round-off of a tie threshold, and the held inputs to 1e-3."""
    fused = GamePolicy(solution, backend="fused", **kw)
    ref = GamePolicy(solution, backend="jax", **kw)
    assert (fused.backend, ref.backend) == ("fused", "jax")
    rng = np.random.default_rng(11)
    n = 20_000
    x = np.stack(
        [rng.uniform(-11, 11, n), rng.uniform(-11, 11, n), rng.uniform(-4, 4, n)], -1
    ).astype(np.float32)
    tau = rng.uniform(-0.5, HORIZON + 0.5, n).astype(np.float32)
    tie = _near_tie(ref, x, tau)
    assert tie.mean() < 2e-3
    tol = 1e-6 if kw["hold"] is None else 1e-3
    for player in ("pursuer", "evader"):
        a, b = fused.act(player, x, tau), ref.act(player, x, tau)
        assert np.all(np.abs(a - b).max(-1)[~tie] <= tol), player
    for a, b in zip(fused.controls(x, tau), ref.controls(x, tau), strict=True):
        assert np.all(np.abs(a - b).max(-1)[~tie] <= tol)


def test_fused_backend_takes_every_input_kind_and_refuses_other_games(solution):
    policy = GamePolicy(solution, hold=0.2)
    assert policy.backend == "fused"  # "auto" picks it for this game
    rng = np.random.default_rng(3)
    x = rng.uniform([-8, -8, -math.pi], [8, 8, math.pi], size=(4, 5, 3)).astype(np.float32)
    u = policy.pursuer(x, 2.0)
    assert isinstance(u, np.ndarray) and u.shape == (4, 5, 2)
    u_t = policy.pursuer(torch.from_numpy(x).double(), torch.tensor(2.0))
    assert isinstance(u_t, torch.Tensor) and u_t.dtype == torch.float32
    np.testing.assert_array_equal(u_t.numpy(), u)
    import jax

    u_j = policy.pursuer(jax.numpy.asarray(x), 2.0)
    assert isinstance(u_j, jax.Array)
    np.testing.assert_array_equal(np.asarray(u_j), u)
    traced = jax.jit(lambda s: policy.pursuer(s, 2.0))(jax.numpy.asarray(x))  # the JAX path
    ref = GamePolicy(solution, hold=0.2, backend="jax").pursuer(x, 2.0)
    np.testing.assert_allclose(np.asarray(traced), ref, rtol=0, atol=1e-6)
    # states no world produces (unwrapped, infinite or missing) still give admissible inputs
    odd = np.array([[1, 1, 1e30], [1, 1, -7e3], [np.inf, 1, 0], [1, 1, np.nan]], np.float32)
    u, d = policy.controls(odd, 2.0)
    assert np.all((u[:, 0] >= 0) & (u[:, 0] <= 3) & (np.abs(u[:, 1]) <= 2))
    assert np.all((d[:, 0] >= 0) & (d[:, 0] <= 2.5) & (np.abs(d[:, 1]) <= 2))
    with pytest.raises(ValueError, match="backend must be"):
        GamePolicy(solution, backend="numba")
    holo = hjreach.HolonomicGame()
    grid = hjreach.HolonomicGame.default_grid((21, 21))
    small = hjreach.solve(holo, grid, np.linspace(0, 1.0, 3), progress=False)
    assert GamePolicy(small).backend == "jax"
    with pytest.raises(ValueError, match="written for RelativeUnicycleGame, not HolonomicGame"):
        GamePolicy(small, backend="fused")
