"""The same games and grids in hj_reachability 0.7.0, the reference solver we compare against.

Imported only by benchmarks and tests: hj_reachability is a test extra, never a runtime need.
"""

from __future__ import annotations

import hj_reachability as hj
import jax.numpy as jnp
import numpy as np

import hjreach


class RelativeUnicycle(hj.ControlAndDisturbanceAffineDynamics):
    def __init__(self, game: hjreach.RelativeUnicycleGame):
        u, d = game.control_set, game.disturbance_set
        super().__init__(
            "min",
            "max",
            hj.sets.Box(jnp.array(u.lo), jnp.array(u.hi)),
            hj.sets.Box(jnp.array(d.lo), jnp.array(d.hi)),
        )

    def open_loop_dynamics(self, state, time):
        return jnp.zeros(3)

    def control_jacobian(self, state, time):
        px, py, _ = state
        return jnp.array([[-1.0, py], [0.0, -px], [0.0, -1.0]])

    def disturbance_jacobian(self, state, time):
        theta = state[2]
        return jnp.array([[jnp.cos(theta), 0.0], [jnp.sin(theta), 0.0], [0.0, 1.0]])


class Holonomic(hj.ControlAndDisturbanceAffineDynamics):
    def __init__(self, game: hjreach.HolonomicGame):
        super().__init__(
            "min",
            "max",
            hj.sets.Ball(jnp.zeros(2), game.pursuer_speed),
            hj.sets.Ball(jnp.zeros(2), game.evader_speed),
        )

    def open_loop_dynamics(self, state, time):
        return jnp.zeros(2)

    def control_jacobian(self, state, time):
        return -jnp.eye(2)

    def disturbance_jacobian(self, state, time):
        return jnp.eye(2)


class LaggedUnicycle(RelativeUnicycle):
    """The 5-D lagged game; its Lax-Friedrichs bounds are the game's own partial_bounds (the
    same numerics as hjreach, where hj_reachability's generic bound is looser)."""

    def __init__(self, game: hjreach.LaggedUnicycleGame):
        super().__init__(game)
        self.game = game

    def open_loop_dynamics(self, state, time):
        px, py, _, v, w = state
        k = 1.0 / self.game.tau
        return jnp.array([-v + w * py, -w * px, -w, -k * v, -k * w])

    def control_jacobian(self, state, time):
        k = 1.0 / self.game.tau
        return jnp.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [k, 0.0], [0.0, k]])

    def disturbance_jacobian(self, state, time):
        theta = state[2]
        return jnp.array(
            [[jnp.cos(theta), 0.0], [jnp.sin(theta), 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]]
        )

    def partial_max_magnitudes(self, state, time, value, grad_value_box):
        return jnp.stack(self.game.partial_bounds(list(state)))


class DubinsCar(hj.ControlAndDisturbanceAffineDynamics):
    def __init__(self, game: hjreach.DubinsCar):
        super().__init__(
            "min",
            "max",
            hj.sets.Box(jnp.array([-game.w_max]), jnp.array([game.w_max])),
            hj.sets.Ball(jnp.zeros(2), game.disturbance),
        )
        self.speed = game.speed

    def open_loop_dynamics(self, state, time):
        theta = state[2]
        return jnp.array([self.speed * jnp.cos(theta), self.speed * jnp.sin(theta), 0.0])

    def control_jacobian(self, state, time):
        return jnp.array([[0.0], [0.0], [1.0]])

    def disturbance_jacobian(self, state, time):
        return jnp.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])


def reference_dynamics(game):
    if isinstance(game, hjreach.DubinsCar):
        return DubinsCar(game)
    if isinstance(game, hjreach.LaggedUnicycleGame):
        return LaggedUnicycle(game)
    if isinstance(game, hjreach.RelativeUnicycleGame):
        return RelativeUnicycle(game)
    if isinstance(game, hjreach.HolonomicGame):
        return Holonomic(game)
    raise TypeError(f"no hj_reachability twin for {type(game).__name__}")


def reference_grid(grid: hjreach.Grid):
    box = hj.sets.Box(np.array(grid.lo), np.array(grid.hi))
    kinds = {
        "extrapolate": hj.boundary_conditions.extrapolate,
        "extrapolate_away_from_zero": hj.boundary_conditions.extrapolate_away_from_zero,
    }
    bcs = tuple(
        hj.boundary_conditions.periodic if p else kinds[grid.boundary_of(i)]
        for i, p in enumerate(grid.periodic)
    )
    return hj.Grid.from_lattice_parameters_and_boundary_conditions(box, grid.shape, bcs)


def reference_settings(accuracy: str, mode: str = "tube", value_postprocessor=None):
    post = hj.solver.backwards_reachable_tube if mode == "tube" else hj.solver.identity
    extra = {} if value_postprocessor is None else {"value_postprocessor": value_postprocessor}
    return hj.SolverSettings.with_accuracy(accuracy, hamiltonian_postprocessor=post, **extra)


def reach_avoid_postprocessor(hgrid, target, avoid):
    """hj_reachability's way to hold a value to a target and out of an avoid set: a value
    postprocessor V <- max(min(V, l), -a) after every step, at the step's time (hj time runs
    backwards from 0, so the time-to-go is -t); static sets evaluated once."""
    states = np.asarray(hgrid.states, np.float64)

    def field(shape, sign):
        if shape is None:
            return None
        if not shape.moving:
            static = jnp.asarray(sign * shape.signed_distance(states), jnp.float32)
            return lambda t: static
        cols = [hgrid.states[..., i] for i in range(hgrid.ndim)]
        return lambda t: sign * shape._sdf(cols, -t, jnp)

    target_at, floor_at = field(target, 1.0), field(avoid, -1.0)

    def post(t, v):
        v = jnp.minimum(v, target_at(t))
        return v if floor_at is None else jnp.maximum(v, floor_at(t))

    return post


def reference_solve(
    game,
    grid: hjreach.Grid,
    times,
    accuracy: str,
    mode: str = "tube",
    perturbation: float = 0.0,
    target=None,
    avoid=None,
):
    """hj_reachability's values at the time-to-go in `times`, shape (len(times), *grid.shape).

    `perturbation` scales the initial values by 1 + perturbation * N(0, 1) (seed 0): the
    float32 round-off floor of a long solve is the reference's disagreement with itself.
    `target` (default the game's) and `avoid`: with an avoid set or a moving target, the
    reach-avoid solve through hj_reachability's value postprocessor."""
    hgrid = reference_grid(grid)
    target = game.default_target() if target is None else target
    states = np.asarray(hgrid.states, np.float64)
    values0 = target.signed_distance(states)
    post = None
    if avoid is not None or target.moving:
        post = reach_avoid_postprocessor(hgrid, target, avoid)
        if avoid is not None:
            values0 = np.maximum(values0, -avoid.signed_distance(states))
    if perturbation:
        noise = np.random.default_rng(0).standard_normal(values0.shape)
        values0 = values0 * (1 + perturbation * noise)
    values0 = jnp.asarray(values0, jnp.float32)
    out = hj.solve(
        reference_settings(accuracy, mode, post),
        reference_dynamics(game),
        hgrid,
        -jnp.asarray(times, jnp.float32),
        values0,
        progress_bar=False,
    )
    return np.asarray(out.block_until_ready())
