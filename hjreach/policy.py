"""Game-optimal controls from the gradient of a solved value tube.

`GamePolicy` keeps the value tube and its central-difference gradient on the JAX device once;
each call interpolates (multilinear in space, linear in time-to-go) at a batch of states and
applies the closed-form optimum of `hjreach.dynamics.optimal_inputs`. Inputs may be numpy
arrays, JAX arrays or torch tensors; torch tensors cross by DLPack (no copy on the CPU) and the
result comes back as a tensor of the same device kind.
"""

from __future__ import annotations

import json
import sys

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from hjreach.dynamics import optimal_inputs, system_from_config
from hjreach.grid import Grid
from hjreach.solver import time_to_reach


class GamePolicy:
    """Optimal inputs of both players.

    With `time_optimal=True` (default) the costate at a state already inside the tube is
    grad V at the state's own time-to-capture T(x) <= tau rather than at tau: there the state
    lies on the zero level set, grad V is parallel to grad T, and the inputs are those of the
    minimum-time game (the pursuer captures as early as the worst evader allows). Deep inside
    the tube grad V(., tau) is nearly flat and its direction is round-off. Outside the tube
    both choices coincide.
    """

    def __init__(self, solution: xr.Dataset, tie_tol: float = 1e-3, time_optimal: bool = True):
        config = json.loads(solution.attrs["config"])
        self.game = system_from_config(config["game"])
        self.grid = Grid.from_config(config["grid"])
        self.tie_tol = float(tie_tol)
        self.time_optimal = bool(time_optimal)
        self.times = jnp.asarray(solution["time_to_go"].values, jnp.float32)
        self.horizon = float(self.times[-1])
        self.values = jnp.asarray(solution["value"].values, jnp.float32)
        self.gradients = jax.vmap(self.grid.central_gradient)(self.values)
        ttr = time_to_reach(solution).values
        # Interpolating +inf would poison neighbours; a finite stand-in past the horizon maps back.
        self._ttr_table = jnp.asarray(np.where(np.isfinite(ttr), ttr, 2 * self.horizon))
        self._controls = jax.jit(self._controls_impl)
        self._value = jax.jit(self._value_impl)
        self._ttr = jax.jit(self._ttr_impl)
        roles = dict(zip(self.game.player_names, (0, 1), strict=True))
        self._roles = roles

    # -- public API ----------------------------------------------------------------------------
    def controls(self, states, time_to_go):
        """Both players' optimal inputs, each (..., m), at states (..., n)."""
        x, like = _to_jax(states)
        tau = jnp.broadcast_to(_to_jax(time_to_go)[0], x.shape[:-1])
        u, d = self._controls(self.gradients, self._ttr_table, self.times, x, tau)
        return _like(u, like), _like(d, like)

    def act(self, player: str, states, time_to_go):
        if player not in self._roles:
            raise ValueError(f"unknown player {player!r}; this game has {list(self._roles)}")
        return self.controls(states, time_to_go)[self._roles[player]]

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

    # -- jitted kernels ----------------------------------------------------------------------------
    def _time_weights(self, times, tau):
        tau = jnp.clip(tau, 0.0, times[-1])
        i1 = jnp.clip(jnp.searchsorted(times, tau, side="left"), 1, times.shape[0] - 1)
        i0 = i1 - 1
        w1 = (tau - times[i0]) / (times[i1] - times[i0])
        return i0, i1, w1

    def _interp_in_time(self, table, times, x, tau):
        i0, i1, w1 = self._time_weights(times, tau)
        indices, weights = self.grid.cell_weights(x)
        out = 0.0
        for corner in np.ndindex(*(2,) * self.grid.ndim):
            idx = tuple(ix[..., c] for ix, c in zip(indices, corner, strict=True))
            w = 1.0
            for wt, c in zip(weights, corner, strict=True):
                w = w * wt[..., c]
            a, b = table[(i0, *idx)], table[(i1, *idx)]
            if a.ndim > w.ndim:
                w, w1_ = w[..., None], w1[..., None]
            else:
                w1_ = w1
            out = out + w * ((1 - w1_) * a + w1_ * b)
        return out

    def _value_impl(self, values, times, x, tau):
        return self._interp_in_time(values, times, x, tau)

    def _controls_impl(self, gradients, ttr_table, times, x, tau):
        if self.time_optimal:
            tau = jnp.minimum(tau, self.grid.interpolate(ttr_table, x))
        p = self._interp_in_time(gradients, times, x, tau)
        comps = [x[..., i] for i in range(x.shape[-1])]
        costate = [p[..., i] for i in range(p.shape[-1])]
        u, d = optimal_inputs(self.game, comps, costate, self.tie_tol)
        shape = x.shape[:-1]
        return (
            jnp.stack([jnp.broadcast_to(c, shape) for c in u], -1),
            jnp.stack([jnp.broadcast_to(c, shape) for c in d], -1),
        )

    def _ttr_impl(self, table, x):
        t = self.grid.interpolate(table, x)
        return jnp.where(t > self.horizon, jnp.inf, t)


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
