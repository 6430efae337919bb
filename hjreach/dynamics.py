"""The control-and-disturbance-affine game protocol and its closed-form Hamiltonian.

A game is dx/dt = f(x) + G_u(x) u + G_d(x) d with u in a control set and d in a disturbance
set; one player minimises the value, the other maximises it. States, costates and the entries
of f, G_u, G_d are passed as lists of arrays (one per component) that broadcast against each
other, so the same code evaluates a whole grid with broadcast axes or a batch of points, and a
constant entry (a Python 0 or 1) costs nothing after tracing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields, is_dataclass
from typing import ClassVar

import jax.numpy as jnp

from hjreach.plugins import path_of
from hjreach.sets import Ball, Box

_TINY = 1e-30


class ControlAffineGame:
    """Base class of a game; subclasses are frozen dataclasses of their parameters.

    Subclasses set `state_names`, `periodic` ({dim: period}) and `control_mode` ("min" when
    the control player wants to reach the target), and implement `drift`, `control_matrix`,
    `disturbance_matrix`, `control_set` and `disturbance_set`. `player_names` names the two
    players for `hjreach.policy`. The dynamics are time-invariant.
    """

    name: ClassVar[str] = ""
    state_names: ClassVar[tuple[str, ...]] = ()
    periodic: ClassVar[dict[int, float]] = {}
    control_mode: ClassVar[str] = "min"
    player_names: ClassVar[tuple[str, str]] = ("control", "disturbance")

    def drift(self, x: Sequence) -> list:
        return [0.0] * len(x)

    def control_matrix(self, x: Sequence) -> list[list]:
        raise NotImplementedError

    def disturbance_matrix(self, x: Sequence) -> list[list]:
        raise NotImplementedError

    @property
    def control_set(self) -> Box | Ball:
        raise NotImplementedError

    @property
    def disturbance_set(self) -> Box | Ball:
        raise NotImplementedError

    def default_target(self):
        raise NotImplementedError(f"{type(self).__name__} defines no default target")

    def partial_bounds(self, x: Sequence) -> list | None:
        """|dH/dp_i| bounded over every costate at the states x, for the global Lax-Friedrichs
        dissipation (`hjreach.dissipation`) and the CFL step; None (the default) takes the
        generic bound |f_i| + sum_j |G_ij| max|u_j|. A game overrides it where it knows a
        tighter one (a looser bound is safe but slower; a bound that is too tight is
        unstable)."""
        return None

    def to_config(self) -> dict:
        """The game's identity in a solution's config and cache key: its class (so two
        games that share a `name` never share an entry) and its parameters."""
        params = {f.name: getattr(self, f.name) for f in fields(self)} if is_dataclass(self) else {}
        return {"system": self.name, "class": path_of(type(self)), "params": params}

    @classmethod
    def default_grid(cls):
        raise NotImplementedError(f"{cls.__name__} defines no default grid")

    def players(self) -> list[tuple[str, list[list], Box | Ball, bool]]:
        """(name, matrix function, set, maximises) for the control and the disturbance."""
        control_max = self.control_mode == "max"
        return [
            (self.player_names[0], self.control_matrix, self.control_set, control_max),
            (self.player_names[1], self.disturbance_matrix, self.disturbance_set, not control_max),
        ]


def _dot(a, b):
    """a * b that stays a Python 0 when either factor is an exact zero."""
    if (isinstance(a, int | float) and a == 0) or (isinstance(b, int | float) and b == 0):
        return 0.0
    return a * b


def _sum(terms):
    out = 0.0
    for t in terms:
        if not (isinstance(t, int | float) and t == 0):
            out = t if isinstance(out, float) and out == 0 else out + t
    return out


def _transpose_apply(matrix: list[list], p: Sequence) -> list:
    """q = G^T p."""
    m = len(matrix[0])
    return [_sum(_dot(matrix[i][j], p[i]) for i in range(len(p))) for j in range(m)]


def _support(s: Box | Ball, q: list, maximise: bool):
    """max (or min) over u in s of q . u, in closed form."""
    if isinstance(s, Box):
        pick = jnp.maximum if maximise else jnp.minimum
        return _sum(
            pick(_dot(lo, qj), _dot(hi, qj)) if not isinstance(qj, float) else 0.0
            for lo, hi, qj in zip(s.lo, s.hi, q, strict=True)
        )
    norm = jnp.sqrt(_sum(_dot(qj, qj) for qj in q))
    linear = _sum(_dot(c, qj) for c, qj in zip(s.center, q, strict=True))
    return _sum([linear, (1.0 if maximise else -1.0) * s.radius * norm])


def hamiltonian(game: ControlAffineGame, x: Sequence, p: Sequence):
    """H(x, p) = p.f(x) + opt_u p.G_u u + opt_d p.G_d d."""
    terms = [_dot(pi, fi) for pi, fi in zip(p, game.drift(x), strict=True)]
    for _, matrix_fn, s, maximise in game.players():
        terms.append(_support(s, _transpose_apply(matrix_fn(x), p), maximise))
    return _sum(terms)


def optimal_inputs(game: ControlAffineGame, x: Sequence, p: Sequence, tie_tol: float = 1e-3):
    """The two players' optimal inputs for costate p, as lists of arrays per player.

    Bang-bang on Box sets. Tie rule: where a switching function |q_j| is below
    `tie_tol * |p|`, the component takes the value of its interval nearest zero (no effort
    where the value is indifferent); on a Ball the tie is |q| below that tolerance, giving the
    centre.
    """
    p_norm = jnp.sqrt(_sum(_dot(pi, pi) for pi in p))
    tol = tie_tol * p_norm
    out = []
    for _, matrix_fn, s, maximise in game.players():
        q = [qj + jnp.zeros_like(p_norm) for qj in _transpose_apply(matrix_fn(x), p)]
        if isinstance(s, Box):
            u = []
            for lo, hi, qj in zip(s.lo, s.hi, q, strict=True):
                up, down = (hi, lo) if maximise else (lo, hi)
                rest = min(max(0.0, lo), hi)
                u.append(jnp.where(qj > tol, up, jnp.where(qj < -tol, down, rest)))
        else:
            norm = jnp.sqrt(_sum(qj * qj for qj in q))
            scale = jnp.where(norm > tol, s.radius / jnp.maximum(norm, _TINY), 0.0)
            sign = 1.0 if maximise else -1.0
            u = [c + sign * scale * qj for c, qj in zip(s.center, q, strict=True)]
        out.append(u)
    return out
