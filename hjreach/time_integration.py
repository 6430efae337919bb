"""TVD Runge-Kutta in time-to-go with CFL-limited steps (Shu and Osher 1988).

Each stage is a convex combination of forward Euler steps, so an order keeps the spatial
scheme's total variation bound at the same CFL number; the step is set by the first stage's
speed bound and cut to land on the target time exactly.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

# RK2's straight-line form compiles badly (the first stage's update fused into the second
# stage's stencil reads, 2-4x slower per stage: 5-D medium 2.5 s -> 0.7 s looped); RK3's
# does not, and runs 10-35 % faster unrolled than looped (3-D high and very_high)
LOOPED_ORDERS = (2,)
#: the TVD Runge-Kutta stages of each order (Shu-Osher): stage k maps (u0, u_k, dt, L(u_k))
#: to u_(k+1)
STAGES = {
    1: (lambda u0, u, dt, r: u + dt * r,),
    2: (lambda u0, u, dt, r: u + dt * r, lambda u0, u, dt, r: (u0 + u + dt * r) / 2),
    3: (
        lambda u0, u, dt, r: u + dt * r,
        lambda u0, u, dt, r: 0.75 * u0 + 0.25 * (u + dt * r),
        lambda u0, u, dt, r: u0 / 3 + 2 / 3 * (u + dt * r),
    ),
}


def make_advance(rate, order: int, cfl: float, project=None):
    """advance(values, tau, tau_target, *aux) -> (values, tau_reached, steps), TVD-RK of
    `order` up to target, for rate(values) -> (dV/dtau, the speed the CFL number bounds).
    `project(values, tau, *aux)`, where given, is applied after every full step (the
    reach-avoid constraints, `hjreach.reach_avoid`), as hj_reachability's value postprocessor
    is."""
    # TVD-RK stage by stage, unrolled or (LOOPED_ORDERS) one stage per trip of a loop, where
    # the stencils then read a stored stage value; each stage keeps its own expression.
    combine = STAGES[order]

    def rk_step(tau, values, tau_target):
        remaining = tau_target - tau

        def stage(k, carry):
            u, dt, cfl_dt = carry
            r, speed = rate(u)
            first = k == 0
            cfl_dt = jnp.where(first, cfl / speed, cfl_dt)
            dt = jnp.where(first, jnp.minimum(cfl_dt, remaining), dt)
            if isinstance(k, int):  # unrolled
                new = combine[k](values, u, dt, r)
            else:
                # every stage's update, then a select: elementwise and fused into the rate's
                # last pass, where lax.switch's conditional cost a pass and copies of the
                # carry (3-D medium 4.65 -> 3.79 ns per point per step)
                new = combine[0](values, u, dt, r)
                for j in range(1, order):
                    new = jnp.where(k == j, combine[j](values, u, dt, r), new)
            return new, dt, cfl_dt

        zero = jnp.zeros((), values.dtype)
        if order in LOOPED_ORDERS:
            new, dt, cfl_dt = jax.lax.fori_loop(0, order, stage, (values, zero, zero))
        else:
            carry = (values, zero, zero)
            for k in range(order):
                carry = stage(k, carry)
            new, dt, cfl_dt = carry
        # An infinite or NaN speed bound gives no usable step: stop rather than spin.
        stuck = ~(cfl_dt > 0) | ~jnp.isfinite(cfl_dt)
        return jnp.where(cfl_dt >= remaining, tau_target, tau + dt), new, stuck

    @jax.jit
    def advance(values, tau, tau_target, *aux):
        """(values, tau reached, steps); tau reached < tau_target means the step broke down."""

        def body(carry):
            t, v, n, _ = carry
            t, v, stuck = rk_step(t, v, tau_target)
            if project is not None:
                v = project(v, t, *aux)
            return t, v, n + 1, stuck

        t, values, steps, _ = jax.lax.while_loop(
            lambda c: (c[0] < tau_target) & ~c[3], body, (tau, values, jnp.int32(0), False)
        )
        return values, t, steps

    return advance
