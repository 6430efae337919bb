"""The control-and-disturbance-affine game protocol and its closed-form Hamiltonian.

A game is dx/dt = f(x) + G_u(x) u + G_d(x) d with u in a control set and d in a disturbance
set; one player minimises the value, the other maximises it. States, costates and the entries
of f, G_u, G_d are passed as lists of arrays (one per component) that broadcast against each
other, so the same code evaluates a whole grid with broadcast axes or a batch of points, and a
constant entry (a Python 0 or 1) costs nothing after tracing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from typing import ClassVar

import jax.numpy as jnp

from hjreach.plugins import load, path_of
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
        dissipation and the CFL step; None (the default) takes the generic bound
        |f_i| + sum_j |G_ij| max|u_j|. A game overrides it where it knows a tighter one (a
        looser bound is safe but slower; a bound that is too tight is unstable)."""
        return None

    def to_config(self) -> dict:
        """The game's identity in a solution's config and cache key: its class (so two
        games that share a `name` never share an entry) and its parameters."""
        params = {f.name: getattr(self, f.name) for f in fields(self)} if _is_dc(self) else {}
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


def _is_dc(obj) -> bool:
    return hasattr(obj, "__dataclass_fields__")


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


SYSTEMS: dict[str, type] = {}


def register_system(cls):
    """Register a game class under its `name`; a second class under a taken name is an error
    (re-running the same module's definition, as a reload does, replaces it)."""
    name = cls.name
    if not isinstance(name, str) or not name or ":" in name:
        raise ValueError(f"{cls.__qualname__}.name must be a non-empty string without ':'")
    old = SYSTEMS.get(name)
    if old is not None and path_of(old) != path_of(cls):
        raise ValueError(
            f"system name {name!r} is taken by {path_of(old)}; give {path_of(cls)} another name"
        )
    SYSTEMS[name] = cls
    return cls


def system_class(name: str, imported_only: bool = False) -> type:
    """A registered system's class by name, or a game class by "package.module:Class"
    (imported unless imported_only)."""
    if ":" in name:
        cls = load(name, "system", imported_only)
        if not (isinstance(cls, type) and issubclass(cls, ControlAffineGame) and _is_dc(cls)):
            raise ValueError(f"system {name!r} is not a ControlAffineGame dataclass")
        return cls
    if name not in SYSTEMS:
        raise ValueError(
            f"unknown system {name!r}; known: {', '.join(sorted(SYSTEMS))} "
            "(or 'package.module:Class')"
        )
    return SYSTEMS[name]


def system_from_config(config: dict) -> ControlAffineGame:
    """The game a solution's config describes. Its class is found by "class" where given
    (a user's game only if its module is already imported: reading a file runs no code),
    else by registered name (configs from before classes were recorded)."""
    name = config.get("system")
    path = config.get("class")
    if path is not None:
        registered = SYSTEMS.get(name)
        if registered is not None and path_of(registered) == path:
            cls = registered
        else:
            cls = system_class(path, imported_only=True)
    else:
        cls = system_class(str(name))
    return make_system(cls, config.get("params", {}))


def make_system(cls: type, params: dict) -> ControlAffineGame:
    """cls(**params), with unknown parameter names reported by name."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {', '.join(map(repr, unknown))} for system {cls.name!r} "
            f"({path_of(cls)}); known: {', '.join(sorted(known)) or 'none'}"
        )
    return cls(**params)
