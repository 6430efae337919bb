"""The closed-form Hamiltonian and its partial bounds against brute force."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hjreach
from hjreach.dissipation import global_partial_bounds, local_partial_bounds
from hjreach.dynamics import hamiltonian

GAMES = [hjreach.RelativeUnicycleGame(), hjreach.HolonomicGame()]


def samples(s, n=41):
    """Points covering the set's boundary (where linear optima lie)."""
    if isinstance(s, hjreach.Box):
        axes = [np.linspace(lo, hi, n) for lo, hi in zip(s.lo, s.hi, strict=True)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(axes))
    a = np.linspace(0, 2 * np.pi, 20 * n, endpoint=False)
    return np.asarray(s.center) + s.radius * np.stack([np.cos(a), np.sin(a)], -1)


def brute_hamiltonian(game, x, p):
    us = samples(game.control_set)
    ds = samples(game.disturbance_set)
    gu = np.array(game.control_matrix(list(x)), dtype=object)
    gd = np.array(game.disturbance_matrix(list(x)), dtype=object)
    gu = np.array([[float(v) for v in row] for row in gu])
    gd = np.array([[float(v) for v in row] for row in gd])
    cu = us @ (gu.T @ p)
    cd = ds @ (gd.T @ p)
    pick_u = cu.max() if game.control_mode == "max" else cu.min()
    pick_d = cd.min() if game.control_mode == "max" else cd.max()
    return pick_u + pick_d


@pytest.mark.parametrize("game", GAMES, ids=lambda g: g.name)
def test_hamiltonian_matches_brute_force(game):
    rng = np.random.default_rng(0)
    n = len(game.state_names)
    for _ in range(20):
        x = rng.uniform(-5, 5, n)
        p = rng.normal(size=n)
        ours = float(hamiltonian(game, [jnp.float32(v) for v in x], [jnp.float32(v) for v in p]))
        assert abs(ours - brute_hamiltonian(game, x, p)) < 2e-3 * (1 + abs(ours))


@pytest.mark.parametrize("game", GAMES, ids=lambda g: g.name)
def test_partial_bounds_hold_over_their_costate_box(game):
    """|dH/dp| at sampled costates never exceeds the local bound, nor the local the global."""
    rng = np.random.default_rng(1)
    n = len(game.state_names)

    def ham(p, x):
        return hamiltonian(game, list(x), list(p))

    grad = jax.jit(jax.vmap(jax.grad(ham), in_axes=(0, None)))
    for _ in range(30):
        x = jnp.asarray(rng.uniform(-5, 5, n), jnp.float32)
        centre = rng.normal(size=n)
        half = rng.uniform(0.01, 0.6, n)
        lo, hi = centre - half, centre + half
        local = np.array(local_partial_bounds(game, list(x), list(lo), list(hi)), float)
        glob = np.array([float(np.asarray(b)) for b in global_partial_bounds(game, list(x))])
        ps = jnp.asarray(rng.uniform(lo, hi, (400, n)), jnp.float32)
        sampled = np.abs(np.asarray(grad(ps, x))).max(0)
        assert np.all(sampled <= local + 1e-4)
        assert np.all(local <= glob + 1e-4)
