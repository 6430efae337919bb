"""One-sided (upwind) first derivatives: first order, ENO2, WENO3, WENO5.

Each scheme maps `d`, where d(j) is the divided difference (phi[i+j+1] - phi[i+j]) / h aligned
with node i, to the left and right derivatives at every node.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp

WENO_EPS = 1e-6


class Differences:
    """Divided differences of a padded array along one axis (`Grid.padded_differences`),
    aligned with the nodes.

    d(j) is (phi[i+j+1] - phi[i+j]) / h on nodes 0..n-1; d(j, 1) on nodes 0..n, and
    head / tail cut such an (n+1)-node array to nodes 0..n-1 / 1..n.
    """

    def __init__(self, diffs, axis: int, width: int):
        self.diffs = diffs  # n + 2 width - 1 divided differences along `axis`
        self.axis, self.k = axis, width
        self.n = diffs.shape[axis] - 2 * width + 1

    def __call__(self, j: int, extra: int = 0):
        start = self.k + j
        return jax.lax.slice_in_dim(self.diffs, start, start + self.n + extra, 1, self.axis)

    def head(self, x):
        return jax.lax.slice_in_dim(x, 0, self.n, 1, self.axis)

    def tail(self, x):
        return jax.lax.slice_in_dim(x, 1, self.n + 1, 1, self.axis)


@dataclass(frozen=True)
class Scheme:
    name: str
    width: int  # ghost cells needed on each side
    order: int
    derivatives: Callable


def _first_order(d):
    return d(-1), d(0)


def _eno2(d):
    # Second differences on either side choose the smoother of two parabolic stencils;
    # ties go to the upwind stencil. The right derivative at node i makes the left one's
    # choice at node i + 1, so the choice is made once on n + 1 nodes and read at two offsets.
    v = {j: d(j, 1) for j in (-2, -1, 0)}
    dd_m, dd_0 = v[-1] - v[-2], v[0] - v[-1]
    half = jnp.where(jnp.abs(dd_0) < jnp.abs(dd_m), dd_0, dd_m) / 2
    return d(-1) + d.head(half), d(0) - d.tail(half)


def _weno3(d):
    dm2, dm1, d0, d1 = d(-2), d(-1), d(0), d(1)
    s_m, s_0, s_p = (
        (x + WENO_EPS) ** 2 for x in ((dm1 - dm2) ** 2, (d0 - dm1) ** 2, (d1 - d0) ** 2)
    )
    centre = (dm1 + d0) / 2
    # Weights c_k / s_k over a common denominator: one division per side.
    # (The common factor 1/3 of the linear weights cancels.)
    a_l, b_l = s_0, 2 * s_m
    left = (a_l * (3 * dm1 - dm2) * 0.5 + b_l * centre) / (a_l + b_l)
    a_r, b_r = 2 * s_p, s_0
    right = (a_r * centre + b_r * (3 * d0 - d1) * 0.5) / (a_r + b_r)
    return left, right


def _weno5(d):
    # Jiang-Shu smoothness indicators belong to a stencil, not to a side: the right derivative
    # at node i weighs the same three stencils as the left derivative at node i + 1. So the
    # indicators (and the products that weight them) are formed once on n + 1 nodes and read
    # at two offsets. `d(j, extra=1)` gives the differences on nodes 0..n.
    v = {j: d(j, 1) for j in range(-3, 2)}
    e = {j: v[j - 1] - 2 * v[j] + v[j + 1] for j in range(-2, 1)}
    c13 = 13 / 12
    q0 = (c13 * e[-2] ** 2 + 0.25 * (v[-3] - 4 * v[-2] + 3 * v[-1]) ** 2 + WENO_EPS) ** 2
    q1 = (c13 * e[-1] ** 2 + 0.25 * (v[-2] - v[0]) ** 2 + WENO_EPS) ** 2
    q2 = (c13 * e[0] ** 2 + 0.25 * (3 * v[-1] - 4 * v[0] + v[1]) ** 2 + WENO_EPS) ** 2
    # Weights c_k / q_k over the common denominator q0 q1 q2: one division per side.
    w0, w1, w2 = q1 * q2, q0 * q2, q0 * q1

    here, next_ = d.head, d.tail
    # Candidate stencils, times 6 (the 1/6 cancels in the weighted mean's final division,
    # which also keeps constant divisions out of the kernel).
    a0 = here(2 * v[-3] - 7 * v[-2] + 11 * v[-1])
    a1 = here(-v[-2] + 5 * v[-1] + 2 * v[0])
    a2 = here(2 * v[-1] + 5 * v[0] - v[1])
    a3 = 11 * d(0) - 7 * d(1) + 2 * d(2)
    l0, l1, l2 = 0.1 * here(w0), 0.6 * here(w1), 0.3 * here(w2)
    r0, r1, r2 = 0.3 * next_(w0), 0.6 * next_(w1), 0.1 * next_(w2)
    left = (l0 * a0 + l1 * a1 + l2 * a2) / (6 * (l0 + l1 + l2))
    right = (r0 * a1 + r1 * a2 + r2 * a3) / (6 * (r0 + r1 + r2))
    return left, right


SCHEMES = {
    s.name: s
    for s in (
        Scheme("first_order", 1, 1, _first_order),
        Scheme("eno2", 2, 2, _eno2),
        Scheme("weno3", 2, 3, _weno3),
        Scheme("weno5", 3, 5, _weno5),
    )
}


def get_scheme(name: str) -> Scheme:
    if name not in SCHEMES:
        raise ValueError(f"unknown scheme {name!r}; known: {', '.join(SCHEMES)}")
    return SCHEMES[name]
