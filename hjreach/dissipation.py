"""Lax-Friedrichs dissipation: the numerical Hamiltonian of the one-sided derivatives p-, p+,

    H(x, (p- + p+)/2) + sum_i alpha_i (p+_i - p-_i) / 2,

is monotone where alpha_i bounds |dH/dp_i| over the costates between p- and p+ (Osher and
Shu 1991). The dissipations differ in the costate box the bound is taken over:

    global       every costate, state by state (hj_reachability's): fixed for the solve;
    local        the node's [min, max] of (p-_i, p+_i) in the derivative's own dimension,
                 the grid's in the others;
    local_local  the node's [min, max] of (p-_j, p+_j) in every dimension.

A looser box is safe but smears the front and takes smaller CFL steps. The bounds come from
interval arithmetic on the closed-form Hamiltonian (`hjreach.dynamics`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import jax.numpy as jnp

from hjreach.dynamics import _TINY, ControlAffineGame, _dot, _sum, hamiltonian
from hjreach.sets import Box


def global_partial_bounds(game: ControlAffineGame, x: Sequence) -> list:
    """|dH/dp_i| bounded over every costate: the game's own partial_bounds, else
    |f_i| + sum_j |G_ij| max|u_j| (Mitchell eq. 25)."""
    own = game.partial_bounds(x)
    if own is not None:
        return own
    bounds = [jnp.abs(fi) if not isinstance(fi, float) else abs(fi) for fi in game.drift(x)]
    for _, matrix_fn, s, _ in game.players():
        g = matrix_fn(x)
        for i in range(len(x)):
            bounds[i] = _sum(
                [bounds[i]] + [_dot(_abs(g[i][j]), mag) for j, mag in enumerate(s.max_magnitudes)]
            )
    return bounds


def _abs(a):
    return abs(a) if isinstance(a, int | float) else jnp.abs(a)


def _interval_scale(g, lo, hi):
    """The interval g * [lo, hi]."""
    if isinstance(g, int | float):
        return (g * lo, g * hi) if g >= 0 else (g * hi, g * lo)
    a, b = g * lo, g * hi
    return jnp.minimum(a, b), jnp.maximum(a, b)


def local_partial_bounds(game: ControlAffineGame, x: Sequence, p_lo: Sequence, p_hi: Sequence):
    """|dH/dp_i| bounded over the costate box [p_lo, p_hi], by interval arithmetic.

    dH/dp = f + G_u u*(p) + G_d d*(p): on a box where the switching function of a Box component
    keeps its sign, that component is fixed at one end; a Ball's optimum u = c +- r q/|q| is
    bounded through the range of q/|q| over the box of q = G^T p.
    """
    n = len(x)
    lo = [fi for fi in game.drift(x)]
    hi = list(lo)
    for _, matrix_fn, s, maximise in game.players():
        g = matrix_fn(x)
        m = len(g[0])
        q_lo, q_hi = [], []
        for j in range(m):
            parts = [_interval_scale(g[i][j], p_lo[i], p_hi[i]) for i in range(n)]
            q_lo.append(_sum(a for a, _ in parts))
            q_hi.append(_sum(b for _, b in parts))
        if isinstance(s, Box):
            c_lo, c_hi = [], []
            for j in range(m):
                top, bottom = (s.hi[j], s.lo[j]) if maximise else (s.lo[j], s.hi[j])
                # q > 0 everywhere on the box: the player sits at `top`; q < 0: at `bottom`.
                c_lo.append(jnp.where(q_lo[j] > 0, top, jnp.where(q_hi[j] < 0, bottom, s.lo[j])))
                c_hi.append(jnp.where(q_lo[j] > 0, top, jnp.where(q_hi[j] < 0, bottom, s.hi[j])))
        else:
            u_lo, u_hi = _unit_vector_ranges(q_lo, q_hi)
            sign = s.radius if maximise else -s.radius
            c_lo, c_hi = [], []
            for j in range(m):
                a, b = s.center[j] + sign * u_lo[j], s.center[j] + sign * u_hi[j]
                c_lo.append(jnp.minimum(a, b))
                c_hi.append(jnp.maximum(a, b))
        for i in range(n):
            for j in range(m):
                if isinstance(g[i][j], int | float) and g[i][j] == 0:
                    continue
                a, b = _interval_scale(g[i][j], c_lo[j], c_hi[j])
                lo[i], hi[i] = _sum([lo[i], a]), _sum([hi[i], b])
    return [jnp.maximum(_abs(a), _abs(b)) for a, b in zip(lo, hi, strict=True)]


def _unit_vector_ranges(q_lo: list, q_hi: list):
    """Componentwise range of q/|q| over the box q_lo <= q <= q_hi."""
    sq_min = [
        jnp.where((a <= 0) & (b >= 0), 0.0, jnp.minimum(a * a, b * b))
        for a, b in zip(q_lo, q_hi, strict=True)
    ]
    sq_max = [jnp.maximum(a * a, b * b) for a, b in zip(q_lo, q_hi, strict=True)]
    r_min_all, r_max_all = _sum(sq_min), _sum(sq_max)
    u_lo, u_hi = [], []
    for k, (a, b) in enumerate(zip(q_lo, q_hi, strict=True)):
        rest_min, rest_max = r_min_all - sq_min[k], r_max_all - sq_max[k]
        rest_min = jnp.maximum(rest_min, 0.0)
        # q_k / sqrt(q_k^2 + R) rises with q_k; a larger R pulls it toward zero.
        r_for_hi = jnp.where(b > 0, rest_min, rest_max)
        r_for_lo = jnp.where(a > 0, rest_max, rest_min)
        u_hi.append(b / jnp.sqrt(b * b + r_for_hi + _TINY))
        u_lo.append(a / jnp.sqrt(a * a + r_for_lo + _TINY))
    return u_lo, u_hi


def _between(left, right):
    """The node's costate box: [min, max] of the one-sided derivatives in each dimension."""
    lo = [jnp.minimum(a, b) for a, b in zip(left, right, strict=True)]
    hi = [jnp.maximum(a, b) for a, b in zip(left, right, strict=True)]
    return lo, hi


