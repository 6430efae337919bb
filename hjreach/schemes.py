"""One-sided (upwind) first derivatives: first order, ENO2, WENO3, WENO5.

Each scheme maps `d`, where d(j) is the divided difference (phi[i+j+1] - phi[i+j]) / h aligned
with node i, to the left and right derivatives at every node. The left and right
reconstructions share their differences and second differences, so a fused kernel computes
those once per node.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax.numpy as jnp

WENO_EPS = 1e-6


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
    # ties go to the upwind stencil.
    dd_m, dd_0, dd_p = d(-1) - d(-2), d(0) - d(-1), d(1) - d(0)
    left = d(-1) + jnp.where(jnp.abs(dd_0) < jnp.abs(dd_m), dd_0, dd_m) / 2
    right = d(0) - jnp.where(jnp.abs(dd_p) < jnp.abs(dd_0), dd_p, dd_0) / 2
    return left, right


def _weno3(d):
    dm2, dm1, d0, d1 = d(-2), d(-1), d(0), d(1)
    s_m, s_0, s_p = (
        (x + WENO_EPS) ** 2 for x in ((dm1 - dm2) ** 2, (d0 - dm1) ** 2, (d1 - d0) ** 2)
    )
    centre = (dm1 + d0) / 2
    # Weights c_k / s_k over a common denominator: one division per side.
    a_l, b_l = s_0 / 3, 2 * s_m / 3
    left = (a_l * (3 * dm1 - dm2) / 2 + b_l * centre) / (a_l + b_l)
    a_r, b_r = 2 * s_p / 3, s_0 / 3
    right = (a_r * centre + b_r * (3 * d0 - d1) / 2) / (a_r + b_r)
    return left, right


def _weno5(d):
    v = {j: d(j) for j in range(-3, 3)}
    # Second differences e[j] = v[j-1] - 2 v[j] + v[j+1], shared by both sides.
    e = {j: v[j - 1] - 2 * v[j] + v[j + 1] for j in range(-2, 2)}

    def side(a, b, c, dd, ee, e_lo, e_mid, e_hi):
        # a..ee are the five differences in upwind order; e_* their second differences.
        s1 = 13 / 12 * e_lo**2 + 1 / 4 * (a - 4 * b + 3 * c) ** 2 + WENO_EPS
        s2 = 13 / 12 * e_mid**2 + 1 / 4 * (b - dd) ** 2 + WENO_EPS
        s3 = 13 / 12 * e_hi**2 + 1 / 4 * (3 * c - 4 * dd + ee) ** 2 + WENO_EPS
        p1 = a / 3 - 7 * b / 6 + 11 * c / 6
        p2 = -b / 6 + 5 * c / 6 + dd / 3
        p3 = c / 3 + 5 * dd / 6 - ee / 6
        # Weights c_k / s_k^2 over a common denominator: one division instead of four.
        q1, q2, q3 = s1 * s1, s2 * s2, s3 * s3
        w1, w2, w3 = 0.1 * q2 * q3, 0.6 * q1 * q3, 0.3 * q1 * q2
        return (w1 * p1 + w2 * p2 + w3 * p3) / (w1 + w2 + w3)

    left = side(v[-3], v[-2], v[-1], v[0], v[1], e[-2], e[-1], e[0])
    right = side(v[2], v[1], v[0], v[-1], v[-2], e[1], e[0], e[-1])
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
