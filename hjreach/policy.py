"""Game-optimal controls from the gradient of a solved value tube.

`GamePolicy` keeps the value tube and its central-difference gradient on the JAX device once
(the gradient in one numpy array with the fused backend, which reads it); each call
interpolates (multilinear in space, linear in time-to-go) at a batch of states and applies the
closed-form optimum of `hjreach.dynamics.optimal_inputs`. Inputs may be numpy arrays, JAX arrays
or torch tensors; torch tensors cross by DLPack (no copy on the CPU) and the result comes back
as a tensor of the same device kind.
"""

from __future__ import annotations

import json
import sys

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from hjreach.dynamics import optimal_inputs
from hjreach.grid import Grid
from hjreach.registry import system_from_config
from hjreach.sets import Box
from hjreach.solver import time_to_reach


class GamePolicy:
    """Optimal inputs of both players.

    With `time_optimal=True` (default) the costate at a state already inside the tube is
    grad V at the state's own time-to-capture T(x) <= tau rather than at tau: there the state
    lies on the zero level set, grad V is parallel to grad T, and the inputs are those of the
    minimum-time game (the pursuer captures as early as the worst evader allows). Deep inside
    the tube grad V(., tau) is nearly flat and its direction is round-off. Outside the tube
    both choices coincide.

    With `hold` (seconds an input is held, e.g. a 5 Hz world's 0.2 s) each bang-bang Box
    component checks whether its switching function q_j changes sign within the hold: the
    state is moved by that component's own effect, G[:, j] (u_j - rest_j) * hold, and q_j is
    evaluated there. If the sign flips, the component takes the secant root, the input that
    lands on the switching surface, instead of overshooting it and chattering across it.

    `fast` (default) evaluates the held check of all components in one gather; False keeps one
    gather per component (the reference; the controls are the same, tests/test_hj_policy.py).

    `backend`: "jax" (any game), "fused" (hjreach.fused, a compiled per-query loop for
    `RelativeUnicycleGame`, about 3x faster on a CPU; needs numba) or "auto" (default: fused
    where it applies, else jax). The two agree to float32 round-off (tests/test_hj_policy.py).
    Inside jax.jit or vmap (traced inputs) the JAX path is taken whatever the backend.

    `slices` (indices into time_to_go, the first and last included; default all): the slices
    the controls and `value` read, to bound memory where the grid is large (the value and its
    gradient, n + 1 arrays of the grid per slice); `time_to_capture` reads every slice.
    """

    def __init__(
        self,
        solution: xr.Dataset,
        tie_tol: float = 1e-3,
        time_optimal: bool = True,
        hold: float | None = None,
        fast: bool = True,
        backend: str = "auto",
        slices=None,
    ):
        config = json.loads(solution.attrs["config"])
        self.game = system_from_config(config["game"])
        self.grid = Grid.from_config(config["grid"])
        self.tie_tol = float(tie_tol)
        self.time_optimal = bool(time_optimal)
        if hold is not None and not hold > 0:
            raise ValueError(f"hold must be None or > 0 seconds, got {hold}")
        self.hold = hold
        self.fast = bool(fast)
        ttr = time_to_reach(solution).values
        if slices is not None:
            slices = sorted({int(i) for i in slices})
            last = solution.sizes["time_to_go"] - 1
            if not slices or slices[0] != 0 or slices[-1] != last:
                raise ValueError(f"slices must include the first (0) and the last ({last})")
            solution = solution.isel(time_to_go=slices)
        self.times = jnp.asarray(solution["time_to_go"].values, jnp.float32)
        self.horizon = float(self.times[-1])
        self.values = jnp.asarray(solution["value"].values, jnp.float32)
        self.gradients = jax.vmap(self.grid.central_gradient)(self.values)
        # Interpolating +inf would poison neighbours; a finite stand-in past the horizon maps back.
        self._ttr_table = jnp.asarray(np.where(np.isfinite(ttr), ttr, 2 * self.horizon))
        self._controls = jax.jit(self._controls_impl, static_argnames="only")
        self._value = jax.jit(self._value_impl)
        self._ttr = jax.jit(self._ttr_impl)
        roles = dict(zip(self.game.player_names, (0, 1), strict=True))
        self._roles = roles
        self._fused = _fused_kernel(self, backend)
        if self._fused is not None:  # one copy of the gradient tube: the kernel's
            self.gradients = self._fused.grads.reshape(self.gradients.shape)

    @property
    def backend(self) -> str:
        return "jax" if self._fused is None else "fused"

    @property
    def fused(self):
        """The hjreach.fused.UnicycleKernel of the fused backend; None on the JAX backend."""
        return self._fused

    # -- public API ----------------------------------------------------------------------------
    def controls(self, states, time_to_go):
        """Both players' optimal inputs, each (..., m), at states (..., n)."""
        if self._fused is not None and not _traced(states, time_to_go):
            return self._fused_controls(states, time_to_go, 2)
        x, like = _to_jax(states)
        tau = jnp.broadcast_to(_to_jax(time_to_go)[0], x.shape[:-1])
        u, d = self._controls(self.gradients, self._ttr_table, self.times, x, tau)
        return _like(u, like), _like(d, like)

    def _one(self, role: int, states, time_to_go):
        if self._fused is not None and not _traced(states, time_to_go):
            return self._fused_controls(states, time_to_go, role)[role]
        x, like = _to_jax(states)
        tau = jnp.broadcast_to(_to_jax(time_to_go)[0], x.shape[:-1])
        out = self._controls(self.gradients, self._ttr_table, self.times, x, tau, only=role)
        return _like(out[role], like)

    def act(self, player: str, states, time_to_go):
        if player not in self._roles:
            raise ValueError(f"unknown player {player!r}; this game has {list(self._roles)}")
        return self._one(self._roles[player], states, time_to_go)

    def pursuer(self, states, time_to_go):
        return self.act("pursuer", states, time_to_go)

    def evader(self, states, time_to_go):
        return self.act("evader", states, time_to_go)

    def value(self, states, time_to_go):
        x, like = _to_jax(states)
        tau = jnp.broadcast_to(_to_jax(time_to_go)[0], x.shape[:-1])
        return _like(self._value(self.values, self.times, x, tau), like)

    def time_to_capture(self, states):
        """Interpolated earliest time-to-go at which the state is in the tube; inf if never."""
        x, like = _to_jax(states)
        return _like(self._ttr(self._ttr_table, x), like)

    def contains(self, states):
        x, like = _to_jax(states)
        return _like(self.grid.contains(x), like)

    def _fused_controls(self, states, time_to_go, want: int):
        x, like = _to_numpy(states)
        tau, _ = _to_numpy(time_to_go)
        shape = x.shape[:-1]
        u, d = self._fused(x.reshape(-1, x.shape[-1]), np.broadcast_to(tau, shape).ravel(), want)
        return tuple(_numpy_like(a.reshape(shape + a.shape[-1:]), like) for a in (u, d))

    # -- jitted kernels ----------------------------------------------------------------------------
    def _time_weights(self, times, tau):
        tau = jnp.clip(tau, 0.0, times[-1])
        i1 = jnp.clip(jnp.searchsorted(times, tau, side="left"), 1, times.shape[0] - 1)
        i0 = i1 - 1
        w1 = (tau - times[i0]) / (times[i1] - times[i0])
        return i0, i1, w1

    def _interp_in_time(self, table, times, x, tau):
        """Linear in time-to-go, multilinear in space: one gather of 2 * 2^n table rows."""
        i0, i1, w1 = self._time_weights(times, tau)
        flat, weight = self.grid.corners(x)
        size = self.grid.size
        rows = jnp.concatenate([i0[..., None] * size + flat, i1[..., None] * size + flat], -1)
        w = jnp.concatenate([(1 - w1)[..., None] * weight, w1[..., None] * weight], -1)
        trailing = table.shape[1 + self.grid.ndim :]
        flat_table = table.reshape((-1,) + trailing)
        w = w.reshape(w.shape + (1,) * len(trailing))
        return jnp.sum(w * flat_table[rows], axis=x.ndim - 1)

    def _value_impl(self, values, times, x, tau):
        return self._interp_in_time(values, times, x, tau)

    def _costate(self, gradients, ttr_table, times, x, tau):
        """grad V components at x, and the time-to-go they were taken at."""
        if self.time_optimal:
            tau = jnp.minimum(tau, self.grid.interpolate(ttr_table, x))
        p = self._interp_in_time(gradients, times, x, tau)
        return [p[..., i] for i in range(p.shape[-1])], tau

    def _controls_impl(self, gradients, ttr_table, times, x, tau, only=None):
        comps = [x[..., i] for i in range(x.shape[-1])]
        costate, tau = self._costate(gradients, ttr_table, times, x, tau)
        inputs = optimal_inputs(self.game, comps, costate, self.tie_tol)
        shape = x.shape[:-1]
        if self.hold is not None:
            players = self.game.players()
            inputs = [
                self._land_on_switch(
                    u, players[role][1], players[role][2], comps, costate, gradients, times, tau
                )
                if isinstance(players[role][2], Box) and only in (None, role)
                else u
                for role, u in enumerate(inputs)
            ]
        return tuple(jnp.stack([jnp.broadcast_to(c, shape) for c in u], -1) for u in inputs)

    def _land_on_switch(self, u, matrix_fn, box, comps, costate, gradients, times, tau):
        # The moved state keeps the costate's time-to-go: it is one hold away. With `fast` the
        # moved states of all components are interpolated in one gather (the same rows and
        # weights, so the same numbers): XLA runs the per-component gathers of the plain path
        # concurrently, and two gathers over a 300 MB table fighting for two cores cost
        # 1.5-2x one gather of both.
        if not self.fast:
            return self._land_on_switch_each(
                u, matrix_fn, box, comps, costate, gradients, times, tau
            )
        g = matrix_fn(comps)
        shape = comps[0].shape
        rests, qs, moved = [], [], []
        for j, (lo, hi) in enumerate(zip(box.lo, box.hi, strict=True)):
            rest = min(max(0.0, lo), hi)
            col = [g[i][j] for i in range(len(comps))]
            rests.append(rest)
            qs.append(sum(c * p for c, p in zip(col, costate, strict=True)))
            m = jnp.stack(
                [
                    jnp.broadcast_to(xi + self.hold * c * (u[j] - rest), shape)
                    for xi, c in zip(comps, col, strict=True)
                ],
                -1,
            )
            moved.append(self._wrap(m))
        moved = jnp.stack(moved, -2)  # (..., m, n)
        p2_all = self._interp_in_time(gradients, times, moved, tau[..., None])
        out = []
        for j, (rest, q) in enumerate(zip(rests, qs, strict=True)):
            m = moved[..., j, :]
            p2 = [p2_all[..., j, i] for i in range(p2_all.shape[-1])]
            out.append(_land(q, _switching(matrix_fn, m, j, p2), u[j], rest))
        return out

    def _land_on_switch_each(self, u, matrix_fn, box, comps, costate, gradients, times, tau):
        """The reference: one interpolation per component."""
        g = matrix_fn(comps)
        out = []
        for j, (lo, hi) in enumerate(zip(box.lo, box.hi, strict=True)):
            rest = min(max(0.0, lo), hi)
            col = [g[i][j] for i in range(len(comps))]
            q = sum(c * p for c, p in zip(col, costate, strict=True))
            moved = jnp.stack(
                [xi + self.hold * c * (u[j] - rest) for xi, c in zip(comps, col, strict=True)], -1
            )
            moved = self._wrap(moved)
            p2 = self._interp_in_time(gradients, times, moved, tau)
            p2 = [p2[..., i] for i in range(p2.shape[-1])]
            out.append(_land(q, _switching(matrix_fn, moved, j, p2), u[j], rest))
        return out

    def _wrap(self, x):
        cols = []
        for i in range(x.shape[-1]):
            c = x[..., i]
            if self.grid.periodic[i]:
                period = self.grid.hi[i] - self.grid.lo[i]
                c = jnp.mod(c - self.grid.lo[i], period) + self.grid.lo[i]
            cols.append(c)
        return jnp.stack(cols, -1)

    def _ttr_impl(self, table, x):
        t = self.grid.interpolate(table, x)
        return jnp.where(t > self.horizon, jnp.inf, t)