def _global(game, x):
    alpha = global_partial_bounds(game, x)
    return lambda left, right: alpha


def _local(game, x):
    def alpha(left, right):
        lo, hi = _between(left, right)
        g_lo = [jnp.min(a) for a in lo]
        g_hi = [jnp.max(b) for b in hi]
        n = len(lo)
        return [
            local_partial_bounds(
                game,
                x,
                [lo[j] if j == i else g_lo[j] for j in range(n)],
                [hi[j] if j == i else g_hi[j] for j in range(n)],
            )[i]
            for i in range(n)
        ]

    return alpha


def _local_local(game, x):
    return lambda left, right: local_partial_bounds(game, x, *_between(left, right))


@dataclass(frozen=True)
class Dissipation:
    name: str
    #: (game, x) -> alpha(left, right), the coefficient of each dimension on the states x
    coefficients: Callable
    #: alpha depends on the states only, so the CFL step is fixed too
    fixed: bool


DISSIPATIONS = {
    d.name: d
    for d in (
        Dissipation("global", _global, True),
        Dissipation("local", _local, False),
        Dissipation("local_local", _local_local, False),
    )
}


def get_dissipation(name: str) -> Dissipation:
    if name not in DISSIPATIONS:
        raise ValueError(f"dissipation {name!r} is not one of {tuple(DISSIPATIONS)}")
    return DISSIPATIONS[name]


def lax_friedrichs(game: ControlAffineGame, x: Sequence, left, right, coefficients: Callable):
    """(the numerical Hamiltonian, alpha) at the states x of the one-sided derivatives left
    and right (one per dimension), alpha = coefficients(left, right) from one of the
    DISSIPATIONS."""
    p_mid = [(a + b) / 2 for a, b in zip(left, right, strict=True)]
    alpha = coefficients(left, right)
    ham = hamiltonian(game, x, p_mid)
    for a, l, r in zip(alpha, left, right, strict=True):
        ham = ham + a * (r - l) / 2
    return ham, alpha