def _switching(matrix_fn, x, j: int, p: list):
    """Component j's switching function G[:, j](x) . p at states x (..., n)."""
    col = [row[j] for row in matrix_fn([x[..., i] for i in range(x.shape[-1])])]
    return sum(c * pi for c, pi in zip(col, p, strict=True))


def _land(q, q2, u, rest):
    """u, or the secant root where the switching function changes sign within the hold."""
    crossed = q * q2 < 0
    frac = jnp.clip(q / jnp.where(crossed, q - q2, 1.0), 0.0, 1.0)
    return jnp.where(crossed, rest + (u - rest) * frac, u)


def _fused_kernel(policy: GamePolicy, backend: str):
    if backend not in ("auto", "jax", "fused"):
        raise ValueError(f"backend must be 'auto', 'jax' or 'fused', got {backend!r}")
    if backend == "jax":
        return None
    from hjreach import fused

    why = fused.unsupported(policy.game, policy.grid)
    if why is None:
        return fused.UnicycleKernel(policy)
    if backend == "fused":
        raise ValueError(f"backend 'fused' does not apply: {why}")
    return None


def _traced(*xs) -> bool:
    return any(isinstance(x, jax.core.Tracer) for x in xs)


def _to_numpy(x):
    """(float32 numpy array, kind) without a copy for CPU tensors and arrays."""
    module = type(x).__module__.split(".")[0]
    if module == "torch":
        t = x.detach().to(sys.modules["torch"].float32)
        return t.cpu().numpy(), ("torch", t.device)
    return np.asarray(x, np.float32), ("jax" if isinstance(x, jax.Array) else "numpy", None)


def _numpy_like(y: np.ndarray, like):
    kind, device = like
    if kind == "torch":
        return sys.modules["torch"].from_numpy(y).to(device)
    if kind == "jax":
        return jnp.asarray(y)
    return y


def _to_jax(x):
    """(jax array, kind) where kind remembers how to hand results back."""
    module = type(x).__module__.split(".")[0]
    if module == "torch":
        torch = sys.modules["torch"]
        t = x.detach().to(torch.float32).contiguous()
        if t.device.type == "cpu":
            return jax.dlpack.from_dlpack(t), ("torch", t.device)
        return jnp.asarray(t.cpu().numpy()), ("torch", t.device)
    if isinstance(x, jax.Array):
        return x.astype(jnp.float32), ("jax", None)
    return jnp.asarray(np.asarray(x, np.float32)), ("numpy", None)


def _like(y, like):
    kind, device = like
    if kind == "torch":
        torch = sys.modules["torch"]
        out = torch.from_dlpack(y) if y.dtype != jnp.bool_ else torch.from_numpy(np.asarray(y))
        return out.to(device)
    if kind == "jax":
        return y
    return np.asarray(y)


__all__ = ["GamePolicy"]
